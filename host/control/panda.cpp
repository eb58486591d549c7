// Franka Emika Panda kinematics from the published modified-DH table (see panda.h).
#include "control/panda.h"

#include <cmath>
#include <numbers>

#include <Eigen/Cholesky>

#include "forcefield/error.h"

namespace forcefield::control {

namespace {

constexpr double kPi = std::numbers::pi;

// One modified-DH step: RotX(α) · TransX(a) · RotZ(θ) · TransZ(d).
Eigen::Isometry3d dh_transform(const DhRow& row, double q_rad) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.rotate(Eigen::AngleAxisd(row.alpha_rad, Eigen::Vector3d::UnitX()));
  T.translate(Eigen::Vector3d(row.a_m, 0, 0));
  T.rotate(Eigen::AngleAxisd(q_rad + row.theta_offset_rad, Eigen::Vector3d::UnitZ()));
  T.translate(Eigen::Vector3d(0, 0, row.d_m));
  return T;
}

void require_finite(const JointVector& q, const char* what) {
  if (!q.allFinite()) {
    throw Error(ErrorCode::kInvalidArgument, std::string(what) + ": joint vector must be finite");
  }
}

}  // namespace

const char* to_string(PandaFrame frame) noexcept {
  switch (frame) {
    case PandaFrame::kBase: return "base";
    case PandaFrame::kLink1: return "link1";
    case PandaFrame::kLink2: return "link2";
    case PandaFrame::kLink3: return "link3";
    case PandaFrame::kLink4: return "link4";
    case PandaFrame::kLink5: return "link5";
    case PandaFrame::kLink6: return "link6";
    case PandaFrame::kLink7: return "link7";
    case PandaFrame::kFlange: return "flange";
    case PandaFrame::kEndEffector: return "end_effector";
  }
  return "unknown";
}

JointLimits JointLimits::panda() {
  JointLimits l;
  l.q_max_rad << 2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973;
  l.q_min_rad << -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973;
  l.dq_max_radps << 2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100;
  l.tau_max_Nm << 87, 87, 87, 87, 12, 12, 12;
  l.dtau_max_Nmps = 1000.0;
  return l;
}

bool JointLimitReport::any() const {
  for (int i = 0; i < kPandaJoints; ++i) {
    if (position[static_cast<size_t>(i)] || velocity[static_cast<size_t>(i)]) return true;
  }
  return false;
}

JointLimitReport check_joint_limits(const JointLimits& limits, const JointVector& q_rad, const JointVector& dq_radps) {
  JointLimitReport r;
  for (int i = 0; i < kPandaJoints; ++i) {
    r.position[static_cast<size_t>(i)] = q_rad[i] < limits.q_min_rad[i] || q_rad[i] > limits.q_max_rad[i];
    r.velocity[static_cast<size_t>(i)] = std::abs(dq_radps[i]) > limits.dq_max_radps[i];
  }
  return r;
}

const std::array<DhRow, kPandaJoints>& PandaKinematics::dh_table() {
  // Franka's published table (a_{i−1}, d_i, α_{i−1}, θ_i = q_i), joints 1 … 7.
  static const std::array<DhRow, kPandaJoints> table = {{
      {0.0, 0.333, 0.0, 0.0},
      {0.0, 0.0, -kPi / 2, 0.0},
      {0.0, 0.316, kPi / 2, 0.0},
      {0.0825, 0.0, kPi / 2, 0.0},
      {-0.0825, 0.384, -kPi / 2, 0.0},
      {0.0, 0.0, kPi / 2, 0.0},
      {0.088, 0.0, kPi / 2, 0.0},
  }};
  return table;
}

Eigen::Isometry3d PandaKinematics::franka_hand_T_F_EE() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translate(Eigen::Vector3d(0, 0, 0.1034));
  T.rotate(Eigen::AngleAxisd(-kPi / 4, Eigen::Vector3d::UnitZ()));
  return T;
}

PandaKinematics::PandaKinematics() : PandaKinematics(franka_hand_T_F_EE()) {}

PandaKinematics::PandaKinematics(const Eigen::Isometry3d& T_F_EE) : T_F_EE_(T_F_EE), limits_(JointLimits::panda()) {
  if (!T_F_EE.matrix().allFinite()) {
    throw Error(ErrorCode::kInvalidPose, "PandaKinematics: T_F_EE must be finite");
  }
}

