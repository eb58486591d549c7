#pragma once
// The force pass on the GPU (shaders/force.comp): forces at many control points in one dispatch
// and one readback, plus the wrench of eq. 16–18 combined on the host in double precision.
//
// Concurrency: a ForceQuery may be used from another thread while the volume integrates.
// - kDevice: each submit holds the engine's queue lock, and the query sees the volume as of whole
//   frames: every integration submitted before the query's submit is complete in what it reads,
//   none after it is. On a device with a single queue (lavapipe) the query waits behind an
//   integration already submitted.
// - kHost: the query reads the volume's memory directly and never waits for the queue. Every
//   completed integration is visible; voxels of a frame still being integrated may be seen before
//   or after their update (each voxel's distance and weight are written together by one
//   invocation, but the query may see some voxels of that frame updated and others not).
// One ForceQuery must not be used by two threads at once.

#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "forcefield/engine.h"
#include "forcefield/force.h"
#include "forcefield/tsdf_volume.h"

namespace forcefield {

/// Where the force pass runs.
enum class ForceBackend {
  kAuto,    // kHost on a CPU device (lavapipe) whose volume memory the host can read, else kDevice
  kDevice,  // shaders/force.comp on the device
  kHost,    // the reference computation on the host, reading the volume's memory in place
};
const char* to_string(ForceBackend backend) noexcept;

struct ForceQueryOptions {
  ForceBackend backend = ForceBackend::kAuto;
};

struct ForceQueryResult {
  std::vector<ForceResult> points;  // one per control point, in order
  Wrench wrench;                    // eq. 16–18 about the reference frame R
  double gpu_ms = -1.0;             // GPU time of the dispatch (negative if no timestamps)
};

class ForceQuery {
 public:
  /// Binds the volume's slabs. Throws Error{kDeviceLimit} when the device lacks the shared
  /// memory or storage-buffer bindings the pass needs, or kHost is asked for a volume the host
  /// cannot read.
  ForceQuery(Engine& engine, const TsdfVolume& volume, const ForceQueryOptions& options = {});
  ~ForceQuery();
  ForceQuery(const ForceQuery&) = delete;
  ForceQuery& operator=(const ForceQuery&) = delete;

  /// Forces at up to kMaxControlPoints control points p_cp_W (world frame, metres). Validates
  /// like compute_forces_cpu (Error{kInvalidArgument} naming the parameter or point index) and
  /// changes nothing on error; a point outside the volume is a status.
  std::vector<ForceResult> compute(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params);

  /// compute() into out[0, p_cp_W.size()) (out.size() must be p_cp_W.size()): on the host path
  /// this allocates nothing once the workspace has seen (n, σ), for control loops.
  void compute(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params, std::span<ForceResult> out);

  /// compute() plus the wrench about the frame R at pose T_W_R, clamped to f_max (eq. 16–18).
  ForceQueryResult query(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params,
                         const Eigen::Matrix4d& T_W_R, double f_max);

  double last_gpu_ms() const { return last_gpu_ms_; }
  ForceBackend backend() const { return backend_; }

  struct Impl;

 private:
  Engine& engine_;
  const TsdfVolume& volume_;
  double last_gpu_ms_ = -1.0;
  ForceBackend backend_ = ForceBackend::kDevice;
  std::vector<const void*> host_slabs_;  // kHost: the volume's mapped slabs (layout: config().storage)
  ForceWorkspace host_workspace_;        // kHost: kernels and scratch reused across calls
  std::unique_ptr<Impl> impl_;
};

}  // namespace forcefield
