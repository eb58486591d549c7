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
// Thread safety: not thread-safe; one thread at a time per object. A ForceQuery may read the
// same volume from another thread meanwhile (benchmarks/bench_query.cpp does, on purpose); it
// then sees each voxel before or after the frame.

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

class ProjectiveIntegrator {
 public:
  /// Builds the pipelines and work lists for `volume` (which must outlive the integrator).
  ProjectiveIntegrator(Engine& engine, TsdfVolume& volume);
  ~ProjectiveIntegrator();
  ProjectiveIntegrator(const ProjectiveIntegrator&) = delete;
  ProjectiveIntegrator& operator=(const ProjectiveIntegrator&) = delete;

  /// Fuses one depth image (metres) seen by a pinhole camera K (pixels) at pose T_W_C (camera →
  /// world, metres) into `volume`, which must be the one given at construction
  /// (Error{kInvalidArgument} otherwise). Validates everything first (image size vs K, K, pose,
  /// params; Error{kDeviceLimit} for an image over maxTexelBufferElements) and changes nothing
  /// on error. Blocks until the GPU has finished, then publishes the frame in the volume's map
  /// state (frames_integrated() + 1, `stamp` as the newest frame's; TsdfVolume::map_state()).
  void integrate(TsdfVolume& volume, const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                 const IntegrationParams& params = {}, const FrameStamp& stamp = {});

  /// GPU time of the last integrate() in ms from timestamps (negative if unsupported).
  double last_integration_gpu_ms() const { return last_gpu_ms_; }

  /// How the last integrate() classified the volume's 8³ blocks before touching voxels
  /// (shaders/cull.comp): skipped, free space (merged +μ without projecting) and general.
  /// available = false where the block buffer is not host-visible (a discrete GPU) or the volume
  /// has no frame since its last reset.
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
  Engine& engine_;
  TsdfVolume& volume_;
  double last_gpu_ms_ = -1.0;
  bool block_culling_ = true;
  Dispatch dispatch_ = Dispatch::kAuto;
  std::unique_ptr<Impl> impl_;
};

}  // namespace forcefield
