#pragma once
// The literal reference of the force pass, the CPU twin of ForceQuery (shaders/force.comp) and the
// parity oracle of both the device path and the optimised host path (compute_forces_cpu,
// compute_forces_from_slabs). It transcribes §III-A.3 and eq. 6–15 cell by cell in double
// precision, in the order the paper writes them, with no vector code and no reordering of sums:
// gather n³ cells with step s, threshold v, complete (wavefront fill by brute force over every
// (unobserved, observed) pair, or the plane fit's normal equations cell by cell), ∇C = Σ K·C over
// n³ cells (eq. 7–8, 13–15), d, Ψ (eq. 6), and the wrench (eq. 16–18) through combine_wrench.
// Slow on purpose (O(n⁶) fills, 3·n³ kernel weights per point): for tests and checks, not for
// control loops. docs/forces.md states each reading of the paper.
//
// Frames and units as in forcefield/force.h: control points in the world frame W (metres),
// d in metres, ∇C in m/m, forces in 1/m.
//
// Thread safety: compute() and query() are const and keep no state: any number of threads may
// call them at once on one object, as long as nothing writes the VolumeData it reads. Tested in
// tests/engine/test_threading.cpp (ThreadingCpu.*).

#include <span>
#include <vector>

#include <Eigen/Core>

#include "forcefield/force.h"
#include "forcefield/volume_config.h"

namespace forcefield {

struct CpuForceQueryResult {
  std::vector<ForceResult> points;  // one per control point, in order
  Wrench wrench;                    // eq. 16–18 about the reference frame R
};

class CpuForceQuery {
 public:
  /// Reads `data`, which must cover the whole volume (origin 0, dims = config.dims) and outlive
  /// the query (it is not copied; a temporary is refused at compile time). Each voxel is read as
  /// the device stores it: with config.storage = kCompact16 through codec::encode_voxel16 and
  /// decode_voxel16, which leaves a read-back (already decoded) volume unchanged. Throws
  /// Error{kInvalidArgument} for a bad config or data that does not cover the volume.
  CpuForceQuery(const VolumeConfig& config, const VolumeData& data);
  CpuForceQuery(const VolumeConfig& config, VolumeData&& data) = delete;

  /// Forces at up to kMaxControlPoints control points p_cp_W (world frame, metres). Validates like
  /// ForceQuery::compute (Error{kInvalidArgument} naming the parameter or the point index); a
  /// point outside the volume is a status.
  std::vector<ForceResult> compute(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params) const;

  /// The force at one control point (validates params and the point).
  ForceResult compute(const Eigen::Vector3d& p_cp_W, const ForceParams& params) const;

  /// compute() plus the wrench about the frame R at pose T_W_R (combine_wrench, clamped to f_max).
  CpuForceQueryResult query(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params,
                            const Eigen::Matrix4d& T_W_R, double f_max) const;

  const VolumeConfig& config() const { return config_; }

 private:
  ForceResult compute_point(const Eigen::Vector3d& p_W, const ForceParams& params) const;
  bool usable(int64_t i, int64_t j, int64_t k, const ForceParams& params, double& value_m) const;

  VolumeConfig config_;
  const VolumeData& data_;
};

}  // namespace forcefield
