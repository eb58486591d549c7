// External wrench of several control points (paper §III-C, eq. 16–18).

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "forcefield/camera.h"
#include "forcefield/error.h"
#include "forcefield/force.h"

namespace forcefield {

Wrench combine_wrench(std::span<const ForceResult> results, std::span<const Eigen::Vector3d> p_cp_W,
                      const Eigen::Matrix4d& T_W_R, double f_max, WrenchMean mean) {
  if (mean != WrenchMean::kContributing && mean != WrenchMean::kAllPoints) {
    throw Error(ErrorCode::kInvalidArgument,
                "combine_wrench: unknown WrenchMean value " + std::to_string(static_cast<uint32_t>(mean)));
  }
  if (!std::isfinite(f_max) || f_max <= 0) {
    std::ostringstream os;
    os << "combine_wrench: f_max must be finite and > 0, got " << f_max;
    throw Error(ErrorCode::kInvalidArgument, os.str());
  }
  if (results.size() != p_cp_W.size()) {
    throw Error(ErrorCode::kInvalidArgument, "combine_wrench: " + std::to_string(results.size()) + " results but " +
                                                 std::to_string(p_cp_W.size()) + " control points");
  }
  validate_pose(T_W_R);
  const Eigen::Matrix3d R_R_W = T_W_R.topLeftCorner<3, 3>().transpose();
  const Eigen::Vector3d t_W_R = T_W_R.topRightCorner<3, 1>();

  Wrench w;
  double r_max = 0.0;
  for (size_t i = 0; i < results.size(); ++i) {
    if (!(results[i].status & force_status::kOk)) continue;  // only points that made a force
    if (!p_cp_W[i].allFinite() || !results[i].force_W.allFinite()) {
      throw Error(ErrorCode::kInvalidArgument, "combine_wrench: control point " + std::to_string(i) + " is not finite");
    }
    const Eigen::Vector3d p_R = R_R_W * (p_cp_W[i] - t_W_R);
    // eq. 17: "abs(F̂) F" = the direction cosines of F along R's axes times |F| = R_R_W · ^W F.
    const Eigen::Vector3d F_R = R_R_W * results[i].force_W;
    w.force_R += F_R;
    w.torque_R += p_R.cross(F_R);  // eq. 18, both vectors in R
    r_max = std::max(r_max, p_R.norm());
    ++w.n_cp;
  }
  if (w.n_cp == 0) return w;
  // eq. 16: 1/n_cp over the contributing points (ours) or over every point given (as printed).
  const double divisor = mean == WrenchMean::kAllPoints ? double(results.size()) : double(w.n_cp);
  w.force_R /= divisor;
  w.torque_R /= divisor;

  // One factor for both parts keeps the wrench's line of action; the torque limit is the torque
  // f_max would exert at the longest lever arm.
  double scale = 1.0;
  const double f = w.force_R.norm(), t = w.torque_R.norm();
  if (f > f_max) scale = std::min(scale, f_max / f);
  if (t > f_max * r_max) scale = std::min(scale, f_max * r_max / t);
  w.force_R *= scale;
  w.torque_R *= scale;
  w.scale = scale;
  return w;
}

}  // namespace forcefield
