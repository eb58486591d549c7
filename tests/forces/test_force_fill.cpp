// §III-A.3: observed-cell threshold v and the completion of partly observed neighbourhoods
// (wavefront fill rules and the plane fit).

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "force_test_support.h"
#include "forcefield/error.h"
#include "forcefield/force.h"

namespace forcefield {
namespace {

using test::cosine;
using test::kTestVoxelM;

constexpr double kRandomHolesCosine = 0.99;   // 30 % of the cells missing vs intact, dimensionless
constexpr double kOccludedSideCosine = 0.95;  // a half-space of the cells missing vs intact
constexpr double kFillTolerance = 1e-12;      // metres
constexpr double kRemovedFraction = 0.30;

ForceParams params_ns(int n, int step, FillRule rule) {
  ForceParams p;
  p.n = n;
  p.step = step;
  p.sigma_samples = default_sigma_samples(n);
  p.fill = rule;
  return p;
}

TEST(ForceFill, SingleSourceGivesDistancePlusValue) {
  const int n = 3;
  const double spacing = 0.02;
  for (FillRule rule : {FillRule::kNearestSource, FillRule::kMinArrival}) {
    std::vector<double> values(27, -7.0);
    std::vector<uint8_t> observed(27, 0);
    values[13] = 0.05;  // centre
    observed[13] = 1;
    wavefront_fill(n, spacing, rule, values, observed);
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) {
        for (int c = 0; c < 3; ++c) {
          const double dist = spacing * std::sqrt(double((a - 1) * (a - 1) + (b - 1) * (b - 1) + (c - 1) * (c - 1)));
          EXPECT_NEAR(values[size_t((a * 3 + b) * 3 + c)], 0.05 + dist, kFillTolerance);
        }
      }
    }
  }
}

TEST(ForceFill, TiesGoToTheLowestIndexAndMinArrivalPrefersTheLowerSum) {
  // Cell 13 (centre) unobserved; its equidistant neighbours 4 (a−1) and 22 (a+1) observed with
  // different values, every other cell farther away is unobserved.
  const double spacing = 0.01;
  std::vector<uint8_t> observed(27, 0);
  observed[4] = observed[22] = 1;
  std::vector<double> values(27, 0.0);
  values[4] = 0.09;
  values[22] = 0.03;
  std::vector<double> nearest = values, arrival = values;
  wavefront_fill(3, spacing, FillRule::kNearestSource, nearest, observed);
  EXPECT_NEAR(nearest[13], 0.09 + spacing, kFillTolerance);  // tie → index 4
  wavefront_fill(3, spacing, FillRule::kMinArrival, arrival, observed);
  EXPECT_NEAR(arrival[13], 0.03 + spacing, kFillTolerance);  // lower value + distance
  // Observed cells are never changed.
  EXPECT_EQ(nearest[4], 0.09);
  EXPECT_EQ(arrival[22], 0.03);
}

TEST(ForceFill, RejectsBadArguments) {
  std::vector<double> values(27, 0.0);
  std::vector<uint8_t> none(27, 0), some(27, 1);
  EXPECT_THROW(wavefront_fill(3, 0.01, FillRule::kNearestSource, values, none), Error);
  EXPECT_THROW(wavefront_fill(3, 0.0, FillRule::kNearestSource, values, some), Error);
  EXPECT_THROW(wavefront_fill(5, 0.01, FillRule::kNearestSource, values, some), Error);
  EXPECT_THROW(wavefront_fill(3, 0.01, FillRule::kPlaneFit, values, some), Error);
}

