#pragma once
// Double-precision CPU twin of ProjectiveIntegrator (no Vulkan): projective TSDF integration of
// one depth frame into a CpuTsdfVolume, paper §III-A, eq. 1–5. Same voxel → metres → camera →
// pixel steps as shaders/integrate.comp (camera.h's project() / nearest_pixel()), same merge
// rules, in double, and no blocks: the GPU's block classes change which path a voxel takes,
// never its value. Tests compare the GPU against it; benchmarks use it as "our CPU reference".
// State: with forgetting on, the previous frame of each camera id (CameReference, the "came"
// rule's reference), as ProjectiveIntegrator keeps it; nothing else.
// Thread safety: one thread at a time per integrator (integrate() updates that state); the free
// functions below are pure. Integrators of different CpuTsdfVolumes may run on different threads at
// once (each volume one writer at a time, cpu_tsdf_volume.h). Tested in
// tests/engine/test_threading.cpp (ThreadingCpu.*).

#include <cstdint>
#include <map>

#include <Eigen/Core>

#include "forcefield/camera.h"
#include "forcefield/cpu_tsdf_volume.h"
#include "forcefield/depth_pyramid.h"
#include "forcefield/volume_config.h"

namespace forcefield {

/// What a single observation contributes to a voxel, before merging.
struct Observation {
  bool valid = false;  // false: the voxel is left unchanged by this frame (unless hidden)
  double sdf_m = 0;    // projective signed distance along the ray, truncated to ≤ μ (≥ −μ)
  // Not valid, and behind a pixel the self-filter masked (a raw depth −d < 0, the robot at d, and
  // the voxel's camera z > d; depth_pyramid.h's is_robot_pixel): the robot hides it. Only set when
  // the hidden decay is on (IntegrationParams::robot_hidden_decay_rate).
  bool hidden = false;
};

/// Projective signed distance of the voxel centre p_W (world, metres) seen from a camera with
/// T_C_W = T_W_C⁻¹ (world → camera), intrinsics K (pixels) and truncation μ = truncation_m.
/// Steps: world → camera; behind the camera → invalid; project with nearest-pixel rounding
/// (pixel centres at integer coordinates); outside the image → invalid; depth invalid (0, NaN,
/// ±inf, ≤ min_depth, > max_depth) → invalid; sdf = (depth − z)·‖p_C‖/z (distance along the
/// ray through the voxel); sdf < −μ → invalid (more than μ behind the surface); sdf > μ → μ.
/// With the hidden decay on, a masked pixel with the voxel behind the robot → invalid and hidden.
Observation observe_voxel(const Eigen::Vector3d& p_W, const Eigen::Matrix4d& T_C_W, const DepthImage& depth,
                          const Intrinsics& K, const IntegrationParams& params, double truncation_m);

/// Observation weight of one truncated observation f (metres) under a merge scheme:
/// average and minimum → 1; exp → eq. 5 with the |f| reading, exp(−n·|f|/μ) (docs/merging.md), or
/// as printed, exp(−n·f/μ), with ExpWeightReading::kAsPrinted.
double observation_weight(MergeScheme scheme, double f_m, double truncation_m, double exp_n,
                          ExpWeightReading reading = ExpWeightReading::kMagnitude);

/// Merges observation f (metres) into (tsdf_m, weight) in place; the rule of each scheme is
/// documented in docs/merging.md. max_weight > 0 caps the accumulated weight; config.exp_weight
/// and config.first_weight_one select the paper-literal readings of eq. 5 and eq. 3.
/// `forget`: IntegrationParams' forgetting in fixed point (forget_fixed_point; rate_q = 0 = off),
/// the rule of docs/merging.md ("Forgetting") as shaders/merge.glsl applies it. `free_around`:
/// whether confidently_free() holds for this voxel in this frame with radius δ (the caller may
/// pass false without evaluating it unless f ≥ μ and 0 < weight and tsdf_m < δ). `came`: whether
/// "came" may apply to this voxel in this frame (IntegrationParams::forget_came: true for kAlways,
/// seen_through() of the camera's previous frame for kSeenThrough; the caller may pass false
/// without evaluating it unless f < μ and the voxel has seen only free space).
/// The hidden decay of one voxel the robot hides (docs/merging.md, "What the robot hides"; twin of
/// ff_hidden_decay in shaders/merge.glsl): a voxel that holds a surface (weight > 0, tsdf below
/// free space) keeps the fraction forget.hidden_keep() of its weight and is unobserved again once
/// that falls below kForgetClearWeight; any other voxel is left as it is.
void hidden_decay(const VolumeConfig& config, double& tsdf_m, double& weight, const ForgetFixedPoint& forget);

void merge_observation(const VolumeConfig& config, double f_m, double& tsdf_m, double& weight,
                       const ForgetFixedPoint& forget = {}, bool free_around = false, bool came = true);

/// A decayed weight below this drops the voxel's history (shared_types.h's kForgetClearWeight).
inline constexpr double kForgetClearWeight = 1.0;
/// A voxel holds only free space when tsdf ≥ μ·(1 − kForgetFreeFraction) (kForgetFreeDivisor): a
/// running mean of +μ observations can round a few ulps below μ.
inline constexpr double kForgetFreeFraction = 1.0 / 1024.0;

class CpuProjectiveIntegrator {
 public:
  /// Fuses one depth image (metres) seen by a pinhole camera K (pixels) at pose T_W_C (camera →
  /// world, metres) into `volume`; same contract as ProjectiveIntegrator::integrate (validates
  /// everything first and changes nothing on error). Merges in double; with
  /// VoxelStorage::kCompact16 each merged voxel is then rounded through the compact encoding
  /// (voxel_codec.h), as the device stores it, so it stays the reference for that layout.
  /// camera_id: the frame's camera (FrameStamp::camera_id: ≥ 0, or -1 for not given), whose
  /// previous frame the "came" rule reads (IntegrationParams::forget_came).
  void integrate(CpuTsdfVolume& volume, const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                 const IntegrationParams& params = {}, int64_t camera_id = -1);

 private:
  std::map<int64_t, CameReference> references_;  // per camera id, while forgetting is on
};

}  // namespace forcefield
