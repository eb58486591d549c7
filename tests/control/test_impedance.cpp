// The Cartesian impedance controller of eq. 19–21: pose error, torques on a known error, the
// torque-rate and torque limits, the external wrench mapping and the nullspace projector.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "control/impedance.h"
#include "control/panda.h"
#include "forcefield/error.h"

namespace forcefield::control {
namespace {

constexpr double kPi = std::numbers::pi;

Eigen::Isometry3d pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = p;
  return T;
}

TEST(PoseError, TranslationAndRotationFollowTheConvention) {
  const Eigen::Matrix3d R_d = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  // Pure translation: e = p − p_d, no rotation part.
  Vector6d e = pose_error(pose(R_d, {0.1, 0.2, 0.3}), pose(R_d, {0.1, 0.25, 0.28}));
  EXPECT_LT((e.head<3>() - Eigen::Vector3d(0, -0.05, 0.02)).norm(), 1e-15);
  EXPECT_LT(e.tail<3>().norm(), 1e-15);
  // Current = desired rotated by θ about the BASE axis n̂: e_rot = sin(θ/2)·n̂, for either sign of
  // the stored quaternion.
  const Eigen::Vector3d n = Eigen::Vector3d(0.3, -0.5, 0.8).normalized();
  for (const double theta : {0.01, 0.3, 1.0, 2.5}) {
    const Eigen::Matrix3d R = Eigen::AngleAxisd(theta, n).toRotationMatrix() * R_d;
    e = pose_error(pose(R, Eigen::Vector3d::Zero()), pose(R_d, Eigen::Vector3d::Zero()));
    EXPECT_LT((e.tail<3>() - std::sin(theta / 2) * n).norm(), 1e-12) << "theta " << theta;
  }
  EXPECT_THROW(pose_error(pose(2.0 * R_d, Eigen::Vector3d::Zero()), pose(R_d, Eigen::Vector3d::Zero())), Error);
}

TEST(PoseError, TakesTheShortWayRound) {
  // 3 rad about z one way is 2π − 3 rad the other: the error must be the short rotation, about −z.
  const Eigen::Matrix3d R = Eigen::AngleAxisd(3.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Vector6d e = pose_error(pose(R, Eigen::Vector3d::Zero()), Eigen::Isometry3d::Identity());
  EXPECT_NEAR(e[5], std::sin(3.0 / 2), 1e-12);  // sin(θ/2) > 0 along +z for θ = 3 < π
  const Eigen::Matrix3d R2 = Eigen::AngleAxisd(3.5, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Vector6d e2 = pose_error(pose(R2, Eigen::Vector3d::Zero()), Eigen::Isometry3d::Identity());
  EXPECT_NEAR(e2[5], -std::sin((2 * kPi - 3.5) / 2), 1e-12);  // 3.5 rad = −(2π − 3.5) about z
}

// At the ready configuration, desired = current + 3 cm in +z, dq = 0: the task wrench is
// K_p·Δp = (0, 0, 4.5) N and τ = J_vᵀ·F. With q1 = q3 = q5 = 0 the joint axes 1, 3, 5, 7 lie in
// the x–z plane through the TCP, so a vertical force gives them no torque... except joint 1, whose
// axis is vertical: also zero. Joints 2, 4, 6 (axes ±y) get τ_i = (z_i × (p − o_i))·F, from the
// hand working in test_panda.cpp (TCP p = (0.306890, 0, 0.486882)):
//   joint 2: z2 = +y, o2 = (0, 0, 0.333):         (y × r)_z = −r_x = −0.306890 → τ2 = −1.381005
//   joint 4: z4 = −y, o4 = (−0.165110, 0, 0.614782): −(y × r)_z = r_x = 0.472000 → τ4 = 2.124000
//   joint 6: z6 = −y, o6 = (0.218890, 0, 0.697282):  r_x = 0.088 → τ6 = 0.396000
TEST(ImpedanceController, TorquesOnAKnownErrorMatchTheHandWorking) {
  const PandaKinematics robot;
  ImpedanceController c(robot);  // 150 N/m, 10 N·m/rad, critical damping
  const JointVector q = panda_ready_q();
  ControllerInput in;
  in.q_rad = q;
  Eigen::Isometry3d T = robot.pose(q, PandaFrame::kEndEffector);
  T.translation() += Eigen::Vector3d(0, 0, 0.03);
  in.T_B_EE_desired = T;
  c.reset();
  // Take the torque rate out of the picture for this check: start from the expected torque.
  JointVector expected;
  expected << 0, -0.306890 * 4.5, 0, 0.472 * 4.5, 0, 0.088 * 4.5, 0;
  c.reset(expected);
  const ControllerOutput out = c.step(in);
  std::printf("  tau for +3 cm in z at ready: [%.4f %.4f %.4f %.4f %.4f %.4f %.4f] N*m\n", out.tau_Nm[0], out.tau_Nm[1],
              out.tau_Nm[2], out.tau_Nm[3], out.tau_Nm[4], out.tau_Nm[5], out.tau_Nm[6]);
  EXPECT_LT((out.tau_task_Nm - expected).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_LT((out.tau_Nm - expected).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_LT((out.wrench_task_B - (Vector6d() << 0, 0, 4.5, 0, 0, 0).finished()).norm(), 1e-12);
  EXPECT_FALSE(out.limits.any());
}

TEST(ImpedanceController, DampingExternalNullspaceAndFeedForwardAddUp) {
  const PandaKinematics robot;
  const ImpedanceGains g = ImpedanceGains::diagonal();
  EXPECT_DOUBLE_EQ(g.K_p(0, 0), 150.0);
  EXPECT_DOUBLE_EQ(g.K_p(5, 5), 10.0);
  EXPECT_DOUBLE_EQ(g.K_d(1, 1), 2 * std::sqrt(150.0));
  EXPECT_DOUBLE_EQ(g.K_d(4, 4), 2 * std::sqrt(10.0));
  ImpedanceController c(robot, g);
  ControllerInput in;
  in.q_rad = panda_ready_q();
  in.dq_radps << 0.01, -0.02, 0.03, 0.01, -0.01, 0.02, 0.005;
  in.T_B_EE_desired = robot.pose(in.q_rad, PandaFrame::kEndEffector);  // no pose error
  in.wrench_ext_B << 1, -2, 0.5, 0.1, 0.0, -0.2;
  in.tau_nullspace_Nm << 0.1, 0.2, 0.3, 0.4, 0.05, 0.06, 0.07;
  in.tau_feedforward_Nm << 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07;
  const Jacobian J = robot.jacobian(in.q_rad, PandaFrame::kEndEffector);
  const JointVector expected = J.transpose() * (-g.K_d * (J * in.dq_radps)) + in.tau_nullspace_Nm +
                               in.tau_feedforward_Nm + J.transpose() * in.wrench_ext_B;
  c.reset(expected);
  const ControllerOutput out = c.step(in);
  EXPECT_LT((out.tau_unlimited_Nm - expected).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((out.tau_ext_Nm - J.transpose() * in.wrench_ext_B).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT(out.error.norm(), 1e-12);
}

TEST(ImpedanceController, TorqueRateAndTorqueLimitsBindAndAreReported) {
  const PandaKinematics robot;
  ImpedanceController c(robot, ImpedanceGains::diagonal(), 0.001);
  ControllerInput in;
  in.q_rad = panda_ready_q();
  Eigen::Isometry3d T = robot.pose(in.q_rad, PandaFrame::kEndEffector);
  T.translation() += Eigen::Vector3d(0, 0, 0.03);
  in.T_B_EE_desired = T;
  // From zero torque the +3 cm error asks for 1.38, 2.12 and 0.40 N·m at joints 2, 4, 6; in
  // 1 ms the rate limit of 1000 N·m/s allows 1 N·m.
  c.reset();
  ControllerOutput out = c.step(in);
  EXPECT_NEAR(out.tau_Nm[1], -1.0, 1e-12);
  EXPECT_NEAR(out.tau_Nm[3], 1.0, 1e-12);
  EXPECT_NEAR(out.tau_Nm[5], 0.396, 1e-5);
  EXPECT_TRUE(out.limits.rate_limited[1]);
  EXPECT_TRUE(out.limits.rate_limited[3]);
  EXPECT_FALSE(out.limits.rate_limited[5]);
  EXPECT_FALSE(out.limits.torque_limited[1]);
  // Joint 2 catches up in the second step (1.38 N·m), joint 4 (2.12 N·m) only in the third.
  out = c.step(in);
  EXPECT_NEAR(out.tau_Nm[1], -0.306890 * 4.5, 1e-5);
  EXPECT_FALSE(out.limits.rate_limited[1]);
  EXPECT_NEAR(out.tau_Nm[3], 2.0, 1e-12);
  EXPECT_TRUE(out.limits.rate_limited[3]);
  out = c.step(in);
  EXPECT_NEAR(out.tau_Nm[3], 0.472 * 4.5, 1e-5);
  EXPECT_FALSE(out.limits.any());

  // A huge feed-forward: joint 1 saturates at 87 N·m, joint 5 at 12 N·m.
  JointVector prev;
  prev << 86.5, 0, 0, 0, 11.8, 0, 0;
  c.reset(prev);
  in.tau_feedforward_Nm << 500, 0, 0, 0, 500, 0, 0;
  out = c.step(in);
  EXPECT_DOUBLE_EQ(out.tau_Nm[0], 87.0);
  EXPECT_DOUBLE_EQ(out.tau_Nm[4], 12.0);
  EXPECT_TRUE(out.limits.torque_limited[0]);
  EXPECT_TRUE(out.limits.torque_limited[4]);
  EXPECT_TRUE(out.limits.rate_limited[0]);  // 500 is also far more than 1 N·m away
  EXPECT_FALSE(out.limits.torque_limited[1]);
  std::printf("  limits bound: %d (joint, limit) pairs\n", out.limits.count());
}

TEST(ExternalWrench, MapsTheForcePassWrenchToNewtonsAboutTheTcp) {
  // Wrench about R with R rotated 90° about z and offset: F_R = (1, 0, 0) 1/m, T_R = (0, 0, 0.5).
  Wrench w;
  w.force_R = Eigen::Vector3d(1, 0, 0);
  w.torque_R = Eigen::Vector3d(0, 0, 0.5);
  const Eigen::Isometry3d T_B_R =
      pose(Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix(), {0.4, 0, 0.3});
  // About R's own origin: rotated only, times the gain.
  Vector6d W = external_wrench_B(w, T_B_R, T_B_R.translation(), 2.0);
  EXPECT_LT((W.head<3>() - Eigen::Vector3d(0, 2, 0)).norm(), 1e-12);
  EXPECT_LT((W.tail<3>() - Eigen::Vector3d(0, 0, 1)).norm(), 1e-12);
  // About a point 0.1 m below R's origin: M = M_o + (o − p) × F = (0,0,1) + (0,0,0.1) × (0,2,0).
  W = external_wrench_B(w, T_B_R, T_B_R.translation() - Eigen::Vector3d(0, 0, 0.1), 2.0);
  EXPECT_LT(
      (W.tail<3>() - (Eigen::Vector3d(0, 0, 1) + Eigen::Vector3d(0, 0, 0.1).cross(Eigen::Vector3d(0, 2, 0)))).norm(),
      1e-12);
}

TEST(Nullspace, TheTorqueDoesNotActOnTheEndEffector) {
  const PandaKinematics robot;
  const JointVector q = panda_ready_q();
  JointVector q_rest = q;
  q_rest[2] += 0.3;  // ask joint 3 (the redundant elbow swing) to move
  const Jacobian J = robot.jacobian(q, PandaFrame::kEndEffector);
  const JointVector tau_N = nullspace_torque(J, q, JointVector::Zero(), q_rest, 10.0, 2 * std::sqrt(10.0));
  EXPECT_GT(tau_N.norm(), 0.1);
  // τ_N ⟂ range(Jᵀ) ⇔ J·τ_N = 0: no TCP wrench reaches it and it does no work along any TCP motion.
  EXPECT_LT((J * tau_N).norm(), 1e-10 * tau_N.norm());
}

}  // namespace
}  // namespace forcefield::control
