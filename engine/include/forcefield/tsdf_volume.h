#pragma once
// A dense TSDF volume on the GPU (the layer, in nvblox's terms): its voxels and their layout,
// readback and upload. Fusing depth frames into it is ProjectiveIntegrator's work
// (projective_integrator.h); its CPU twin is CpuTsdfVolume (cpu_tsdf_volume.h).
//
// Storage: one (tsdf_m, weight) float pair per voxel (VoxelStorage::kFloat32), or one uint32
// (kCompact16, voxel_codec.h), C order with k fastest, split along x into slabs of whole x-planes
// so that no storage-buffer binding exceeds the device's maxStorageBufferRange (128 MiB on
// lavapipe): the paper's 512³ volume is 1 GiB in 8 slabs (512 MiB in 4 when compact).
// Each slab is its own buffer and allocation. Voxels with weight 0 are unobserved.
// Thread safety: not thread-safe; one thread at a time calls its methods. The passes bound to it
// (ProjectiveIntegrator, ForceQuery) are objects of their own, each one thread at a time.

#include <array>
#include <cstdint>
#include <memory>

#include "forcefield/engine.h"
#include "forcefield/volume_config.h"

namespace forcefield {

/// How a volume is laid out in device memory; derived from the config and the device limits.
struct VolumeLayout {
  uint64_t bytes_per_voxel = 0;
  uint64_t plane_bytes = 0;     // one x-plane: ny·nz voxels
  int64_t planes_per_slab = 0;  // x-planes per slab (the last slab may hold fewer)
  int64_t slab_count = 0;
  uint64_t slab_bytes = 0;  // bytes of a full slab
  uint64_t total_bytes = 0;
};

/// Most slabs a volume may have (bounded so a pass can bind every slab at once).
inline constexpr int64_t kMaxVolumeSlabs = 16;

/// Plans the layout; throws Error{kDeviceLimit} naming the limit and the size asked for when
/// the volume cannot fit (one x-plane over a binding, too many slabs, more than the heap), and
/// Error{kInvalidArgument} for an invalid config. Allocates nothing.
VolumeLayout plan_volume_layout(const VolumeConfig& config, const DeviceLimits& limits);

class TsdfVolume {
 public:
  /// Validates `config`, plans the layout against the engine's device and allocates the volume,
  /// every voxel unobserved. Throws before allocating anything when the volume does not fit.
  TsdfVolume(Engine& engine, const VolumeConfig& config);
  ~TsdfVolume();
  TsdfVolume(const TsdfVolume&) = delete;
  TsdfVolume& operator=(const TsdfVolume&) = delete;

  /// Copies the box [origin, origin + dims) to the host; tsdf is μ and weight 0 where unobserved.
  VolumeData read(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims) const;
  VolumeData read_all() const;

  /// Uploads a box of voxels (data.origin, data.dims; weight 0 = unobserved), e.g. a volume read
  /// back from disk or an analytic field. Validates first (box inside the volume, sizes, finite
  /// values, weight ≥ 0, |tsdf| ≤ μ where observed) and changes nothing on error.
  void write(const VolumeData& data);

  /// Marks every voxel unobserved again.
  void reset();

  const VolumeConfig& config() const { return config_; }
  const VolumeLayout& layout() const { return layout_; }
  /// Frames fused since construction or the last reset() (ProjectiveIntegrator counts them).
  int64_t frames_integrated() const { return frames_; }

  /// Private GPU resources (the slab buffers), for the passes that bind them.
  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  friend class ProjectiveIntegrator;  // the one writer of frames_ besides reset()
  void count_integrated_frame() { ++frames_; }

  VolumeConfig config_;
  VolumeLayout layout_;
  int64_t frames_ = 0;
  std::unique_ptr<Impl> impl_;
};

}  // namespace forcefield
