#pragma once
// A dense TSDF volume on the GPU and its projective integration pass (paper §III-A, eq. 1–5).
//
// Storage: one (tsdf_m, weight) float pair per voxel (VoxelStorage::kFloat32), or one uint32
// (kCompact16, voxel_codec.h), C order with k fastest, split along x into slabs of whole x-planes
// so that no storage-buffer binding exceeds the device's maxStorageBufferRange (128 MiB on
// lavapipe): the paper's 512³ volume is 1 GiB in 8 slabs (512 MiB in 4 when compact).
// Each slab is its own buffer and allocation. Voxels with weight 0 are unobserved.

#include <array>
#include <cstdint>
#include <memory>

#include <Eigen/Core>

#include "forcefield/camera.h"
#include "forcefield/engine.h"
#include "forcefield/volume_config.h"

namespace forcefield {

/// How a volume is laid out in device memory; derived from the config and the device limits.
struct VolumeLayout {
  uint64_t bytes_per_voxel = 0;
  uint64_t plane_bytes = 0;       // one x-plane: ny·nz voxels
  int64_t planes_per_slab = 0;    // x-planes per slab (the last slab may hold fewer)
  int64_t slab_count = 0;
  uint64_t slab_bytes = 0;        // bytes of a full slab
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

  /// Fuses one depth image (metres) seen by a pinhole camera K at pose T_W_C (camera → world).
  /// Validates everything first (image size vs K, K, pose, params) and changes nothing on error.
  /// Blocks until the GPU has finished.
  void integrate(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                 const IntegrationParams& params = {});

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
  int64_t frames_integrated() const { return frames_; }
  /// GPU time of the last integrate() in ms from timestamps (negative if unsupported).
  double last_integration_gpu_ms() const { return last_gpu_ms_; }

  /// How the last integrate() classified the volume's 8³ blocks before touching voxels
  /// (shaders/cull.comp): skipped, free space (merged +μ without projecting) and general.
  /// available = false where the block buffer is not host-visible (a discrete GPU).
  struct BlockStats {
    bool available = false;
    int64_t skipped = 0, free_space = 0, general = 0;
  };
  BlockStats last_block_stats() const;

  /// Block culling is on by default; off, every block takes the per-voxel path. The result is
  /// the same bit for bit (the tests check it); the switch exists to measure what culling buys.
  void set_block_culling(bool enabled) { block_culling_ = enabled; }
  bool block_culling() const { return block_culling_; }

  /// How integrate() launches the per-block pass over cull.comp's work lists: one workgroup per
  /// listed block through an indirect dispatch (what a GPU wants), or a fixed number of
  /// workgroups that loop over the list (what a CPU device wants: starting a workgroup costs
  /// there). kAuto picks by device type. The result is the same bit for bit (the tests check it);
  /// the switch exists so both launches are tested on any device.
  enum class Dispatch { kAuto, kIndirect, kPersistent };
  void set_dispatch(Dispatch dispatch) { dispatch_ = dispatch; }
  Dispatch dispatch() const { return dispatch_; }

  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  Engine& engine_;
  VolumeConfig config_;
  VolumeLayout layout_;
  int64_t frames_ = 0;
  double last_gpu_ms_ = -1.0;
  bool block_culling_ = true;
  Dispatch dispatch_ = Dispatch::kAuto;
  std::unique_ptr<Impl> impl_;
};

}  // namespace forcefield
