// Panda kinematics: forward kinematics against positions worked out by hand from the DH table,
// the geometric Jacobian against finite differences, Jᵀ and virtual work, control points, limits.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include "control/control_points.h"
#include "control/panda.h"
#include "forcefield/error.h"

namespace forcefield::control {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kHandPositionTolerance_m = 1e-9;  // hand arithmetic is exact to the digits below

JointVector random_q(std::mt19937_64& rng, const JointLimits& l) {
  JointVector q;
  for (int i = 0; i < kPandaJoints; ++i) {
    std::uniform_real_distribution<double> u(l.q_min_rad[i], l.q_max_rad[i]);
    q[i] = u(rng);
  }
  return q;
}

// Modified DH, T_{i−1,i} = RotX(α_{i−1})·TransX(a_{i−1})·RotZ(q_i)·TransZ(d_i), table
//   i   a_{i−1}   d_i     α_{i−1}
//   1   0         0.333   0
//   2   0         0       −π/2
//   3   0         0.316   +π/2
//   4   0.0825    0       +π/2
//   5   −0.0825   0.384   −π/2
//   6   0         0       +π/2
//   7   0.088     0       +π/2
//   F   0         0.107   0        (flange)
//   EE  TransZ(0.1034)·RotZ(−π/4)  (Franka Hand TCP)
// Each step moves the origin by a_{i−1} along the PREVIOUS frame's x (RotX leaves x alone), then
// by d_i along the NEW frame's z.
//
// q = 0. Rotations R_i (accumulated RotX only, RotZ(0) = I):
//   R1 = I, R2 = Rx(−π/2), R3 = Rx(0) = I, R4 = Rx(π/2), R5 = I, R6 = Rx(π/2), R7 = Rx(π).
//   o1 = (0, 0, 0.333)                    d1 along z
//   o2 = o1, o3 = o2 + 0.316·z3 = (0, 0, 0.649)               (z3 = z)
//   o4 = o3 + 0.0825·x3 = (0.0825, 0, 0.649)
//   o5 = o4 − 0.0825·x4 + 0.384·z5 = (0, 0, 1.033)             (x4 = x, z5 = z)
//   o6 = o5, o7 = o6 + 0.088·x6 = (0.088, 0, 1.033)            (x6 = x)
//   flange = o7 + 0.107·z7 = (0.088, 0, 0.926)                 (z7 = Rx(π)·z = −z)
//   TCP = flange + 0.1034·z7 = (0.088, 0, 0.8226); R_EE = Rx(π)·Rz(−π/4).
TEST(PandaKinematics, ForwardKinematicsAtZeroMatchesTheHandWorking) {
  const PandaKinematics robot;
  const PandaPoses T = robot.forward_kinematics(JointVector::Zero());
  const std::vector<std::pair<PandaFrame, Eigen::Vector3d>> expected = {
      {PandaFrame::kLink1, {0, 0, 0.333}},
      {PandaFrame::kLink2, {0, 0, 0.333}},
      {PandaFrame::kLink3, {0, 0, 0.649}},
      {PandaFrame::kLink4, {0.0825, 0, 0.649}},
      {PandaFrame::kLink5, {0, 0, 1.033}},
      {PandaFrame::kLink6, {0, 0, 1.033}},
      {PandaFrame::kLink7, {0.088, 0, 1.033}},
      {PandaFrame::kFlange, {0.088, 0, 0.926}},
      {PandaFrame::kEndEffector, {0.088, 0, 0.8226}},
  };
  for (const auto& [frame, p] : expected) {
    const Eigen::Vector3d got = T[static_cast<size_t>(frame)].translation();
    std::printf("  q=0 %-12s (%.4f, %.4f, %.4f)\n", to_string(frame), got.x(), got.y(), got.z());
    EXPECT_LT((got - p).norm(), kHandPositionTolerance_m) << to_string(frame);
  }
  const Eigen::Matrix3d R_EE = Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitX()).toRotationMatrix() *
                               Eigen::AngleAxisd(-kPi / 4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  EXPECT_LT((T[9].linear() - R_EE).cwiseAbs().maxCoeff(), 1e-12);
}

// q_ready = [0, −π/4, 0, −3π/4, 0, π/2, π/4]. With q1 = q3 = q5 = 0 the arm stays in the x–z
// plane. Writing Ry(φ) for a rotation about the base y axis (Ry(φ)·x = (cos φ, 0, −sin φ),
// Ry(φ)·z = (sin φ, 0, cos φ)), and using Rx(−π/2)·Rz(θ)·Rx(π/2) = Ry(θ), Rx(π/2)·Rz(θ) =
// Ry(−θ)·Rx(π/2):
//   R3 = Ry(q2)                 → o3 = o2 + 0.316·(sin q2, 0, cos q2)
//                                    = (0, 0, 0.333) + 0.316·(−0.707107, 0, 0.707107)
//                                    = (−0.223446, 0, 0.556446)
//   o4 = o3 + 0.0825·x3 = o3 + 0.0825·(cos q2, 0, −sin q2) = (−0.165110, 0, 0.614782)
//   R4 = Ry(q2 − q4)·Rx(π/2), q2 − q4 = π/2; R5 = Ry(π/2)
//   o5 = o4 − 0.0825·x4 + 0.384·z5, x4 = Ry(π/2)·x = (0, 0, −1), z5 = Ry(π/2)·z = (1, 0, 0)
//      = (−0.165110 + 0.384, 0, 0.614782 + 0.0825) = (0.218890, 0, 0.697282)
//   R6 = Ry(q2 − q4 − q6)·Rx(π/2) = Rx(π/2) (q6 = π/2), o6 = o5
//   o7 = o6 + 0.088·x6 = (0.306890, 0, 0.697282), R7 = Rx(π)·Rz(q7), z7 = −z
//   flange = o7 − 0.107·z = (0.306890, 0, 0.590282)
//   TCP = flange − 0.1034·z = (0.306890, 0, 0.486882)
//   R_EE = Rx(π)·Rz(π/4)·Rz(−π/4) = Rx(π) = diag(1, −1, −1): hand pointing down, x forward.
TEST(PandaKinematics, ForwardKinematicsAtReadyMatchesTheHandWorking) {
  const PandaKinematics robot;
  const PandaPoses T = robot.forward_kinematics(panda_ready_q());
  const double s = std::sqrt(0.5);
  const Eigen::Vector3d o3(-0.316 * s, 0, 0.333 + 0.316 * s);
  const Eigen::Vector3d o4 = o3 + 0.0825 * Eigen::Vector3d(s, 0, s);
  const Eigen::Vector3d o5 = o4 + Eigen::Vector3d(0.384, 0, 0.0825);
  const Eigen::Vector3d o7 = o5 + Eigen::Vector3d(0.088, 0, 0);
  const Eigen::Vector3d flange = o7 - Eigen::Vector3d(0, 0, 0.107);
  const Eigen::Vector3d tcp = flange - Eigen::Vector3d(0, 0, 0.1034);
  const std::vector<std::pair<PandaFrame, Eigen::Vector3d>> expected = {
      {PandaFrame::kLink3, o3},        {PandaFrame::kLink4, o4}, {PandaFrame::kLink5, o5},
      {PandaFrame::kLink6, o5},        {PandaFrame::kLink7, o7}, {PandaFrame::kFlange, flange},
      {PandaFrame::kEndEffector, tcp},
  };
  for (const auto& [frame, p] : expected) {
    const Eigen::Vector3d got = T[static_cast<size_t>(frame)].translation();
    std::printf("  ready %-12s (%.6f, %.6f, %.6f)\n", to_string(frame), got.x(), got.y(), got.z());
    EXPECT_LT((got - p).norm(), kHandPositionTolerance_m) << to_string(frame);
  }
  // The rounded values of the working above.
  EXPECT_NEAR(tcp.x(), 0.306890, 1e-6);
  EXPECT_NEAR(tcp.z(), 0.486882, 1e-6);
  EXPECT_LT((T[9].linear() - Eigen::Matrix3d(Eigen::Vector3d(1, -1, -1).asDiagonal())).cwiseAbs().maxCoeff(), 1e-12);
}

// Column-wise finite differences of the frame's point (linear rows) and of its orientation
// (angular rows: log(R(q + h·e_i)·R(q)ᵀ)/h), central, h = 1e-6 rad.
TEST(PandaKinematics, JacobianMatchesFiniteDifferencesAtRandomConfigurations) {
  const PandaKinematics robot;
  std::mt19937_64 rng(6);
  const double h = 1e-6;
  double worst = 0;
  const Eigen::Vector3d offsets[] = {Eigen::Vector3d::Zero(), Eigen::Vector3d(0.03, -0.1, -0.045)};
  for (int trial = 0; trial < 50; ++trial) {
    const JointVector q = random_q(rng, robot.limits());
    for (int f = 1; f < kPandaFrameCount; ++f) {
      const auto frame = static_cast<PandaFrame>(f);
      for (const Eigen::Vector3d& p_X : offsets) {
        const Jacobian J = robot.jacobian(q, frame, p_X);
        Jacobian J_fd;
        for (int i = 0; i < kPandaJoints; ++i) {
          JointVector qp = q, qm = q;
          qp[i] += h;
          qm[i] -= h;
          const Eigen::Isometry3d Tp = robot.pose(qp, frame), Tm = robot.pose(qm, frame);
          J_fd.block<3, 1>(0, i) = (Tp * p_X - Tm * p_X) / (2 * h);
          const Eigen::AngleAxisd dR(Tp.linear() * Tm.linear().transpose());
          J_fd.block<3, 1>(3, i) = dR.angle() * dR.axis() / (2 * h);
        }
        worst = std::max(worst, (J - J_fd).cwiseAbs().maxCoeff());
        ASSERT_LT((J - J_fd).cwiseAbs().maxCoeff(), 1e-7) << "frame " << to_string(frame) << " trial " << trial;
      }
    }
  }
  std::printf("  Jacobian vs central differences: worst entry error %.2e over 50 configs x 9 frames x 2 points\n",
              worst);
}

TEST(PandaKinematics, JacobianColumnsBeyondTheFrameAreZero) {
  const PandaKinematics robot;
  const Jacobian J = robot.jacobian(panda_ready_q(), PandaFrame::kLink4);
  EXPECT_EQ(J.rightCols<3>().norm(), 0.0);
  EXPECT_GT(J.leftCols<4>().norm(), 0.0);
  EXPECT_EQ(robot.jacobian(panda_ready_q(), PandaFrame::kBase).norm(), 0.0);
}

// τ = J_vᵀ·F is the joint torque that does the same virtual work as the force F at the TCP:
// τ·δq = F·δp for every small motion δq, δp = p(q + δq) − p(q).
TEST(PandaKinematics, JacobianTransposeMapsAForceToTorquesOfEqualVirtualWork) {
  const PandaKinematics robot;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0, 1);
  double worst_rel = 0;
  for (int trial = 0; trial < 50; ++trial) {
    const JointVector q = random_q(rng, robot.limits());
    const Eigen::Vector3d F_N(n(rng) * 10, n(rng) * 10, n(rng) * 10);
    Vector6d wrench;
    wrench << F_N, Eigen::Vector3d::Zero();
    const JointVector tau = robot.jacobian(q, PandaFrame::kEndEffector).transpose() * wrench;
    JointVector dq;
    for (int i = 0; i < kPandaJoints; ++i) dq[i] = n(rng);
    const double eps = 1e-6;
    const Eigen::Vector3d dp = robot.pose(q + eps * dq, PandaFrame::kEndEffector).translation() -
                               robot.pose(q - eps * dq, PandaFrame::kEndEffector).translation();
    const double work_cartesian = F_N.dot(dp) / (2 * eps);
    const double work_joint = tau.dot(dq);
    const double rel = std::abs(work_joint - work_cartesian) / std::max(1.0, std::abs(work_cartesian));
    worst_rel = std::max(worst_rel, rel);
    EXPECT_LT(rel, 1e-6) << "trial " << trial;
  }
  std::printf("  virtual work tau.dq vs F.dp: worst relative difference %.2e\n", worst_rel);
}