TEST(ForceFill, NeverRunsBelowTheThreshold) {
  const VolumeConfig config = test::test_config();
  VolumeData data =
      test::tsdf_volume(config, test::plane_sdf(Eigen::Vector3d(0.1, 0, 0), Eigen::Vector3d(1, 0.2, 0.1)));
  const Eigen::Vector3d pt(0.155, 0.305, 0.305);
  std::vector<uint32_t> rank(27);  // cells are kept in a fixed shuffled order
  std::iota(rank.begin(), rank.end(), 0u);
  std::shuffle(rank.begin(), rank.end(), std::mt19937(99));
  for (double v : {0.5, 0.3, 1.0}) {
    ForceParams p;
    p.min_observed_fraction = v;
    const uint32_t need = min_observed_cells(p);
    ASSERT_EQ(need, uint32_t(std::ceil(v * 27 - 1e-9)));
    for (uint32_t keep : {need - 1, need}) {
      if (keep > 27) continue;
      const test::ScopedRemoval holes(config, data, pt, p,
                                      [&](int, int, int, int cell) { return rank[size_t(cell)] >= keep; });
      const ForceResult r = compute_force_cpu(config, data, pt, p);
      SCOPED_TRACE("v=" + std::to_string(v) + " observed=" + std::to_string(keep));
      EXPECT_EQ(r.observed_count, keep);
      EXPECT_DOUBLE_EQ(r.observed_fraction, keep / 27.0);
      if (keep < need) {
        EXPECT_EQ(r.status, force_status::kInsufficientlyObserved);
        EXPECT_EQ(r.filled, 0u);
        EXPECT_EQ(r.force_W, Eigen::Vector3d::Zero());
      } else {
        EXPECT_TRUE(r.status & force_status::kOk);
        EXPECT_EQ(r.filled, keep < 27 ? 1u : 0u);
      }
    }
  }
}

TEST(ForceFill, PlaneFitThroughCoplanarCellsHasNoDirection) {
  // Only one layer of cells observed (possible for v ≤ 1/3): the plane fit is singular; the
  // result is "zero gradient", no NaN, while the wavefront rules still extrapolate.
  const VolumeConfig config = test::test_config();
  VolumeData data = test::tsdf_volume(config, test::plane_sdf(Eigen::Vector3d(0.1, 0, 0), Eigen::Vector3d::UnitX()));
  const Eigen::Vector3d pt(0.155, 0.305, 0.305);
  ForceParams p;
  p.min_observed_fraction = 1.0 / 3.0;
  const test::ScopedRemoval holes(config, data, pt, p, [](int a, int, int, int) { return a >= 0; });
  const ForceResult fit = compute_force_cpu(config, data, pt, p);
  EXPECT_EQ(fit.status, force_status::kZeroGradient | force_status::kDistanceFallback);  // p removed
  EXPECT_EQ(fit.filled, 1u);
  EXPECT_TRUE(fit.force_W.allFinite() && fit.gradient_W.allFinite() && std::isfinite(fit.distance_m));
  p.fill = FillRule::kNearestSource;
  const ForceResult nearest = compute_force_cpu(config, data, pt, p);
  ASSERT_EQ(nearest.status & force_status::kOk, force_status::kOk);
  EXPECT_GE(cosine(nearest.force_W, Eigen::Vector3d::UnitX()), 0.9999);
}

TEST(ForceFill, CellsOutsideTheVolumeCountAsUnobserved) {
  const VolumeConfig config = test::test_config();
  VolumeData data = test::tsdf_volume(config, test::plane_sdf(Eigen::Vector3d(0, 0, 0.1), Eigen::Vector3d::UnitZ()));
  const ForceParams p;  // n = 3, s = 2
  // Voxel (0, 32, 16): the a = −1 layer lies outside, 18 of 27 cells remain.
  const ForceResult edge = compute_force_cpu(config, data, config.voxel_center_m(0, 32, 16), p);
  EXPECT_EQ(edge.observed_count, 18u);
  EXPECT_EQ(edge.filled, 1u);
  ASSERT_TRUE(edge.status & force_status::kOk);
  EXPECT_GE(cosine(edge.force_W, Eigen::Vector3d::UnitZ()), 0.9999);
  // Voxel (0, 0, 16): two layers outside, 12 of 27 < ceil(0.5·27) = 14.
  const ForceResult corner = compute_force_cpu(config, data, config.voxel_center_m(0, 0, 16), p);
  EXPECT_EQ(corner.observed_count, 12u);
  EXPECT_EQ(corner.status, force_status::kInsufficientlyObserved);
}

