#pragma once
// Double-precision CPU reference of projective TSDF integration (no Vulkan). It is the twin of
// shaders/integrate.comp: same voxel → metres → camera → pixel steps, same merge rules, in
// double. Tests compare the GPU against it; benchmarks use it as "our CPU reference" peer.

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "forcefield/camera.h"
#include "forcefield/volume_config.h"

namespace forcefield {

/// What a single observation contributes to a voxel, before merging.
struct Observation {
  bool valid = false;   // false: the voxel is left unchanged by this frame
  double sdf_m = 0;     // projective signed distance along the ray, truncated to ≤ μ (≥ −μ)
};

/// Projective signed distance of the voxel centre p_W seen from a camera (T_C_W = T_W_C⁻¹).
/// Steps: world → camera; behind the camera → invalid; project with nearest-pixel rounding
/// (pixel centres at integer coordinates); outside the image → invalid; depth invalid (0, NaN,
/// ±inf, ≤ min_depth, > max_depth) → invalid; sdf = (depth − z)·‖p_C‖/z (distance along the
/// ray through the voxel); sdf < −μ → invalid (more than μ behind the surface); sdf > μ → μ.
Observation observe_voxel(const Eigen::Vector3d& p_W, const Eigen::Matrix4d& T_C_W,
                          const DepthImage& depth, const Intrinsics& K,
                          const IntegrationParams& params, double truncation_m);

/// Observation weight of one truncated observation f (metres) under a merge scheme:
/// average and minimum → 1; exp → eq. 5 with the |f| reading, exp(−n·|f|/μ) (docs/merging.md).
double observation_weight(MergeScheme scheme, double f_m, double truncation_m, double exp_n);

/// Merges observation f into (tsdf, weight) in place; the rule of each scheme is documented in
/// docs/merging.md. max_weight > 0 caps the accumulated weight.
void merge_observation(const VolumeConfig& config, double f_m, double& tsdf_m, double& weight);

class CpuTsdfVolume {
 public:
  explicit CpuTsdfVolume(const VolumeConfig& config);  // validates; all voxels unobserved

  /// Same contract as TsdfVolume::integrate (validation, nothing changed on error). Merges in
  /// double; with VoxelStorage::kCompact16 each merged voxel is then rounded through the compact
  /// encoding (voxel_codec.h), as the device stores it, so it stays the reference for that layout.
  void integrate(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                 const IntegrationParams& params = {});

  VolumeData read(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims) const;
  VolumeData read_all() const;

  double tsdf_m(int64_t i, int64_t j, int64_t k) const { return tsdf_[idx(i, j, k)]; }
  double weight(int64_t i, int64_t j, int64_t k) const { return weight_[idx(i, j, k)]; }
  const VolumeConfig& config() const { return config_; }
  int64_t frames_integrated() const { return frames_; }

 private:
  size_t idx(int64_t i, int64_t j, int64_t k) const {
    return static_cast<size_t>(config_.linear_index(i, j, k));
  }
  VolumeConfig config_;
  std::vector<double> tsdf_;
  std::vector<double> weight_;
  int64_t frames_ = 0;
};

/// Shared by the CPU and GPU volumes: throws the typed error for bad frame inputs (image size
/// vs intrinsics, intrinsics, pose, depth range). Changes nothing.
void validate_frame(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                    const IntegrationParams& params);

/// Validates a readback box against the volume dims (Error{kInvalidArgument}).
void validate_box(const VolumeConfig& config, const std::array<int64_t, 3>& origin,
                  const std::array<int64_t, 3>& dims);

}  // namespace forcefield
