// Cartesian impedance controller, eq. 19–21 (see impedance.h).
#include "control/impedance.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/LU>
#include <Eigen/SVD>

#include "forcefield/error.h"

namespace forcefield::control {

namespace {

void require_rotation(const Eigen::Isometry3d& T, const char* what) {
  const Eigen::Matrix3d R = T.linear();
  if (!T.matrix().allFinite() || (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 ||
      std::abs(R.determinant() - 1.0) > 1e-6) {
    throw Error(ErrorCode::kInvalidPose, std::string(what) + ": not a finite rigid transform");
  }
}

}  // namespace

ImpedanceGains ImpedanceGains::diagonal(double translational_N_per_m, double rotational_Nm_per_rad) {
  if (!(translational_N_per_m >= 0) || !(rotational_Nm_per_rad >= 0) || !std::isfinite(translational_N_per_m) ||
      !std::isfinite(rotational_Nm_per_rad)) {
    throw Error(ErrorCode::kInvalidArgument, "ImpedanceGains: stiffness must be finite and >= 0");
  }
  ImpedanceGains g;
  for (int i = 0; i < 3; ++i) {
    g.K_p(i, i) = translational_N_per_m;
    g.K_p(i + 3, i + 3) = rotational_Nm_per_rad;
    g.K_d(i, i) = 2.0 * std::sqrt(translational_N_per_m);
    g.K_d(i + 3, i + 3) = 2.0 * std::sqrt(rotational_Nm_per_rad);
  }
  return g;
}

Vector6d pose_error(const Eigen::Isometry3d& T_B_EE, const Eigen::Isometry3d& T_B_EE_desired) {
  require_rotation(T_B_EE, "pose_error: T_B_EE");
  require_rotation(T_B_EE_desired, "pose_error: T_B_EE_desired");
  Vector6d e;
  e.head<3>() = T_B_EE.translation() - T_B_EE_desired.translation();
  Eigen::Quaterniond q_cur(T_B_EE.linear());
  const Eigen::Quaterniond q_des(T_B_EE_desired.linear());
  // q and −q are the same rotation; take the one on the desired quaternion's side so that the
  // error below is the rotation by less than π.
  if (q_des.coeffs().dot(q_cur.coeffs()) < 0.0) q_cur.coeffs() = -q_cur.coeffs();
  // The rotation from the current to the desired orientation, in the EE frame; its vector part
  // rotated into base axes, negated: e points from desired to current like the position part.
  const Eigen::Quaterniond q_cur_to_des = q_cur.inverse() * q_des;
  e.tail<3>() = -(T_B_EE.linear() * q_cur_to_des.vec());
  return e;
}

Vector6d external_wrench_B(const Wrench& wrench_R, const Eigen::Isometry3d& T_B_R, const Eigen::Vector3d& p_B_m,
                           double gain_Nm) {
  if (!std::isfinite(gain_Nm)) throw Error(ErrorCode::kInvalidArgument, "external_wrench_B: gain must be finite");
  const Eigen::Matrix3d R_B_R = T_B_R.linear();
  const Eigen::Vector3d F_B = R_B_R * wrench_R.force_R;
  // The torque about R's origin moved to p: M_p = M_o + (o − p) × F.
  const Eigen::Vector3d M_B = R_B_R * wrench_R.torque_R + (T_B_R.translation() - p_B_m).cross(F_B);
  Vector6d w;
  w.head<3>() = gain_Nm * F_B;
  w.tail<3>() = gain_Nm * M_B;
  return w;
}

JointVector nullspace_torque(const Jacobian& J, const JointVector& q_rad, const JointVector& dq_radps,
                             const JointVector& q_rest_rad, double k_null_Nm_per_rad, double d_null_Nms_per_rad) {
  // (Jᵀ)⁺ = (J⁺)ᵀ; the projector I − Jᵀ(Jᵀ)⁺ removes every torque that would act on the TCP.
  const Eigen::Matrix<double, kPandaJoints, 6> Jt = J.transpose();
  const Eigen::JacobiSVD<Eigen::Matrix<double, kPandaJoints, 6>> svd(Jt, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& s = svd.singularValues();
  const double tol = 1e-6 * std::max(1.0, s(0));
  Eigen::Matrix<double, 6, kPandaJoints> Jt_pinv = Eigen::Matrix<double, 6, kPandaJoints>::Zero();
  for (int i = 0; i < s.size(); ++i) {
    if (s(i) > tol) Jt_pinv += (1.0 / s(i)) * svd.matrixV().col(i) * svd.matrixU().col(i).transpose();
  }
  const Eigen::Matrix<double, kPandaJoints, kPandaJoints> P =
      Eigen::Matrix<double, kPandaJoints, kPandaJoints>::Identity() - Jt * Jt_pinv;
  return P * (k_null_Nm_per_rad * (q_rest_rad - q_rad) - d_null_Nms_per_rad * dq_radps);
}

bool TorqueLimitReport::any() const { return count() > 0; }

int TorqueLimitReport::count() const {
  int n = 0;
  for (size_t i = 0; i < static_cast<size_t>(kPandaJoints); ++i) n += int(rate_limited[i]) + int(torque_limited[i]);
  return n;
}

JointVector limit_torque(const JointVector& tau_Nm, const JointVector& tau_previous_Nm, double dt_s,
                         const JointLimits& limits, TorqueLimitReport& report) {
  report = {};
  JointVector out;
  const double max_step = limits.dtau_max_Nmps * dt_s;
  for (int i = 0; i < kPandaJoints; ++i) {
    const auto k = static_cast<size_t>(i);
    double t = tau_Nm[i];
    const double delta = t - tau_previous_Nm[i];
    if (delta > max_step) {
      t = tau_previous_Nm[i] + max_step;
      report.rate_limited[k] = true;
    } else if (delta < -max_step) {
      t = tau_previous_Nm[i] - max_step;
      report.rate_limited[k] = true;
    }
    // Clamping after the rate limit keeps both: the previous torque lies inside ±τ_max, so
    // moving towards the interval only shortens the step.
    if (t > limits.tau_max_Nm[i]) {
      t = limits.tau_max_Nm[i];
      report.torque_limited[k] = true;
    } else if (t < -limits.tau_max_Nm[i]) {
      t = -limits.tau_max_Nm[i];
      report.torque_limited[k] = true;
    }
    out[i] = t;
  }
  return out;
}

ImpedanceController::ImpedanceController(const PandaKinematics& robot, const ImpedanceGains& gains, double dt_s)
    : robot_(robot), dt_s_(dt_s) {
  if (!(dt_s > 0) || !std::isfinite(dt_s)) {
    throw Error(ErrorCode::kInvalidArgument, "ImpedanceController: dt must be finite and > 0");
  }
  set_gains(gains);
}

void ImpedanceController::set_gains(const ImpedanceGains& gains) {
  if (!gains.K_p.allFinite() || !gains.K_d.allFinite()) {
    throw Error(ErrorCode::kInvalidArgument, "ImpedanceController: gains must be finite");
  }
  gains_ = gains;
}

void ImpedanceController::reset(const JointVector& tau_previous_Nm) { tau_prev_ = tau_previous_Nm; }

ControllerOutput ImpedanceController::step(const ControllerInput& in) {
  if (!in.q_rad.allFinite() || !in.dq_radps.allFinite() || !in.tau_nullspace_Nm.allFinite() ||
      !in.tau_feedforward_Nm.allFinite() || !in.wrench_ext_B.allFinite()) {
    throw Error(ErrorCode::kInvalidArgument, "ImpedanceController::step: inputs must be finite");
  }
  ControllerOutput out;
  const PandaPoses T = robot_.forward_kinematics(in.q_rad);
  out.T_B_EE = T[static_cast<size_t>(PandaFrame::kEndEffector)];
  out.J = robot_.jacobian(T, PandaFrame::kEndEffector);
  out.error = pose_error(out.T_B_EE, in.T_B_EE_desired);
  const Vector6d twist_B = out.J * in.dq_radps;
  out.wrench_task_B = -gains_.K_p * out.error - gains_.K_d * twist_B;
  out.tau_task_Nm = out.J.transpose() * out.wrench_task_B;                                                // eq. 20
  out.tau_ext_Nm = out.J.transpose() * in.wrench_ext_B;                                                   // eq. 21
  out.tau_unlimited_Nm = out.tau_task_Nm + in.tau_nullspace_Nm + in.tau_feedforward_Nm + out.tau_ext_Nm;  // eq. 19
  out.tau_Nm = limit_torque(out.tau_unlimited_Nm, tau_prev_, dt_s_, robot_.limits(), out.limits);
  tau_prev_ = out.tau_Nm;
  return out;
}

}  // namespace forcefield::control
