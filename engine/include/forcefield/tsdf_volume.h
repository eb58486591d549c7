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
// Thread safety: a volume has one owner thread at a time: the thread that calls read(), write(),
// reset() and the submit() / poll() / wait_idle() / integrate() of the integrators bound to it
// (read, write and reset wait for those integrators' frames, so they belong to the same thread).
// Any thread may meanwhile call map_state(), frames_integrated(), generation(), config() and
// layout() — they never block — and run ForceQuery objects on the volume, each object one
// thread at a time; force_query.h says what a query sees while the volume changes (whole voxels,
// QueriedMap::consistent). Ownership may move between threads with the usual hand-over (a
// mutex, a join). Tested in tests/engine/test_threading.cpp (MapState…, ResetAndWrite…).

#include <array>
#include <atomic>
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

/// A frame as the caller names it (ProjectiveIntegrator::submit): an id of the caller's choice,
/// e.g. the sensor's frame counter, and the sensor timestamp in ns. -1 where not given.
struct FrameStamp {
  int64_t id = -1;
  int64_t stamp_ns = -1;
  /// Which camera took the frame (the caller's numbering, e.g. fuse's --dataset index or the
  /// service's header field): ≥ 0, or −1 for "not given". The integrators refuse anything below
  /// −1 (Error{kInvalidArgument}, nothing changed); the map state reports the newest frame's.
  int64_t camera_id = -1;
};

/// What a volume holds, as one consistent snapshot readable from any thread without blocking
/// (TsdfVolume::map_state()).
struct MapState {
  int64_t frames = 0;  // frames complete (their fence has signalled) since construction or reset()
  FrameStamp newest;   // the stamp of the newest complete frame; {-1, -1} while frames == 0
  /// 0 at construction; reset() and write() make it odd when they start and even again when they
  /// end (+2 per call). A query that read an even generation before its first voxel and the same
  /// one after its last saw no reset() or write().
  uint64_t generation = 0;
  bool changing() const { return (generation & 1u) != 0; }
};

class TsdfVolume {
 public:
  /// Validates `config`, plans the layout against the engine's device and allocates the volume,
  /// every voxel unobserved. Throws before allocating anything when the volume does not fit.
  TsdfVolume(Engine& engine, const VolumeConfig& config);
  ~TsdfVolume();
  TsdfVolume(const TsdfVolume&) = delete;
  TsdfVolume& operator=(const TsdfVolume&) = delete;

  /// Copies the box [origin, origin + dims) to the host; tsdf is μ and weight 0 where unobserved.
  /// Waits for the frames in flight of the integrators bound to the volume first (and retires
  /// them), so it shows every submitted frame; so do write() and reset(). The staging buffer is
  /// kept and reused (grown when a larger box needs it).
  VolumeData read(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims) const;
  VolumeData read_all() const;

  /// Uploads a box of voxels (data.origin, data.dims; weight 0 = unobserved), e.g. a volume read
  /// back from disk or an analytic field. Validates first (box inside the volume, sizes, finite
  /// values, weight ≥ 0, |tsdf| ≤ μ where observed) and changes nothing on error.
  void write(const VolumeData& data);

  /// Marks every voxel unobserved again; the frame count and the newest stamp are cleared.
  void reset();

  const VolumeConfig& config() const { return config_; }
  const VolumeLayout& layout() const { return layout_; }
  /// Frames fused since construction or the last reset(): counted when a frame completes
  /// (ProjectiveIntegrator::poll / wait_idle / integrate retire it). Any thread.
  int64_t frames_integrated() const { return frames_.load(std::memory_order_acquire); }

  /// frames_integrated(), the newest complete frame's stamp and the generation as one consistent
  /// snapshot, from any thread, never blocking: a seqlock whose writers (frame completion, reset,
  /// write) hold it for a few stores. It retries while a writer is mid-update, a bounded number of
  /// times (kMapStateTries, yielding after the first few); should every try meet a writer (one
  /// descheduled mid-update), it returns the last read with the generation made odd, i.e.
  /// "changing": treat it as not consistent.
  MapState map_state() const;
  static constexpr int kMapStateTries = 256;
  /// The generation alone (one atomic load, acquire): what a query compares after its last voxel.
  uint64_t generation() const { return generation_.load(std::memory_order_acquire); }

  /// Private GPU resources (the slab buffers), for the passes that bind them.
  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  friend class ProjectiveIntegrator;  // publishes the frames it completes
  void publish_frame(const FrameStamp& stamp);
  // reset()/write(): the generation odd while the voxels change, even again after (and, for a
  // reset, the frame count and stamp cleared).
  void begin_change();
  void end_change(bool cleared);
  void clear_slabs();

  VolumeConfig config_;
  VolumeLayout layout_;
  // The map state. Written by the owner thread only (see Thread safety), read by any: seq_ is the
  // seqlock over the four fields (odd while they are written).
  std::atomic<uint64_t> seq_{0};
  std::atomic<int64_t> frames_{0};
  std::atomic<int64_t> newest_id_{-1};
  std::atomic<int64_t> newest_stamp_ns_{-1};
  std::atomic<int64_t> newest_camera_id_{-1};
  std::atomic<uint64_t> generation_{0};
  std::unique_ptr<Impl> impl_;
};

}  // namespace forcefield
