#pragma once
// The force pass on the GPU (shaders/force.comp): forces at many control points in one dispatch
// and one readback, plus the wrench of eq. 16–18 combined on the host in double precision.
//
// Concurrency: a ForceQuery may be used from another thread while the volume integrates (each
// submit holds the engine's queue lock). It then sees the volume as of a whole frame: every
// integration submitted before the query's submit is complete in what it reads, none after it
// is. On a device with a single queue (lavapipe) the query waits behind an integration already
// submitted. One ForceQuery must not be used by two threads at once.

#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "forcefield/engine.h"
#include "forcefield/force.h"
#include "forcefield/tsdf_volume.h"

namespace forcefield {

struct ForceQueryResult {
  std::vector<ForceResult> points;  // one per control point, in order
  Wrench wrench;                    // eq. 16–18 about the reference frame R
  double gpu_ms = -1.0;             // GPU time of the dispatch (negative if no timestamps)
};

class ForceQuery {
 public:
  /// Binds the volume's slabs. Throws Error{kDeviceLimit} when the device lacks the shared
  /// memory or storage-buffer bindings the pass needs.
  ForceQuery(Engine& engine, const TsdfVolume& volume);
  ~ForceQuery();
  ForceQuery(const ForceQuery&) = delete;
  ForceQuery& operator=(const ForceQuery&) = delete;

  /// Forces at up to kMaxControlPoints control points p_cp_W (world frame, metres). Validates
  /// like compute_forces_cpu (Error{kInvalidArgument} naming the parameter or point index) and
  /// changes nothing on error; a point outside the volume is a status.
  std::vector<ForceResult> compute(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params);

  /// compute() plus the wrench about the frame R at pose T_W_R, clamped to f_max (eq. 16–18).
  ForceQueryResult query(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params,
                         const Eigen::Matrix4d& T_W_R, double f_max);

  double last_gpu_ms() const { return last_gpu_ms_; }

  struct Impl;

 private:
  Engine& engine_;
  const TsdfVolume& volume_;
  double last_gpu_ms_ = -1.0;
  std::unique_ptr<Impl> impl_;
};

}  // namespace forcefield