struct Scene {
  std::string name;
  test::Sdf sdf;
  std::function<Eigen::Vector3d(std::mt19937&)> point;  // a point inside the usable band
};

std::vector<Scene> scenes() {
  const Eigen::Vector3d c(0.32, 0.32, 0.32);
  const Eigen::Vector3d n = Eigen::Vector3d(1, 2, 3).normalized();
  const Eigen::Vector3d t1 = n.cross(Eigen::Vector3d::UnitX()).normalized(), t2 = n.cross(t1);
  return {
      {"tilted plane", test::plane_sdf(c, n),
       [=](std::mt19937& rng) {
         std::uniform_real_distribution<double> d(0.02, 0.08), lateral(-0.1, 0.1);
         return Eigen::Vector3d(c + d(rng) * n + lateral(rng) * t1 + lateral(rng) * t2);
       }},
      {"sphere", test::sphere_sdf(c, 0.1),
       [=](std::mt19937& rng) {
         std::normal_distribution<double> g;
         std::uniform_real_distribution<double> d(0.02, 0.08);
         return Eigen::Vector3d(c + (0.1 + d(rng)) * Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized());
       }},
  };
}

/// Cosines between the force with cells removed and the intact force over `trials` voxel-centred
/// points; removal(a, b, c, cell, normal) picks the cells, normal = the analytic gradient.
template <typename Removal>
std::vector<double> removal_cosines(const Scene& scene, const ForceParams& p, int trials, Removal removal) {
  const VolumeConfig config = test::test_config();
  VolumeData data = test::tsdf_volume(config, scene.sdf);
  std::mt19937 rng(1234);
  std::vector<double> cosines;
  for (int t = 0; t < trials; ++t) {
    const Eigen::Vector3d pt = test::snap_to_voxel_centre(config, scene.point(rng));
    const ForceResult intact = compute_force_cpu(config, data, pt, p);
    EXPECT_EQ(intact.status, force_status::kOk);
    const Eigen::Vector3d normal = test::sdf_gradient(scene.sdf, pt).normalized();
    auto pick = removal(rng, normal);
    const test::ScopedRemoval holes(config, data, pt, p, pick);
    const ForceResult r = compute_force_cpu(config, data, pt, p);
    EXPECT_TRUE(r.status & force_status::kOk);
    EXPECT_EQ(r.filled, 1u);
    cosines.push_back(cosine(r.force_W, intact.force_W));
  }
  return cosines;
}

/// 30 % of the n³ cells, chosen at random (fixed seed).
auto random_holes(int n) {
  return [n](std::mt19937& rng, const Eigen::Vector3d&) {
    const int cells = n * n * n;
    std::vector<int> order(static_cast<size_t>(cells));
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    std::vector<uint8_t> hole(static_cast<size_t>(cells), 0);
    for (int i = 0; i < int(std::lround(kRemovedFraction * cells)); ++i) hole[size_t(order[size_t(i)])] = 1;
    return [hole](int, int, int, int cell) { return hole[size_t(cell)] != 0; };
  };
}

/// Every cell strictly on one side of the plane through the centre with normal `side(normal)`.
template <typename Side>
auto half_space(Side side) {
  return [side](std::mt19937&, const Eigen::Vector3d& normal) {
    const Eigen::Vector3d m = side(normal);
    return [m](int a, int b, int c, int) { return Eigen::Vector3d(a, b, c).dot(m) > 1e-9; };
  };
}
const auto kFarSide = [](const Eigen::Vector3d& n) { return n; };                     // away from the surface
const auto kNearSide = [](const Eigen::Vector3d& n) { return Eigen::Vector3d(-n); };  // towards it
const auto kLateralSide = [](const Eigen::Vector3d& n) {                              // beside the point
  return Eigen::Vector3d(n.cross(Eigen::Vector3d(0.3, 0.5, 0.7)).normalized());
};

