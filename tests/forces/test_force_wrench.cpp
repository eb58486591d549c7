// Wrench of several control points, eq. 16–18.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "forcefield/error.h"
#include "forcefield/force.h"

namespace forcefield {
namespace {

constexpr double kWrenchTolerance = 1e-12;  // force units (1/m) and force units · m

ForceResult ok_force(const Eigen::Vector3d& F_W) {
  ForceResult r;
  r.force_W = F_W;
  r.status = force_status::kOk;
  return r;
}

Eigen::Matrix4d pose(const Eigen::Matrix3d& R_W_R, const Eigen::Vector3d& t_W_R) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = R_W_R;
  T.topRightCorner<3, 1>() = t_W_R;
  return T;
}

constexpr double kBigFMax = 1e9;  // no clamping

TEST(ForceWrench, SymmetricPointsWithEqualForcesGiveNoTorque) {
  const Eigen::Vector3d t_W_R(0.4, -0.2, 0.9);
  const Eigen::Vector3d F(0.3, -2.0, 5.0), offset(0.05, 0.02, -0.03);
  const std::vector<ForceResult> results = {ok_force(F), ok_force(F)};
  const std::vector<Eigen::Vector3d> pts = {t_W_R + offset, t_W_R - offset};
  const Wrench w = combine_wrench(results, pts, pose(Eigen::Matrix3d::Identity(), t_W_R), kBigFMax);
  EXPECT_EQ(w.n_cp, 2u);
  EXPECT_LT((w.force_R - F).norm(), kWrenchTolerance);  // eq. 16: the mean
  EXPECT_LT(w.torque_R.norm(), kWrenchTolerance);
  EXPECT_EQ(w.scale, 1.0);
}

TEST(ForceWrench, SinglePointGivesPCrossF) {
  const Eigen::Matrix3d R_W_R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, -1).normalized()).toRotationMatrix();
  const Eigen::Vector3d t_W_R(0.1, 0.2, 0.3), p_W(0.5, -0.1, 0.6), F_W(1.0, 4.0, -2.0);
  const std::vector<ForceResult> results = {ok_force(F_W)};
  const std::vector<Eigen::Vector3d> pts = {p_W};
  const Wrench w = combine_wrench(results, pts, pose(R_W_R, t_W_R), kBigFMax);
  const Eigen::Vector3d p_R = R_W_R.transpose() * (p_W - t_W_R);
  const Eigen::Vector3d F_R = R_W_R.transpose() * F_W;
  EXPECT_LT((w.force_R - F_R).norm(), kWrenchTolerance);
  EXPECT_LT((w.torque_R - p_R.cross(F_R)).norm(), kWrenchTolerance);  // eq. 18
  // The torque is frame-covariant: rotated back to W it is (p_W − t) × F_W.
  EXPECT_LT((R_W_R * w.torque_R - (p_W - t_W_R).cross(F_W)).norm(), kWrenchTolerance);
}

TEST(ForceWrench, RotatingTheReferenceFrameRotatesTheForce) {
  // R rotated +90° about z: the world's +x is R's −y (eq. 17 read as R_R_W · F).
  const Eigen::Matrix3d R_W_R = Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const std::vector<ForceResult> results = {ok_force(Eigen::Vector3d(3, 0, 0))};
  const std::vector<Eigen::Vector3d> pts = {Eigen::Vector3d::Zero()};
  const Wrench w = combine_wrench(results, pts, pose(R_W_R, Eigen::Vector3d::Zero()), kBigFMax);
  EXPECT_LT((w.force_R - Eigen::Vector3d(0, -3, 0)).norm(), kWrenchTolerance);
  // A negative component keeps its sign (a literal abs() of eq. 17 would flip it).
  const std::vector<ForceResult> neg = {ok_force(Eigen::Vector3d(-3, 0, 0))};
  EXPECT_LT(
      (combine_wrench(neg, pts, pose(R_W_R, Eigen::Vector3d::Zero()), kBigFMax).force_R - Eigen::Vector3d(0, 3, 0))
          .norm(),
      kWrenchTolerance);
}

