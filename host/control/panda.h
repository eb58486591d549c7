#pragma once
// Kinematics of the Franka Emika Panda (FER) arm from the manufacturer's published modified
// (Craig) Denavit–Hartenberg parameters, with the flange and the standard Franka Hand's
// end-effector (TCP) offset, and the arm's published joint limits.
//
// Frames: B = the robot base (link 0), i = the frame of link i (i = 1 … 7, its z axis the axis of
// joint i), F = the flange, EE = the hand's TCP (between the fingertips). T_B_X maps points from
// frame X into B. Modified DH: T_{i−1,i} = RotX(α_i) · TransX(a_i) · RotZ(θ_i) · TransZ(d_i), the
// row i of the table holding a_{i−1}, α_{i−1} in Craig's notation (Franka's own table lists them
// so). Units: metres, radians, N·m, seconds. No code from libfranka or other projects.
//
// Joint vectors are Eigen 7-vectors (q_rad, dq_radps, tau_Nm); twists and wrenches are 6-vectors
// with the LINEAR part first (v, ω) / (F, M), in base axes unless a name says otherwise.

#include <array>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace forcefield::control {

inline constexpr int kPandaJoints = 7;

using JointVector = Eigen::Matrix<double, kPandaJoints, 1>;
using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Jacobian = Eigen::Matrix<double, 6, kPandaJoints>;

/// One row of the modified-DH table: the transform from frame i−1 to frame i is
/// RotX(alpha_rad) · TransX(a_m) · RotZ(q_i + theta_offset_rad) · TransZ(d_m).
struct DhRow {
  double a_m = 0;
  double d_m = 0;
  double alpha_rad = 0;
  double theta_offset_rad = 0;
};

/// Frames along the chain. kLink1 … kLink7 sit on joints 1 … 7 (z = joint axis).
enum class PandaFrame : int {
  kBase = 0,
  kLink1 = 1,
  kLink2 = 2,
  kLink3 = 3,
  kLink4 = 4,
  kLink5 = 5,
  kLink6 = 6,
  kLink7 = 7,
  kFlange = 8,
  kEndEffector = 9,
};
inline constexpr int kPandaFrameCount = 10;
const char* to_string(PandaFrame frame) noexcept;

/// The published limits of the arm (Franka's datasheet for the Panda / FER, "limits in the
/// joint space"). Torque limits hold for the commanded torque; the torque-rate limit is the
/// same for every joint.
struct JointLimits {
  JointVector q_min_rad, q_max_rad;
  JointVector dq_max_radps;
  JointVector tau_max_Nm;         // |τ_i| ≤ this: 87 N·m (joints 1–4), 12 N·m (5–7)
  double dtau_max_Nmps = 1000.0;  // |dτ_i/dt| ≤ this
  static JointLimits panda();
};

/// Which joints are outside their position or velocity limit (true = violated).
struct JointLimitReport {
  std::array<bool, kPandaJoints> position{}, velocity{};
  bool any() const;
};
JointLimitReport check_joint_limits(const JointLimits& limits, const JointVector& q_rad, const JointVector& dq_radps);

/// Homogeneous transforms of every frame in the base frame, indexed by PandaFrame.
using PandaPoses = std::array<Eigen::Isometry3d, kPandaFrameCount>;

class PandaKinematics {
 public:
  /// The standard arm with the Franka Hand: flange d = 0.107 m after joint 7, TCP 0.1034 m
  /// along the flange z, rotated −45° about it.
  PandaKinematics();
  /// A different tool: T_F_EE maps points from the end-effector frame into the flange frame.
  explicit PandaKinematics(const Eigen::Isometry3d& T_F_EE);

  /// The DH rows of joints 1 … 7 (index 0 … 6) and the fixed flange transform.
  static const std::array<DhRow, kPandaJoints>& dh_table();
  static double flange_d_m() { return 0.107; }
  /// The Franka Hand's offset: TransZ(0.1034 m) · RotZ(−π/4).
  static Eigen::Isometry3d franka_hand_T_F_EE();

  const Eigen::Isometry3d& T_F_EE() const { return T_F_EE_; }
  const JointLimits& limits() const { return limits_; }

  /// T_B_X for every frame X. Throws Error{kInvalidArgument} for a non-finite q.
  PandaPoses forward_kinematics(const JointVector& q_rad) const;
  /// T_B_X of one frame.
  Eigen::Isometry3d pose(const JointVector& q_rad, PandaFrame frame) const;

  /// The geometric Jacobian (base axes, linear rows first) of the point p_X_m fixed in frame X:
  /// [v_B; ω_B] = J · dq. Column i is [z_i × (p − o_i); z_i] for the joints i that move X (joints
  /// 1 … k for kLinkk, all seven for the flange and the end effector) and zero otherwise.
  Jacobian jacobian(const JointVector& q_rad, PandaFrame frame,
                    const Eigen::Vector3d& p_X_m = Eigen::Vector3d::Zero()) const;
  /// Same, from poses already computed.
  Jacobian jacobian(const PandaPoses& T_B, PandaFrame frame,
                    const Eigen::Vector3d& p_X_m = Eigen::Vector3d::Zero()) const;

  /// Damped-least-squares inverse kinematics of the end-effector pose T_B_EE, from q_seed:
  /// iterates on the pose error until ‖position error‖ < 1e-6 m and the rotation error < 1e-6 rad,
  /// keeping q inside the position limits. Returns false (q_out = best found) when it does not
  /// converge in max_iterations. For setting up simulations, not a real-time solver.
  bool inverse_kinematics(const Eigen::Isometry3d& T_B_EE_goal, const JointVector& q_seed_rad, JointVector& q_out_rad,
                          int max_iterations = 500) const;

 private:
  Eigen::Isometry3d T_F_EE_;
  JointLimits limits_;
};

/// The usual "ready" configuration [0, −π/4, 0, −3π/4, 0, π/2, π/4]: hand pointing down, TCP at
/// (0.3069, 0, 0.4869) m in the base frame.
JointVector panda_ready_q();

}  // namespace forcefield::control
