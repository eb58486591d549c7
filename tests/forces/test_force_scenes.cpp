// Accuracy of the force on volumes holding the exact truncated signed distance of analytic scenes
// (plane, sphere, side of a capped cylinder), every voxel observed.

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "force_test_support.h"
#include "forcefield/force.h"

namespace forcefield {
namespace {

using test::cosine;
using test::kTestMuM;
using test::kTestVoxelM;

constexpr double kPlaneCosine = 0.9999;          // direction vs the plane normal, dimensionless
constexpr double kCurvedCosine = 0.999;          // direction vs the analytic gradient (sphere, cylinder)
constexpr double kMagnitudeRelTolerance = 0.01;  // |F| vs Ψ(1/d_true), relative
constexpr double kUnitGradientTolerance = 1e-6;  // ‖∇C‖ of an untruncated plane vs 1, m/m

ForceParams params_ns(int n, int step) {
  ForceParams p;
  p.n = n;
  p.step = step;
  p.sigma_samples = default_sigma_samples(n);
  return p;
}

/// μ − β·n·s/2: the paper's (§III-A.3) usable distance, metres, with the step s included.
double usable_band_m(const ForceParams& p) { return kTestMuM - kTestVoxelM * p.n * p.step / 2.0; }

std::string describe(const ForceParams& p) { return "n=" + std::to_string(p.n) + " s=" + std::to_string(p.step); }

const std::vector<ForceParams> kNeighbourhoods = {params_ns(3, 2), params_ns(3, 1), params_ns(5, 1)};

TEST(ForceScenes, PlaneDirectionIsTheNormalAndMagnitudeIsPsiOfDistance) {
  const VolumeConfig config = test::test_config();
  const Eigen::Vector3d origin(0.32, 0.30, 0.28);
  for (const Eigen::Vector3d& normal :
       {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, -1, 0), Eigen::Vector3d(1, 2, 3).normalized(),
        Eigen::Vector3d(-0.3, 0.5, -0.8).normalized()}) {
    const test::Sdf sdf = test::plane_sdf(origin - 0.12 * normal, normal);
    VolumeData data = test::tsdf_volume(config, sdf);
    const Eigen::Vector3d t1 = normal.cross(Eigen::Vector3d(0.6, 0.7, 0.2)).normalized();
    const Eigen::Vector3d t2 = normal.cross(t1);
    for (ForceParams p : kNeighbourhoods) {
      int checked = 0;
      for (DistanceSampling sampling : {DistanceSampling::kNearest, DistanceSampling::kTrilinear}) {
        p.distance = sampling;
        for (double d = kTestVoxelM; d < usable_band_m(p); d += 0.0071) {
          for (double lateral : {-0.05, 0.0, 0.037}) {
            Eigen::Vector3d pt = origin + (d - 0.12) * normal + lateral * t1 - 0.5 * lateral * t2;
            // Nearest reads the voxel holding p: put p on a voxel centre to compare with d(p).
            if (sampling == DistanceSampling::kNearest) pt = test::snap_to_voxel_centre(config, pt);
            const double d_true = sdf(pt);
            if (d_true <= 0 || d_true >= usable_band_m(p)) continue;
            const ForceResult r = compute_force_cpu(config, data, pt, p);
            SCOPED_TRACE(describe(p) + " d=" + std::to_string(d_true));
            ASSERT_EQ(r.status, force_status::kOk);
            EXPECT_GE(cosine(r.force_W, normal), kPlaneCosine);
            EXPECT_NEAR(r.force_W.norm(), clamp_force(d_true, p.clamp, p.f_max),
                        kMagnitudeRelTolerance * clamp_force(d_true, p.clamp, p.f_max));
            EXPECT_EQ(r.filled, 0u);
            ++checked;
          }
        }
      }
      EXPECT_GT(checked, 40) << describe(p);
    }
  }
}

/// Directions spread over the sphere (fixed seed).
std::vector<Eigen::Vector3d> directions(int count) {
  std::mt19937 rng(20240917);
  std::normal_distribution<double> normal;
  std::vector<Eigen::Vector3d> dirs;
  for (int i = 0; i < count; ++i) dirs.push_back(Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized());
  return dirs;
}

TEST(ForceScenes, SphereDirectionInsideTheUsableBand) {
  const VolumeConfig config = test::test_config();
  const Eigen::Vector3d centre(0.32, 0.32, 0.32);
  const double radius = 0.10;
  const test::Sdf sdf = test::sphere_sdf(centre, radius);
  VolumeData data = test::tsdf_volume(config, sdf);
  for (const ForceParams& p : kNeighbourhoods) {
    int checked = 0;
    for (const Eigen::Vector3d& dir : directions(40)) {
      for (double d = kTestVoxelM; d < usable_band_m(p); d += 0.013) {
        const Eigen::Vector3d pt = test::snap_to_voxel_centre(config, centre + (radius + d) * dir);
        if (sdf(pt) <= 0 || sdf(pt) >= usable_band_m(p)) continue;
        const ForceResult r = compute_force_cpu(config, data, pt, p);
        SCOPED_TRACE(describe(p) + " d=" + std::to_string(sdf(pt)));
        ASSERT_EQ(r.status, force_status::kOk);
        EXPECT_GE(cosine(r.force_W, test::sdf_gradient(sdf, pt)), kCurvedCosine);
        EXPECT_NEAR(r.distance_m, sdf(pt), 1e-6);  // trilinear at a voxel centre = that voxel
        ++checked;
      }
    }
    EXPECT_GT(checked, 200);
  }
}

TEST(ForceScenes, CylinderSideDirectionInsideTheUsableBand) {
  const VolumeConfig config = test::test_config();
  const Eigen::Vector3d centre(0.32, 0.32, 0.32);
  const double radius = 0.08, half_height = 0.15;
  const test::Sdf sdf = test::capped_cylinder_sdf(centre, radius, half_height);
  VolumeData data = test::tsdf_volume(config, sdf);
  for (const ForceParams& p : kNeighbourhoods) {
    int checked = 0;
    for (int i = 0; i < 24; ++i) {
      const double angle = 2 * std::numbers::pi * (i + 0.3) / 24;
      const Eigen::Vector3d radial(std::cos(angle), std::sin(angle), 0);
      for (double z : {-0.04, 0.0, 0.05}) {
        for (double d = kTestVoxelM; d < usable_band_m(p); d += 0.011) {
          const Eigen::Vector3d pt =
              test::snap_to_voxel_centre(config, centre + (radius + d) * radial + Eigen::Vector3d(0, 0, z));
          if (sdf(pt) <= 0 || sdf(pt) >= usable_band_m(p)) continue;
          const ForceResult r = compute_force_cpu(config, data, pt, p);
          SCOPED_TRACE(describe(p) + " d=" + std::to_string(sdf(pt)));
          ASSERT_EQ(r.status, force_status::kOk);
          const Eigen::Vector3d g = test::sdf_gradient(sdf, pt);
          EXPECT_NEAR(g.z(), 0.0, 1e-9);  // really the side, not a cap
          EXPECT_GE(cosine(r.force_W, g), kCurvedCosine);
          ++checked;
        }
      }
    }
    EXPECT_GT(checked, 500) << describe(p);
  }
}

TEST(ForceScenes, OffCentrePointsSeeTheGradientOfTheirVoxelCentre) {
  // ∇C is evaluated at the centre of the voxel holding p, so on a sphere of radius r the
  // direction can be off by up to atan((√3/2)·β / r): the bound below, computed per point.
  const VolumeConfig config = test::test_config();
  const Eigen::Vector3d centre(0.32, 0.32, 0.32);
  const double radius = 0.10;
  const test::Sdf sdf = test::sphere_sdf(centre, radius);
  VolumeData data = test::tsdf_volume(config, sdf);
  const ForceParams p;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> dist(kTestVoxelM, usable_band_m(p) - kTestVoxelM);
  for (const Eigen::Vector3d& dir : directions(200)) {
    const Eigen::Vector3d pt = centre + (radius + dist(rng)) * dir;
    const ForceResult r = compute_force_cpu(config, data, pt, p);
    ASSERT_EQ(r.status, force_status::kOk);
    const double r_m = (pt - centre).norm();
    const double bound = std::cos(std::atan(std::sqrt(3.0) / 2 * kTestVoxelM / r_m)) - 1e-4;
    EXPECT_GE(cosine(r.force_W, test::sdf_gradient(sdf, pt)), bound);
    // Trilinear d: the sphere's distance is curved, error below β²/(2r) + rounding.
    EXPECT_NEAR(r.distance_m, sdf(pt), kTestVoxelM * kTestVoxelM / r_m + 1e-6);
  }
}

TEST(ForceScenes, StepTradesAccuracyBandForReach) {
  // Plane x = 0.1 m; voxel centres sit at d = 0.005 + k·β. Neighbourhood cells farther than μ
  // read μ (truncated).
  const VolumeConfig config = test::test_config();
  const test::Sdf sdf = test::plane_sdf(Eigen::Vector3d(0.1, 0, 0), Eigen::Vector3d::UnitX());
  VolumeData data = test::tsdf_volume(config, sdf);
  const ForceParams s1 = params_ns(3, 1), s2 = params_ns(3, 2);
  const auto at = [](double d) { return Eigen::Vector3d(0.1 + d, 0.305, 0.305); };

  // Reach: at d = μ + 1.5β every s = 1 cell is truncated (flat: no force), while the s = 2
  // neighbourhood still reaches a cell at μ − 0.5β and finds the direction.
  const double far_d = kTestMuM + 1.5 * kTestVoxelM;
  const ForceResult r1 = compute_force_cpu(config, data, at(far_d), s1);
  EXPECT_EQ(r1.status, force_status::kZeroGradient);
  EXPECT_EQ(r1.force_W, Eigen::Vector3d::Zero());
  const ForceResult r2 = compute_force_cpu(config, data, at(far_d), s2);
  ASSERT_EQ(r2.status, force_status::kOk);
  EXPECT_GE(cosine(r2.force_W, Eigen::Vector3d::UnitX()), kPlaneCosine);
  EXPECT_NEAR(r2.gradient_W.norm(), 0.125, kUnitGradientTolerance);  // (μ − (μ − ½β)) / (2·2β)
  // d itself reads μ there (the voxel is truncated): the magnitude is Ψ(1/μ), an underestimate.
  EXPECT_NEAR(r2.distance_m, kTestMuM, 1e-6);

  // Accuracy band: d + h·s·β < μ keeps every cell untruncated. At d = μ − 1.5β that holds for
  // s = 1 (‖∇C‖ = 1) but not for s = 2, whose far layer reads μ (‖∇C‖ = 0.875).
  const double near_d = kTestMuM - 1.5 * kTestVoxelM;
  EXPECT_NEAR(compute_force_cpu(config, data, at(near_d), s1).gradient_W.norm(), 1.0, kUnitGradientTolerance);
  EXPECT_NEAR(compute_force_cpu(config, data, at(near_d), s2).gradient_W.norm(), 0.875, kUnitGradientTolerance);
  // Inside the paper's band μ − β·n·s/2 both are exact.
  for (const ForceParams& p : {s1, s2}) {
    const double d = usable_band_m(p) - 0.5 * kTestVoxelM;
    EXPECT_NEAR(compute_force_cpu(config, data, at(d), p).gradient_W.norm(), 1.0, kUnitGradientTolerance);
  }
}

TEST(ForceScenes, TruncatedAsUnobservedExtendsTheBandThroughTheFill) {
  const VolumeConfig config = test::test_config();
  const test::Sdf sdf = test::plane_sdf(Eigen::Vector3d(0.1, 0, 0), Eigen::Vector3d::UnitX());
  VolumeData data = test::tsdf_volume(config, sdf);
  const auto at = [](double d) { return Eigen::Vector3d(0.1 + d, 0.305, 0.305); };

  // n = 3, s = 2 at d = μ − 1.5β: the far layer is truncated. Read as data it flattens the
  // gradient (0.875); read as unobserved it is filled from the plane and ∇C is exact again.
  ForceParams p = params_ns(3, 2);
  const double d = kTestMuM - 1.5 * kTestVoxelM;
  EXPECT_NEAR(compute_force_cpu(config, data, at(d), p).gradient_W.norm(), 0.875, kUnitGradientTolerance);
  p.truncated_as_unobserved = true;
  for (FillRule rule : {FillRule::kPlaneFit, FillRule::kNearestSource, FillRule::kMinArrival}) {
    p.fill = rule;
    const ForceResult r = compute_force_cpu(config, data, at(d), p);
    ASSERT_EQ(r.status, force_status::kOk) << int(rule);
    EXPECT_EQ(r.filled, 1u);
    EXPECT_NEAR(r.gradient_W.norm(), 1.0, kUnitGradientTolerance) << int(rule);
  }

  // Beyond μ (d = μ + 0.5β), n = 5, s = 1, v = 0.3: two observed layers, the plane fit
  // extrapolates both ∇C and d (the centre voxel itself is truncated).
  p = params_ns(5, 1);
  p.truncated_as_unobserved = true;
  p.min_observed_fraction = 0.3;
  const double beyond = kTestMuM + 0.5 * kTestVoxelM;
  const ForceResult r = compute_force_cpu(config, data, at(beyond), p);
  ASSERT_EQ(r.status & force_status::kOk, force_status::kOk);
  EXPECT_NEAR(r.observed_fraction, 0.4, 1e-12);
  EXPECT_NEAR(r.gradient_W.norm(), 1.0, kUnitGradientTolerance);
  EXPECT_NEAR(r.distance_m, beyond, 1e-6);
  EXPECT_NEAR(r.force_W.norm(), clamp_force(beyond, p.clamp, p.f_max), 1e-6);
}

}  // namespace
}  // namespace forcefield
