#pragma once
// Double-precision CPU twin of TsdfVolume (no Vulkan): a dense volume of (tsdf_m, weight) per
// voxel, C order with k fastest, all unobserved (weight 0, tsdf μ) at first. It holds voxels only;
// CpuProjectiveIntegrator fuses frames into it, as ProjectiveIntegrator does into a TsdfVolume.
// Thread safety: one writer at a time (reset(), the non-const accessors, a
// CpuProjectiveIntegrator::integrate into it) and no reader while it writes; the const methods
// may run on several threads at once while nothing writes. Separate volumes are independent.
// Tested in tests/engine/test_threading.cpp (ThreadingCpu.*).

#include <array>
#include <cstdint>
#include <vector>

#include "forcefield/volume_config.h"

namespace forcefield {

class CpuProjectiveIntegrator;

class CpuTsdfVolume {
 public:
  explicit CpuTsdfVolume(const VolumeConfig& config);  // validates; all voxels unobserved

  /// Copies the box [origin, origin + dims) (voxel indices) out; tsdf (metres) is μ and weight 0
  /// where unobserved. Validates the box (Error{kInvalidArgument}).
  VolumeData read(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims) const;
  VolumeData read_all() const;

  /// Marks every voxel unobserved again and the frame count 0.
  void reset();

  /// Voxel [i, j, k]: stored distance (metres) and accumulated weight (0 = unobserved).
  double tsdf_m(int64_t i, int64_t j, int64_t k) const { return tsdf_[idx(i, j, k)]; }
  double weight(int64_t i, int64_t j, int64_t k) const { return weight_[idx(i, j, k)]; }
  double& tsdf_m(int64_t i, int64_t j, int64_t k) { return tsdf_[idx(i, j, k)]; }
  double& weight(int64_t i, int64_t j, int64_t k) { return weight_[idx(i, j, k)]; }

  const VolumeConfig& config() const { return config_; }
  int64_t frames_integrated() const { return frames_; }

 private:
  friend class CpuProjectiveIntegrator;  // counts the frames it fuses
  void count_integrated_frame() { ++frames_; }
  size_t idx(int64_t i, int64_t j, int64_t k) const { return static_cast<size_t>(config_.linear_index(i, j, k)); }

  VolumeConfig config_;
  std::vector<double> tsdf_;
  std::vector<double> weight_;
  int64_t frames_ = 0;
};

}  // namespace forcefield