PandaPoses PandaKinematics::forward_kinematics(const JointVector& q_rad) const {
  require_finite(q_rad, "forward_kinematics");
  PandaPoses T;
  T[0] = Eigen::Isometry3d::Identity();
  const auto& table = dh_table();
  for (int i = 0; i < kPandaJoints; ++i) {
    T[static_cast<size_t>(i + 1)] = T[static_cast<size_t>(i)] * dh_transform(table[static_cast<size_t>(i)], q_rad[i]);
  }
  Eigen::Isometry3d T_7_F = Eigen::Isometry3d::Identity();
  T_7_F.translate(Eigen::Vector3d(0, 0, flange_d_m()));
  T[static_cast<size_t>(PandaFrame::kFlange)] = T[7] * T_7_F;
  T[static_cast<size_t>(PandaFrame::kEndEffector)] = T[static_cast<size_t>(PandaFrame::kFlange)] * T_F_EE_;
  return T;
}

Eigen::Isometry3d PandaKinematics::pose(const JointVector& q_rad, PandaFrame frame) const {
  return forward_kinematics(q_rad)[static_cast<size_t>(frame)];
}

Jacobian PandaKinematics::jacobian(const JointVector& q_rad, PandaFrame frame, const Eigen::Vector3d& p_X_m) const {
  return jacobian(forward_kinematics(q_rad), frame, p_X_m);
}

Jacobian PandaKinematics::jacobian(const PandaPoses& T_B, PandaFrame frame, const Eigen::Vector3d& p_X_m) const {
  const int k = static_cast<int>(frame);
  if (k < 0 || k >= kPandaFrameCount) {
    throw Error(ErrorCode::kInvalidArgument, "jacobian: unknown frame");
  }
  const Eigen::Vector3d p_B = T_B[static_cast<size_t>(k)] * p_X_m;
  const int moving_joints = std::min(k, kPandaJoints);  // joints 1 … moving_joints move frame k
  Jacobian J = Jacobian::Zero();
  for (int i = 1; i <= moving_joints; ++i) {
    const Eigen::Isometry3d& T_B_i = T_B[static_cast<size_t>(i)];
    const Eigen::Vector3d z_i = T_B_i.linear().col(2);
    const Eigen::Vector3d o_i = T_B_i.translation();
    J.block<3, 1>(0, i - 1) = z_i.cross(p_B - o_i);
    J.block<3, 1>(3, i - 1) = z_i;
  }
  return J;
}

bool PandaKinematics::inverse_kinematics(const Eigen::Isometry3d& T_B_EE_goal, const JointVector& q_seed_rad,
                                         JointVector& q_out_rad, int max_iterations) const {
  require_finite(q_seed_rad, "inverse_kinematics");
  JointVector q = q_seed_rad;
  const double lambda2 = 1e-4;  // damping² (m², rad²): keeps steps bounded near singularities
  for (int it = 0; it < max_iterations; ++it) {
    const PandaPoses T = forward_kinematics(q);
    const Eigen::Isometry3d& T_B_EE = T[static_cast<size_t>(PandaFrame::kEndEffector)];
    Vector6d err;
    err.head<3>() = T_B_EE_goal.translation() - T_B_EE.translation();
    const Eigen::AngleAxisd aa(T_B_EE_goal.linear() * T_B_EE.linear().transpose());
    err.tail<3>() = aa.angle() * aa.axis();
    if (err.head<3>().norm() < 1e-6 && err.tail<3>().norm() < 1e-6) {
      q_out_rad = q;
      return true;
    }
    const Jacobian J = jacobian(T, PandaFrame::kEndEffector);
    const Matrix6d A = J * J.transpose() + lambda2 * Matrix6d::Identity();
    JointVector dq = J.transpose() * A.ldlt().solve(err);
    const double step = dq.cwiseAbs().maxCoeff();
    if (step > 0.2) dq *= 0.2 / step;  // at most 0.2 rad per iteration
    q = (q + dq).cwiseMax(limits_.q_min_rad).cwiseMin(limits_.q_max_rad);
  }
  q_out_rad = q;
  return false;
}

JointVector panda_ready_q() {
  JointVector q;
  q << 0.0, -kPi / 4, 0.0, -3 * kPi / 4, 0.0, kPi / 2, kPi / 4;
  return q;
}

}  // namespace forcefield::control