constexpr int kTrials = 60;

TEST(ForceFill, RandomHolesKeepTheDirection) {
  // Plane fit (default) with the paper's n = 3, s = 2, and first arrival with n = 5, s = 1.
  for (const ForceParams& p : {params_ns(3, 2, FillRule::kPlaneFit), params_ns(5, 1, FillRule::kPlaneFit),
                               params_ns(5, 1, FillRule::kMinArrival)}) {
    for (const Scene& scene : scenes()) {
      const auto cosines = removal_cosines(scene, p, kTrials, random_holes(p.n));
      EXPECT_GE(*std::min_element(cosines.begin(), cosines.end()), kRandomHolesCosine)
          << scene.name << " n=" << p.n << " fill=" << int(p.fill);
    }
  }
}

TEST(ForceFill, RandomHolesWithThePapersNearestSourceRule) {
  // Documented behaviour, not a goal: the nearest-source fill overestimates (distance + value is
  // an upper bound), so single draws fall well below 0.99 (worst ≈ 0.3 for n = 3); only the
  // median holds up, and only for n = 5.
  const ForceParams p = params_ns(5, 1, FillRule::kNearestSource);
  for (const Scene& scene : scenes()) {
    auto cosines = removal_cosines(scene, p, kTrials, random_holes(p.n));
    std::nth_element(cosines.begin(), cosines.begin() + kTrials / 2, cosines.end());
    EXPECT_GE(cosines[kTrials / 2], kRandomHolesCosine) << scene.name;
  }
}

TEST(ForceFill, OccludedFarSideKeepsTheDirection) {
  // The side away from the surface (e.g. cells beyond μ, or outside the camera's view): every
  // rule extrapolates it upwards correctly.
  for (const ForceParams& p : {params_ns(3, 2, FillRule::kPlaneFit), params_ns(3, 2, FillRule::kMinArrival),
                               params_ns(5, 1, FillRule::kNearestSource), params_ns(5, 1, FillRule::kPlaneFit)}) {
    for (const Scene& scene : scenes()) {
      const auto cosines = removal_cosines(scene, p, kTrials, half_space(kFarSide));
      EXPECT_GE(*std::min_element(cosines.begin(), cosines.end()), kOccludedSideCosine)
          << scene.name << " n=" << p.n << " fill=" << int(p.fill);
    }
  }
}

TEST(ForceFill, PlaneFitKeepsTheDirectionForAnyOccludedSide) {
  for (const ForceParams& p : {params_ns(3, 2, FillRule::kPlaneFit), params_ns(5, 1, FillRule::kPlaneFit)}) {
    for (const Scene& scene : scenes()) {
      for (const auto& [side_name, cosines] :
           {std::pair{"near", removal_cosines(scene, p, kTrials, half_space(kNearSide))},
            std::pair{"lateral", removal_cosines(scene, p, kTrials, half_space(kLateralSide))}}) {
        EXPECT_GE(*std::min_element(cosines.begin(), cosines.end()), kOccludedSideCosine)
            << scene.name << " " << side_name << " n=" << p.n;
      }
    }
  }
}

TEST(ForceFill, WavefrontRulesCannotRecoverAnOccludedObstacleSide) {
  // Documented hazard of the paper's fill: with the half-space towards the surface missing, the
  // filled cells (upper bounds) sit above the observed ones, ∇C turns round and the force pulls
  // towards the obstacle. (An axis-aligned plane cancels exactly: zero gradient, no force.)
  const Scene tilted = scenes()[0];
  for (FillRule rule : {FillRule::kNearestSource, FillRule::kMinArrival}) {
    const auto cosines = removal_cosines(tilted, params_ns(3, 2, rule), kTrials, half_space(kNearSide));
    EXPECT_LT(*std::max_element(cosines.begin(), cosines.end()), 0.0) << int(rule);
  }
}

}  // namespace
}  // namespace forcefield