TEST(PandaKinematics, ControlPointsFollowTheBasePoseAndTheLink) {
  const PandaKinematics robot;
  Eigen::Isometry3d T_W_B = Eigen::Isometry3d::Identity();
  T_W_B.rotate(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()));
  T_W_B.translation() = Eigen::Vector3d(-0.5, 0.2, 0.1);
  const JointVector q = panda_ready_q();
  const std::vector<ControlPoint> points = {{"tcp", PandaFrame::kEndEffector, {0, 0, 0}},
                                            {"tip", PandaFrame::kEndEffector, {0, 0.03, 0}},
                                            {"elbow", PandaFrame::kLink4, {0.01, 0.02, 0.03}}};
  const auto p_W = control_point_positions_W(robot, q, T_W_B, points);
  ASSERT_EQ(p_W.size(), 3u);
  // At ready the TCP is at (0.30689, 0, 0.48688) in B; the EE y axis is −y_B.
  const Eigen::Vector3d tcp_B(0.306890, 0, 0.486882);
  EXPECT_LT((p_W[0] - T_W_B * tcp_B).norm(), 1e-6);
  EXPECT_LT((p_W[1] - T_W_B * (tcp_B + Eigen::Vector3d(0, -0.03, 0))).norm(), 1e-6);
  EXPECT_LT((p_W[2] - T_W_B * (robot.pose(q, PandaFrame::kLink4) * points[2].p_X_m)).norm(), 1e-12);
  EXPECT_EQ(gripper_control_points().size(), 9u);
  EXPECT_GT(gripper_probe_points().size(), gripper_control_points().size());
}

