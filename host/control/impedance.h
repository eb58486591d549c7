#pragma once
// The Cartesian impedance controller of the paper (§III-C, eq. 19–21):
//
//   τ_a = τ_task + τ_N + τ_ff + τ_ext,   τ_task = Jᵀ(−K_p·e − K_d·(J·q̇)),   τ_ext = Jᵀ·𝓕_ext,
//
// with J the end-effector Jacobian in base axes (linear rows first), e the pose error, the
// nullspace torque τ_N and the feed-forward τ_ff (gravity, Coriolis) supplied by the caller, and
// the commanded torque limited in rate and magnitude to the arm's limits, each binding reported.
//
// Pose error: e = [p − p_d; e_rot] with e_rot = −R_B_EE · vec(q_EE⁻¹ ⊗ q_d) — the vector part of
// the quaternion that rotates the current orientation onto the desired one, expressed in base
// axes, the current quaternion flipped first to the desired one's hemisphere (the short way
// round). For a small rotation θ about the base axis n̂ from desired to current, e_rot ≈ (θ/2)·n̂:
// a rotational stiffness K is K/2 per radian for small errors (this is the convention of
// libfranka's Cartesian impedance example, written here from that description).
//
// Units: K_p translational N/m and rotational N·m/rad, K_d N·s/m and N·m·s/rad, torques N·m,
// 𝓕_ext = [F (N); M (N·m)] in base axes acting at the end-effector point (the TCP).
//
// 𝓕_ext from the force pass: combine_wrench() returns [Ψ(1/d) in 1/m; torque in (1/m)·m] about
// the reference frame R's origin in R's axes. external_wrench_B() maps it to newtons with a gain
// k_F in N·m (N per 1/m: with k_F = 0.1 N·m an obstacle at d = 5 cm pushes with 0.1·20 = 2 N) and
// re-expresses it in base axes about the TCP.

#include <array>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "control/panda.h"
#include "forcefield/force.h"

namespace forcefield::control {

struct ImpedanceGains {
  Matrix6d K_p = Matrix6d::Zero();  // diag(translational ×3, rotational ×3)
  Matrix6d K_d = Matrix6d::Zero();
  /// Diagonal stiffness and critical damping 2·sqrt(K) (critical for a unit mass / inertia):
  /// the defaults of 150 N/m and 10 N·m/rad.
  static ImpedanceGains diagonal(double translational_N_per_m = 150.0, double rotational_Nm_per_rad = 10.0);
};

/// e = [p − p_d; −R · vec(q⁻¹ q_d)] (see above), base axes. Throws Error{kInvalidPose} for a
/// non-finite or non-rotation pose.
Vector6d pose_error(const Eigen::Isometry3d& T_B_EE, const Eigen::Isometry3d& T_B_EE_desired);

/// Re-expresses a force-pass wrench about frame R (axes of R, torque about R's origin) as a
/// wrench in base axes about the point p_B_m, in newtons: F_B = k·R_B_R·F_R,
/// M_B = k·(R_B_R·T_R + (t_B_R − p_B) × R_B_R·F_R). gain_Nm = k.
Vector6d external_wrench_B(const Wrench& wrench_R, const Eigen::Isometry3d& T_B_R, const Eigen::Vector3d& p_B_m,
                           double gain_Nm);

/// A nullspace term that pulls q towards q_rest_rad without disturbing the end effector:
/// τ_N = (I − Jᵀ·(Jᵀ)⁺)·(K_null·(q_rest − q) − D_null·q̇), (Jᵀ)⁺ the SVD pseudo-inverse.
JointVector nullspace_torque(const Jacobian& J, const JointVector& q_rad, const JointVector& dq_radps,
                             const JointVector& q_rest_rad, double k_null_Nm_per_rad, double d_null_Nms_per_rad);

/// Which joints had their commanded torque limited in the last step.
struct TorqueLimitReport {
  std::array<bool, kPandaJoints> rate_limited{};    // |Δτ| would have exceeded dτ_max·dt
  std::array<bool, kPandaJoints> torque_limited{};  // |τ| would have exceeded τ_max
  bool any() const;
  int count() const;  // number of (joint, limit) pairs that bound
};

struct ControllerInput {
  JointVector q_rad = JointVector::Zero();
  JointVector dq_radps = JointVector::Zero();
  Eigen::Isometry3d T_B_EE_desired = Eigen::Isometry3d::Identity();
  JointVector tau_nullspace_Nm = JointVector::Zero();    // τ_N
  JointVector tau_feedforward_Nm = JointVector::Zero();  // τ_ff
  Vector6d wrench_ext_B = Vector6d::Zero();              // 𝓕_ext [N; N·m], base axes, at the TCP
};

struct ControllerOutput {
  JointVector tau_Nm = JointVector::Zero();            // commanded, after both limits
  JointVector tau_unlimited_Nm = JointVector::Zero();  // τ_a of eq. 19 before the limits
  JointVector tau_task_Nm = JointVector::Zero();       // eq. 20
  JointVector tau_ext_Nm = JointVector::Zero();        // eq. 21
  Vector6d error = Vector6d::Zero();                   // e [m; quaternion-vector units]
  Vector6d wrench_task_B = Vector6d::Zero();           // −K_p·e − K_d·J·q̇ [N; N·m]
  Eigen::Isometry3d T_B_EE = Eigen::Isometry3d::Identity();
  Jacobian J = Jacobian::Zero();
  TorqueLimitReport limits;
};

class ImpedanceController {
 public:
  ImpedanceController(const PandaKinematics& robot, const ImpedanceGains& gains = ImpedanceGains::diagonal(),
                      double dt_s = 0.001);

  /// One control step of dt_s. The torque rate is limited against the torque commanded in the
  /// previous step (reset() sets it; zero at construction), then the torque to ±τ_max.
  ControllerOutput step(const ControllerInput& in);
  void reset(const JointVector& tau_previous_Nm = JointVector::Zero());

  const ImpedanceGains& gains() const { return gains_; }
  void set_gains(const ImpedanceGains& gains);
  double dt_s() const { return dt_s_; }
  const JointVector& previous_tau_Nm() const { return tau_prev_; }

 private:
  const PandaKinematics& robot_;
  ImpedanceGains gains_;
  double dt_s_;
  JointVector tau_prev_ = JointVector::Zero();
};

/// Applies the rate limit (against tau_previous_Nm over dt_s) and then the magnitude limit to
/// tau_Nm, reporting what bound. Exposed for tests and for callers with their own control law.
JointVector limit_torque(const JointVector& tau_Nm, const JointVector& tau_previous_Nm, double dt_s,
                         const JointLimits& limits, TorqueLimitReport& report);

}  // namespace forcefield::control
