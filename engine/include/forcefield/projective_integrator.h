#pragma once
// Projective TSDF integration of depth frames into a TsdfVolume on the GPU (paper §III-A,
// eq. 1–5): the integrator of nvblox's layer / integrator split. Per frame it uploads the depth
// image and its min/max pyramid (depth_pyramid.h), classifies the volume's 8³ blocks
// (shaders/cull.comp, BlockCuller; CPU twin CpuBlockCuller) into work lists, and runs
// shaders/integrate.comp over the lists. Its CPU twin is CpuProjectiveIntegrator.
//
// An integrator is bound to one volume at construction: its pipelines are specialised for that
// volume's config (merge scheme, storage, row alignment), its work lists are sized for its
// layout, and its descriptor sets point at its slab buffers — rebinding per call would rebuild
// all of that, and a pointer compared per call could not tell a new volume at a freed one's
// address from the old one. integrate() still names the volume, as the CPU twin does, so a call
// site reads what it changes; passing another volume throws. The volume must outlive it.
// Thread safety: every method runs on the volume's owner thread (tsdf_volume.h), one call at a
// time. submit() and poll() there while other threads query the volume is the intended use (a
// 30 Hz integration loop beside a 1 kHz control loop): the queries never wait for integration
// (the host path; the device path where the engine has a second queue), and the host path sees
// every voxel whole, before or after a frame in flight (force_query.h). Integrators of different
// volumes may run on different threads sharing one Engine. Tested in
// tests/engine/test_threading.cpp (SubmitAndPollOnOneThreadWhileOthersQuery, TornFree…,
// TwoThreadsShareOneEngine…).

#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "forcefield/block_class.h"
#include "forcefield/camera.h"
#include "forcefield/engine.h"
#include "forcefield/tsdf_volume.h"
#include "forcefield/volume_config.h"

namespace forcefield {

struct ProjectiveIntegratorOptions {
  /// Frames that may be in flight at once (1 … kMaxRingSize), each with its own depth buffer,
  /// pyramid, descriptor sets, command buffer, fence and GPU timer: submit() waits only when every
  /// slot is in flight. 2 lets the host prepare frame k + 1 while the device integrates frame k.
  uint32_t ring_size = 2;
  static constexpr uint32_t kMaxRingSize = 8;
  /// integrate.comp reads voxels through a uniform texel buffer over each slab (one vector gather
  /// per access on a CPU driver, where a storage-buffer load is a loop over the lanes) wherever
  /// every slab fits in one view (maxTexelBufferElements), else through the storage buffer; false
  /// always uses the storage buffer. Stores go through the storage buffer either way. The result
  /// is the same bit for bit (IntegrationTest.TexelAndStorageLoadsAndBothLaunchesGiveTheSameVolume).
  bool texel_voxel_loads = true;
};

class ProjectiveIntegrator {
 public:
  /// Builds the pipelines, work lists and ring for `volume` (which must outlive the
  /// integrator). Throws Error{kInvalidArgument} for a ring_size outside 1 … kMaxRingSize.
  ProjectiveIntegrator(Engine& engine, TsdfVolume& volume, const ProjectiveIntegratorOptions& options = {});
  /// Waits for the frames still in flight (their GPU work uses the ring's resources).
  ~ProjectiveIntegrator();
  ProjectiveIntegrator(const ProjectiveIntegrator&) = delete;
  ProjectiveIntegrator& operator=(const ProjectiveIntegrator&) = delete;

  /// Fuses one depth image (metres) seen by a pinhole camera K (pixels) at pose T_W_C (camera →
  /// world, metres) into `volume`, which must be the one given at construction
  /// (Error{kInvalidArgument} otherwise). Validates everything first (image size vs K, K, pose,
  /// params; Error{kDeviceLimit} for an image over maxTexelBufferElements) and changes nothing
  /// on error. Blocks until the GPU has finished this and every earlier frame, then publishes
  /// them in the volume's map state (frames_integrated() + 1 each, `stamp` as the newest
  /// frame's; TsdfVolume::map_state()). The same as submit() then wait_idle(), bit for bit.
  void integrate(TsdfVolume& volume, const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                 const IntegrationParams& params = {}, const FrameStamp& stamp = {});

  /// The frame of integrate(), without waiting for the device: validates as integrate() does
  /// (and changes nothing on error), takes the next ring slot — waiting for its previous frame
  /// (and retiring it) only when every slot is in flight —, uploads the masked depth image and
  /// its pyramid into the slot's buffers, records and submits. `depth` may be reused as soon as
  /// submit() returns. Frames are applied in submission order; each is published in the map
  /// state (with `stamp`) when poll(), wait_idle() or a later submit() finds it complete.
  void submit(TsdfVolume& volume, const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
              const IntegrationParams& params = {}, const FrameStamp& stamp = {});

  /// Never blocks: retires the frames whose fence has signalled, oldest first (map state,
  /// frames_integrated(), last_integration_gpu_ms()). Returns how many it retired.
  int poll();

  /// Blocks until every submitted frame is complete and retires them (Error{kTimeout} past the
  /// engine's fence_timeout; the frame then stays in flight).
  void wait_idle();

  /// Frames submitted and not yet retired (0 … ring_size()).
  int frames_in_flight() const { return in_flight_; }
  uint32_t ring_size() const { return ring_size_; }

  /// GPU time of the newest retired frame in ms from timestamps (negative if unsupported).
  double last_integration_gpu_ms() const { return last_gpu_ms_; }

  /// How the last integrate() classified the volume's 8³ blocks before touching voxels
  /// (shaders/cull.comp): skipped, free space (merged +μ without projecting) and general.
  /// available = false where the block buffer is not host-visible (a discrete GPU), the volume
  /// has no frame since its last reset, or frames are in flight (wait_idle() first).
  struct BlockStats {
    bool available = false;
    int64_t skipped = 0, free_space = 0, general = 0;
  };
  BlockStats last_block_stats() const;

  /// The class of every block in the last integrate(), block (bx, by, bz) at (bx·nby + by)·nbz +
  /// bz (as CpuBlockCuller::classify); empty where last_block_stats() is not available.
  std::vector<BlockClass> last_block_classes() const;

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

 private:
  struct Impl;
  void retire_oldest();
  Engine& engine_;
  TsdfVolume& volume_;
  uint32_t ring_size_ = 2;
  uint32_t next_slot_ = 0;  // the slot the next submit() takes
  int in_flight_ = 0;       // slots [next_slot_ − in_flight_, next_slot_) mod ring_size_
  double last_gpu_ms_ = -1.0;
  bool block_culling_ = true;
  Dispatch dispatch_ = Dispatch::kAuto;
  std::unique_ptr<Impl> impl_;
};

}  // namespace forcefield