TEST(PandaKinematics, PublishedLimits) {
  const JointLimits l = JointLimits::panda();
  EXPECT_DOUBLE_EQ(l.tau_max_Nm[0], 87.0);
  EXPECT_DOUBLE_EQ(l.tau_max_Nm[3], 87.0);
  EXPECT_DOUBLE_EQ(l.tau_max_Nm[4], 12.0);
  EXPECT_DOUBLE_EQ(l.tau_max_Nm[6], 12.0);
  EXPECT_DOUBLE_EQ(l.dtau_max_Nmps, 1000.0);
  EXPECT_DOUBLE_EQ(l.q_max_rad[3], -0.0698);
  EXPECT_DOUBLE_EQ(l.q_min_rad[5], -0.0175);
  EXPECT_DOUBLE_EQ(l.dq_max_radps[0], 2.175);
  EXPECT_DOUBLE_EQ(l.dq_max_radps[6], 2.61);
  const JointVector ready = panda_ready_q();
  EXPECT_FALSE(check_joint_limits(l, ready, JointVector::Zero()).any());
  JointVector q = ready, dq = JointVector::Zero();
  q[3] = 0.0;   // joint 4 must stay below −0.0698
  dq[6] = 3.0;  // above 2.61
  const JointLimitReport r = check_joint_limits(l, q, dq);
  EXPECT_TRUE(r.position[3]);
  EXPECT_TRUE(r.velocity[6]);
  EXPECT_FALSE(r.position[0]);
}

TEST(PandaKinematics, InverseKinematicsReachesAPoseAndRejectsNonFiniteInput) {
  const PandaKinematics robot;
  Eigen::Isometry3d goal = Eigen::Isometry3d::Identity();
  goal.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
  goal.translation() = Eigen::Vector3d(0.5, 0.25, 0.3);
  JointVector q;
  ASSERT_TRUE(robot.inverse_kinematics(goal, panda_ready_q(), q));
  const Eigen::Isometry3d T = robot.pose(q, PandaFrame::kEndEffector);
  EXPECT_LT((T.translation() - goal.translation()).norm(), 1e-6);
  EXPECT_LT((T.linear() - goal.linear()).cwiseAbs().maxCoeff(), 1e-5);
  JointVector bad = panda_ready_q();
  bad[2] = std::nan("");
  EXPECT_THROW(robot.forward_kinematics(bad), Error);
}

}  // namespace
}  // namespace forcefield::control
