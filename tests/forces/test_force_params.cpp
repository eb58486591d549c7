// Parameter validation, statuses (outside, inside, flat, fallback), Ψ, the batch API.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "force_test_support.h"
#include "forcefield/error.h"
#include "forcefield/force.h"

namespace forcefield {
namespace {

using test::cosine;
using test::kTestMuM;
using test::kTestVoxelM;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kForceTolerance = 1e-9;  // 1/m

void expect_invalid(const ForceParams& p, const std::string& field) {
  try {
    validate(p);
    ADD_FAILURE() << field << " accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

TEST(ForceParams, DefaultsAreValid) {
  const ForceParams p;
  EXPECT_NO_THROW(validate(p));
  EXPECT_EQ(p.n, 3);
  EXPECT_EQ(p.step, 2);
  EXPECT_DOUBLE_EQ(p.sigma_samples, default_sigma_samples(p.n));
  EXPECT_EQ(min_observed_cells(p), 14u);  // ceil(0.5 · 27)
}

TEST(ForceParams, EachInvalidFieldIsNamed) {
  for (int n : {1, 2, 4, -3, kMaxNeighbourhoodSize + 2}) {
    ForceParams p;
    p.n = n;
    expect_invalid(p, "ForceParams.n");
  }
  for (int s : {0, -2}) {
    ForceParams p;
    p.step = s;
    expect_invalid(p, "ForceParams.step");
  }
  for (double sigma : {0.0, -1.0, std::nan(""), kInf}) {
    ForceParams p;
    p.sigma_samples = sigma;
    expect_invalid(p, "ForceParams.sigma_samples");
  }
  for (double v : {0.0, -0.1, 1.0001, std::nan("")}) {
    ForceParams p;
    p.min_observed_fraction = v;
    expect_invalid(p, "ForceParams.min_observed_fraction");
  }
  for (double f : {0.0, -5.0, kInf, std::nan("")}) {
    ForceParams p;
    p.f_max = f;
    expect_invalid(p, "ForceParams.f_max");
  }
  ForceParams p;
  p.clamp = static_cast<ForceClamp>(7);
  expect_invalid(p, "ForceParams.clamp");
  p = ForceParams{};
  p.distance = static_cast<DistanceSampling>(2);
  expect_invalid(p, "ForceParams.distance");
  p = ForceParams{};
  p.fill = static_cast<FillRule>(3);
  expect_invalid(p, "ForceParams.fill");
  // compute_forces_cpu validates too.
  const VolumeConfig config = test::test_config();
  const VolumeData data = test::tsdf_volume(config, [](const Eigen::Vector3d&) { return 1.0; });
  p = ForceParams{};
  p.step = 0;
  const std::vector<Eigen::Vector3d> pts = {Eigen::Vector3d::Constant(0.3)};
  EXPECT_THROW(compute_forces_cpu(config, data, pts, p), Error);
}

TEST(ForceParams, MinObservedCellsRoundsUp) {
  ForceParams p;
  for (const auto& [v, expected] :
       {std::pair{0.5, 14u}, std::pair{1.0, 27u}, std::pair{1.0 / 3.0, 9u}, std::pair{0.01, 1u}, std::pair{0.3, 9u}}) {
    p.min_observed_fraction = v;
    EXPECT_EQ(min_observed_cells(p), expected) << v;
  }
  p.n = 5;
  p.min_observed_fraction = 0.5;
  EXPECT_EQ(min_observed_cells(p), 63u);
}

class ForceInputs : public ::testing::Test {
 protected:
  VolumeConfig config = test::test_config();
  test::Sdf sdf = test::sphere_sdf(Eigen::Vector3d(0.32, 0.32, 0.32), 0.1);
  VolumeData data = test::tsdf_volume(config, sdf);
};

TEST_F(ForceInputs, NonFiniteControlPointIsAnErrorNamingItsIndex) {
  const std::vector<Eigen::Vector3d> pts = {Eigen::Vector3d::Constant(0.3), Eigen::Vector3d(0.3, std::nan(""), 0.3)};
  try {
    compute_forces_cpu(config, data, pts, ForceParams{});
    ADD_FAILURE() << "accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("control point 1"), std::string::npos) << e.what();
  }
  EXPECT_THROW(compute_force_cpu(config, data, Eigen::Vector3d(kInf, 0, 0), ForceParams{}), Error);
}

TEST_F(ForceInputs, TooManyControlPointsIsAnError) {
  const std::vector<Eigen::Vector3d> ok(kMaxControlPoints, Eigen::Vector3d::Constant(0.45));
  EXPECT_EQ(compute_forces_cpu(config, data, ok, ForceParams{}).size(), kMaxControlPoints);
  const std::vector<Eigen::Vector3d> too_many(kMaxControlPoints + 1, Eigen::Vector3d::Constant(0.45));
  EXPECT_THROW(compute_forces_cpu(config, data, too_many, ForceParams{}), Error);
}

TEST_F(ForceInputs, VolumeDataMustCoverTheVolume) {
  VolumeData partial = data;
  partial.origin = {1, 0, 0};
  EXPECT_THROW(compute_force_cpu(config, partial, Eigen::Vector3d::Constant(0.3), ForceParams{}), Error);
  VolumeData short_data = data;
  short_data.weight.pop_back();
  EXPECT_THROW(compute_force_cpu(config, short_data, Eigen::Vector3d::Constant(0.3), ForceParams{}), Error);
}

TEST_F(ForceInputs, OutsideTheVolumeIsAStatusWithZeroForce) {
  const double edge = double(test::kTestDims) * kTestVoxelM;
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(-0.001, 0.3, 0.3), Eigen::Vector3d(0.3, edge, 0.3),
                                   Eigen::Vector3d(0.3, 0.3, 5.0), Eigen::Vector3d(-1e300, 0, 0)}) {
    const ForceResult r = compute_force_cpu(config, data, p, ForceParams{});
    EXPECT_EQ(r.status, force_status::kOutsideVolume);
    EXPECT_EQ(r.force_W, Eigen::Vector3d::Zero());
    EXPECT_EQ(r.observed_count, 0u);
  }
  // The minimum corner itself is inside.
  EXPECT_NE(compute_force_cpu(config, data, Eigen::Vector3d::Zero(), ForceParams{}).status,
            force_status::kOutsideVolume);
}

TEST_F(ForceInputs, InsideAnObjectPushesOutAtFMax) {
  const Eigen::Vector3d centre(0.32, 0.32, 0.32);
  for (ForceClamp clamp : {ForceClamp::kTanh, ForceClamp::kHard}) {
    ForceParams p;
    p.clamp = clamp;
    for (double depth : {0.005, 0.03, 0.06}) {
      const Eigen::Vector3d dir = Eigen::Vector3d(0.3, -0.8, 0.5).normalized();
      const Eigen::Vector3d pt = test::snap_to_voxel_centre(config, centre + (0.1 - depth) * dir);
      const ForceResult r = compute_force_cpu(config, data, pt, p);
      EXPECT_EQ(r.status, force_status::kOk | force_status::kInsideObject);
      EXPECT_LT(r.distance_m, 0.0);
      EXPECT_TRUE(r.force_W.allFinite());
      EXPECT_NEAR(r.force_W.norm(), p.f_max, kForceTolerance);
      EXPECT_GE(cosine(r.force_W, pt - centre), 0.999);  // outwards
    }
  }
}

TEST(ForceStatus, OnTheSurfaceIsInsideAndFinite) {
  // Plane through voxel centres: d = 0 exactly at the control point.
  const VolumeConfig config = test::test_config();
  const double x0 = config.voxel_center_m(20, 0, 0).x();
  const VolumeData data =
      test::tsdf_volume(config, test::plane_sdf(Eigen::Vector3d(x0, 0, 0), Eigen::Vector3d::UnitX()));
  const ForceResult r = compute_force_cpu(config, data, config.voxel_center_m(20, 30, 30), ForceParams{});
  EXPECT_EQ(r.distance_m, 0.0);
  EXPECT_EQ(r.status, force_status::kOk | force_status::kInsideObject);
  EXPECT_NEAR(r.force_W.x(), ForceParams{}.f_max, kForceTolerance);
}

TEST(ForceStatus, FlatFreeSpaceGivesZeroForceWithoutNaN) {
  const VolumeConfig config = test::test_config();
  const VolumeData data = test::tsdf_volume(config, [](const Eigen::Vector3d&) { return 1.0; });  // all μ
  const ForceResult r = compute_force_cpu(config, data, Eigen::Vector3d::Constant(0.3), ForceParams{});
  EXPECT_EQ(r.status, force_status::kZeroGradient);
  EXPECT_EQ(r.force_W, Eigen::Vector3d::Zero());
  EXPECT_TRUE(r.gradient_W.allFinite());
  EXPECT_NEAR(r.distance_m, kTestMuM, 1e-6);
  // Deep inside (all −μ): zero gradient and inside, still no force and no NaN.
  const VolumeData solid = test::tsdf_volume(config, [](const Eigen::Vector3d&) { return -1.0; });
  const ForceResult s = compute_force_cpu(config, solid, Eigen::Vector3d::Constant(0.3), ForceParams{});
  EXPECT_EQ(s.status, force_status::kZeroGradient | force_status::kInsideObject);
  EXPECT_EQ(s.force_W, Eigen::Vector3d::Zero());
}

TEST(ForceStatus, TrilinearFallsBackToNearestNextToAnUnobservedVoxel) {
  const VolumeConfig config = test::test_config();
  const test::Sdf sdf = test::plane_sdf(Eigen::Vector3d(0.1, 0, 0), Eigen::Vector3d::UnitX());
  VolumeData data = test::tsdf_volume(config, sdf);
  const Eigen::Vector3d pt(0.1 + 0.052, 0.303, 0.307);  // voxel (15, 30, 30), off its centre
  const ForceResult trilinear = compute_force_cpu(config, data, pt, ForceParams{});
  EXPECT_EQ(trilinear.status, force_status::kOk);
  EXPECT_NEAR(trilinear.distance_m, 0.052, 1e-6);               // exact for a plane
  data.weight[size_t(config.linear_index(14, 30, 30))] = 0.0f;  // a trilinear corner, not a cell
  const ForceResult fallback = compute_force_cpu(config, data, pt, ForceParams{});
  EXPECT_EQ(fallback.status, force_status::kOk | force_status::kDistanceFallback);
  EXPECT_EQ(fallback.filled, 0u);
  EXPECT_NEAR(fallback.distance_m, sdf(config.voxel_center_m(15, 30, 30)), 1e-6);
  ForceParams nearest;
  nearest.distance = DistanceSampling::kNearest;
  EXPECT_EQ(compute_force_cpu(config, data, pt, nearest).status, force_status::kOk);
}

TEST(ForceClampShape, HardAndTanhSaturateAndStayFinite) {
  const double f_max = 50.0;  // 1/m
  for (double d : {1.0, 0.1, 0.05, 0.03}) {
    EXPECT_DOUBLE_EQ(clamp_force(d, ForceClamp::kHard, f_max), std::min(1.0 / d, f_max));
    EXPECT_DOUBLE_EQ(clamp_force(d, ForceClamp::kTanh, f_max), f_max * std::tanh(1.0 / d / f_max));
  }
  EXPECT_DOUBLE_EQ(clamp_force(0.01, ForceClamp::kHard, f_max), f_max);
  // Far away tanh ≈ 1/d (relative error ≈ (1/(d F_max))²/3).
  EXPECT_NEAR(clamp_force(1.0, ForceClamp::kTanh, f_max), 1.0, 1e-3);
  double previous = 0;
  for (double d : {1.0, 0.1, 0.01, 1e-3, 1e-9, 1e-300, 4.9e-324, 0.0, -0.01, -1e9}) {
    for (ForceClamp shape : {ForceClamp::kHard, ForceClamp::kTanh}) {
      const double f = clamp_force(d, shape, f_max);
      EXPECT_TRUE(std::isfinite(f)) << d;
      EXPECT_LE(f, f_max) << d;
      if (d <= 0) {
        EXPECT_EQ(f, f_max) << d;
      }
    }
    const double f = clamp_force(d, ForceClamp::kTanh, f_max);
    EXPECT_GE(f, previous) << d;  // non-increasing in d
    previous = f;
  }
  EXPECT_THROW(clamp_force(1.0, ForceClamp::kHard, 0.0), Error);
  EXPECT_THROW(clamp_force(1.0, static_cast<ForceClamp>(9), 1.0), Error);
}

TEST_F(ForceInputs, BatchEqualsSinglePointsAndIsDeterministic) {
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 50; ++i) pts.push_back(Eigen::Vector3d(0.2 + 0.005 * i, 0.31 + 0.001 * i, 0.44));
  const auto a = compute_forces_cpu(config, data, pts, ForceParams{});
  const auto b = compute_forces_cpu(config, data, pts, ForceParams{});
  ASSERT_EQ(a.size(), pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    const ForceResult one = compute_force_cpu(config, data, pts[i], ForceParams{});
    EXPECT_EQ(a[i].force_W, b[i].force_W);
    EXPECT_EQ(a[i].force_W, one.force_W);
    EXPECT_EQ(a[i].status, one.status);
  }
  EXPECT_TRUE(compute_forces_cpu(config, data, {}, ForceParams{}).empty());
}

}  // namespace
}  // namespace forcefield