TEST(ForceWrench, OnlyPointsThatProducedAForceCount) {
  std::vector<ForceResult> results = {ok_force(Eigen::Vector3d(2, 0, 0)), ForceResult{}, ForceResult{},
                                      ok_force(Eigen::Vector3d(0, 4, 0))};
  results[1].status = force_status::kZeroGradient;
  results[2].status = force_status::kOutsideVolume;
  results[2].force_W = Eigen::Vector3d(100, 100, 100);  // ignored whatever it holds
  const std::vector<Eigen::Vector3d> pts = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(),
                                            Eigen::Vector3d(std::nan(""), 0, 0), Eigen::Vector3d::Zero()};
  const Wrench w = combine_wrench(results, pts, Eigen::Matrix4d::Identity(), kBigFMax);
  EXPECT_EQ(w.n_cp, 2u);
  EXPECT_LT((w.force_R - Eigen::Vector3d(1, 2, 0)).norm(), kWrenchTolerance);
  // Inside-object points produce a force and count.
  results[1].status = force_status::kOk | force_status::kInsideObject;
  results[1].force_W = Eigen::Vector3d(0, 0, 6);
  EXPECT_EQ(combine_wrench(results, pts, Eigen::Matrix4d::Identity(), kBigFMax).n_cp, 3u);
  // No contributing point: zero wrench.
  const std::vector<ForceResult> none = {ForceResult{}};
  const std::vector<Eigen::Vector3d> one = {Eigen::Vector3d::Zero()};
  const Wrench empty = combine_wrench(none, one, Eigen::Matrix4d::Identity(), kBigFMax);
  EXPECT_EQ(empty.n_cp, 0u);
  EXPECT_EQ(empty.force_R, Eigen::Vector3d::Zero());
  EXPECT_EQ(empty.torque_R, Eigen::Vector3d::Zero());
}

TEST(ForceWrench, ClampingScalesTheWholeWrench) {
  const double f_max = 10.0;
  const std::vector<ForceResult> results = {ok_force(Eigen::Vector3d(0, 40, 0))};
  const std::vector<Eigen::Vector3d> pts = {Eigen::Vector3d(0.5, 0, 0)};
  const Wrench w = combine_wrench(results, pts, Eigen::Matrix4d::Identity(), f_max);
  EXPECT_NEAR(w.force_R.norm(), f_max, kWrenchTolerance);
  EXPECT_NEAR(w.scale, 0.25, kWrenchTolerance);
  EXPECT_LT((w.torque_R - Eigen::Vector3d(0, 0, 0.5 * 10.0)).norm(), kWrenchTolerance);  // same factor
  // Below the limit nothing changes.
  EXPECT_EQ(combine_wrench(results, pts, Eigen::Matrix4d::Identity(), 100.0).scale, 1.0);
}

TEST(ForceWrench, PureCoupleIsClampedAtTheLongestLeverArm) {
  const double f_max = 10.0;
  const std::vector<ForceResult> results = {ok_force(Eigen::Vector3d(0, 30, 0)), ok_force(Eigen::Vector3d(0, -30, 0))};
  const std::vector<Eigen::Vector3d> pts = {Eigen::Vector3d(0.2, 0, 0), Eigen::Vector3d(-0.2, 0, 0)};
  const Wrench w = combine_wrench(results, pts, Eigen::Matrix4d::Identity(), f_max);
  EXPECT_LT(w.force_R.norm(), kWrenchTolerance);
  // Unclamped: mean of 0.2·30 and 0.2·30 about z = 6; the limit is f_max · 0.2 = 2.
  EXPECT_NEAR(w.torque_R.z(), 2.0, kWrenchTolerance);
  EXPECT_NEAR(w.scale, 1.0 / 3.0, kWrenchTolerance);
}

TEST(ForceWrench, BadInputsThrow) {
  const std::vector<ForceResult> results = {ok_force(Eigen::Vector3d(1, 0, 0))};
  const std::vector<Eigen::Vector3d> pts = {Eigen::Vector3d::Zero()};
  for (double f_max : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    try {
      combine_wrench(results, pts, Eigen::Matrix4d::Identity(), f_max);
      ADD_FAILURE() << f_max;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      EXPECT_NE(std::string(e.what()).find("f_max"), std::string::npos);
    }
  }
  const std::vector<Eigen::Vector3d> two = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  EXPECT_THROW(combine_wrench(results, two, Eigen::Matrix4d::Identity(), 1.0), Error);
  Eigen::Matrix4d sheared = Eigen::Matrix4d::Identity();
  sheared(0, 1) = 0.5;
  try {
    combine_wrench(results, pts, sheared, 1.0);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidPose);
  }
  const std::vector<Eigen::Vector3d> nan_pt = {Eigen::Vector3d(0, std::nan(""), 0)};
  EXPECT_THROW(combine_wrench(results, nan_pt, Eigen::Matrix4d::Identity(), 1.0), Error);
}

}  // namespace
}  // namespace forcefield
