// The capsule solid: exact signed distance, analytic gradient, ray intersection, validation and
// its scene-file type.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <optional>
#include <random>
#include <string>

#include <nlohmann/json.hpp>

#include "forcefield/error.h"
#include "scene/scene.h"
#include "scene/scene_json.h"

namespace forcefield {
namespace {

using Eigen::Vector3d;

// Brute force: the segment sampled at kSegmentSamples + 1 evenly spaced points. The nearest
// sample is at most half a spacing from the true nearest point, so the brute-force distance
// exceeds the exact one by at most length / (2 · kSegmentSamples) (25 µm for 1 m).
constexpr int kSegmentSamples = 20000;
// Finite-difference step and the agreement asked of the analytic gradient (central differences of
// a function whose second derivative is ≤ 1/distance: error ≈ h²/(6·d) ≪ this).
constexpr double kFiniteDifferenceStepM = 1e-6;
constexpr double kGradientTolerance = 1e-5;
// A ray's entry point must lie on the surface to within this (metres).
constexpr double kSurfaceToleranceM = 1e-9;

double brute_force_distance(const Capsule& c, const Vector3d& p) {
  double best = INFINITY;
  for (int i = 0; i <= kSegmentSamples; ++i) {
    const double t = double(i) / kSegmentSamples;
    best = std::min(best, (p - (c.p0_W + t * (c.p1_W - c.p0_W))).norm());
  }
  return best - c.radius_m;
}

class Uniform {
 public:
  explicit Uniform(uint64_t seed) : engine_(seed) {}
  double operator()(double lo, double hi) {
    return lo + (hi - lo) * double(engine_() >> 11) * (1.0 / 9007199254740992.0);
  }
  Vector3d vec(double lo, double hi) { return {(*this)(lo, hi), (*this)(lo, hi), (*this)(lo, hi)}; }

 private:
  std::mt19937_64 engine_;
};

Capsule test_capsule() { return normalized(Capsule{{0.1, -0.2, 0.3}, {0.6, 0.4, -0.1}, 0.15}); }

TEST(Capsule, SignedDistanceAtKnownPoints) {
  const Capsule c = normalized(Capsule{{0, 0, 0}, {0, 0, 1}, 0.1});
  EXPECT_NEAR(signed_distance(c, {0.3, 0, 0.5}), 0.2, 1e-15);    // beside the cylinder part
  EXPECT_NEAR(signed_distance(c, {0, 0, 0.5}), -0.1, 1e-15);     // on the axis: −radius
  EXPECT_NEAR(signed_distance(c, {0, 0, -0.4}), 0.3, 1e-15);     // below p0: to the cap
  EXPECT_NEAR(signed_distance(c, {0.3, 0.4, 1.0}), 0.4, 1e-15);  // at p1's height: radial
  EXPECT_NEAR(signed_distance(c, {0, 0.3, 1.4}), 0.4, 1e-15);    // beyond p1: ball distance 0.5 − 0.1
  EXPECT_NEAR(signed_distance(c, {0.1, 0, 0.2}), 0.0, 1e-15);    // on the surface
  // p0 == p1: a sphere.
  const Capsule ball = normalized(Capsule{{1, 2, 3}, {1, 2, 3}, 0.5});
  EXPECT_NEAR(signed_distance(ball, {1, 2, 5}), 1.5, 1e-15);
  EXPECT_NEAR(signed_distance(Solid(ball), {1, 2, 3}), -0.5, 1e-15);
}

TEST(Capsule, SignedDistanceMatchesBruteForce) {
  const Capsule c = test_capsule();
  const double bound = (c.p1_W - c.p0_W).norm() / (2.0 * kSegmentSamples) + 1e-12;
  Uniform rng(7);
  for (int i = 0; i < 500; ++i) {
    const Vector3d p = rng.vec(-0.6, 1.1);
    const double exact = signed_distance(c, p);
    const double brute = brute_force_distance(c, p);
    EXPECT_LE(exact, brute + 1e-12) << "exact must not exceed any sampled distance";
    EXPECT_NEAR(exact, brute, bound) << p.transpose();
  }
}

TEST(Capsule, GradientMatchesFiniteDifferences) {
  const Capsule c = test_capsule();
  Uniform rng(11);
  int checked = 0;
  for (int i = 0; i < 500; ++i) {
    const Vector3d p = rng.vec(-0.6, 1.1);
    // Skip points near the axis segment, where the SDF has a kink (distance to the segment ≈ 0).
    if (signed_distance(c, p) + c.radius_m < 1e-3) continue;
    Vector3d fd;
    for (int a = 0; a < 3; ++a) {
      Vector3d e = Vector3d::Zero();
      e[a] = kFiniteDifferenceStepM;
      fd[a] = (signed_distance(c, p + e) - signed_distance(c, p - e)) / (2 * kFiniteDifferenceStepM);
    }
    const Vector3d g = sdf_gradient(c, p);
    EXPECT_NEAR(g.norm(), 1.0, 1e-12);
    EXPECT_LT((g - fd).norm(), kGradientTolerance) << p.transpose();
    ++checked;
  }
  EXPECT_GT(checked, 400);
  // On the axis segment: a unit vector perpendicular to the axis (documented choice).
  const Vector3d on_axis = 0.5 * (c.p0_W + c.p1_W);
  const Vector3d g = sdf_gradient(c, on_axis);
  EXPECT_NEAR(g.norm(), 1.0, 1e-12);
  EXPECT_NEAR(g.dot((c.p1_W - c.p0_W).normalized()), 0.0, 1e-12);
  EXPECT_NEAR(sdf_gradient(Capsule{{1, 1, 1}, {1, 1, 1}, 0.2}, {1, 1, 1}).z(), 1.0, 0.0);
}

TEST(Capsule, RayIntersectionIsTheFirstSurfacePoint) {
  const Capsule c = test_capsule();
  Uniform rng(3);
  int hits = 0, misses = 0;
  for (int i = 0; i < 400; ++i) {
    const Vector3d origin = rng.vec(-1.5, 2.0);
    const Vector3d target = 0.5 * (c.p0_W + c.p1_W) + rng.vec(-0.5, 0.5);
    const Vector3d dir = (target - origin) * rng(0.5, 2.0);  // not unit: t is in units of |dir|
    const std::optional<double> t = intersect_ray(c, origin, dir);
    // Sampled along the ray up to well beyond the capsule: the first sample inside.
    const double t_far = 6.0 / dir.norm();
    constexpr int kSteps = 20000;
    std::optional<double> first_inside;
    for (int s = 0; s <= kSteps && !first_inside; ++s) {
      const double ts = t_far * s / kSteps;
      if (signed_distance(c, origin + ts * dir) <= 0) first_inside = ts;
    }
    if (!t) {
      ++misses;
      EXPECT_FALSE(first_inside) << "a sample of the ray lies inside but no hit was reported";
      continue;
    }
    ++hits;
    ASSERT_TRUE(first_inside) << "hit reported at t = " << *t << " but no sample inside";
    EXPECT_GE(*t, 0.0);
    if (signed_distance(c, origin) > 0) {
      EXPECT_NEAR(signed_distance(c, origin + *t * dir), 0.0, kSurfaceToleranceM);
    } else {
      EXPECT_EQ(*t, 0.0);
    }
    EXPECT_LE(*t, *first_inside + 1e-12);
    EXPECT_GT(*t, *first_inside - t_far / kSteps - 1e-12);
  }
  EXPECT_GT(hits, 100);
  EXPECT_GT(misses, 20);
  // Along the axis from below: enters the p0 cap; parallel to the axis outside: misses.
  const Capsule z = normalized(Capsule{{0, 0, 0}, {0, 0, 1}, 0.1});
  EXPECT_NEAR(*intersect_ray(z, {0, 0, -1}, {0, 0, 1}), 0.9, 1e-15);
  EXPECT_FALSE(intersect_ray(z, {0.2, 0, -1}, {0, 0, 1}));
  EXPECT_NEAR(*intersect_ray(z, {-1, 0, 0.5}, {2, 0, 0}), 0.45, 1e-15);
  EXPECT_FALSE(intersect_ray(z, {-1, 0, 0.5}, {-1, 0, 0}));   // pointing away
  EXPECT_EQ(*intersect_ray(z, {0, 0, 0.5}, {1, 0, 0}), 0.0);  // starts inside
  // A sphere-like capsule.
  EXPECT_NEAR(*intersect_ray(Capsule{{0, 0, 0}, {0, 0, 0}, 0.5}, {0, 0, 2}, {0, 0, -1}), 1.5, 1e-15);
}

TEST(Capsule, SceneUnionAndRenderSeeTheCapsule) {
  Scene scene;
  scene.add(Capsule{{-0.2, 0, 1.0}, {0.2, 0, 1.0}, 0.05});
  const Intrinsics K = pinhole(100, 100, 49.5, 49.5, 100, 100);
  const DepthImage depth = render_depth(scene, K, Eigen::Matrix4d::Identity(), 0.1, 3.0);
  // The pixel nearest the principal point looks along +z at the capsule's near side: z = 0.95.
  EXPECT_NEAR(depth.at(50, 50), 0.95, 1e-3);
  EXPECT_EQ(depth.at(50, 0), 0.0f);  // far above it
}

TEST(Capsule, ValidationNamesTheField) {
  const auto message = [](const Capsule& c) -> std::string {
    try {
      normalized(c);
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_EQ(message({{0, 0, NAN}, {0, 0, 1}, 0.1}), "p0: must be finite");
  EXPECT_EQ(message({{0, 0, 0}, {INFINITY, 0, 1}, 0.1}), "p1: must be finite");
  EXPECT_EQ(message({{0, 0, 0}, {0, 0, 1}, 0.0}), "radius: must be finite and > 0");
  EXPECT_EQ(message({{0, 0, 0}, {0, 0, 1}, -0.1}), "radius: must be finite and > 0");
  EXPECT_EQ(message({{0, 0, 0}, {0, 0, 1}, NAN}), "radius: must be finite and > 0");
  Scene scene;
  EXPECT_THROW(scene.add(Capsule{{0, 0, 0}, {0, 0, 1}, -1}), Error);
  EXPECT_TRUE(scene.empty());
}

nlohmann::json capsule_scene() {
  return nlohmann::json::parse(R"({
    "solids": [{"type": "capsule", "p0": [0, 0, 0.1], "p1": [0, 0.2, 0.4], "radius": 0.06}],
    "camera": {"width": 64, "height": 48, "fx": 60, "fy": 60, "cx": 31.5, "cy": 23.5,
               "min_depth_m": 0.1, "max_depth_m": 3.0},
    "trajectory": {"type": "orbit", "center": [0, 0, 0], "radius_m": 0.8, "height_m": 0.5,
                   "start_deg": 0, "end_deg": 90, "frames": 2}
  })");
}

TEST(Capsule, SceneJsonReadsTheCapsuleType) {
  const SceneSpec spec = parse_scene_spec(capsule_scene().dump(), ".");
  ASSERT_EQ(spec.scene.solids().size(), 1u);
  const auto* c = std::get_if<Capsule>(&spec.scene.solids()[0]);
  ASSERT_NE(c, nullptr);
  EXPECT_EQ(c->p0_W, Vector3d(0, 0, 0.1));
  EXPECT_EQ(c->p1_W, Vector3d(0, 0.2, 0.4));
  EXPECT_EQ(c->radius_m, 0.06);
}

TEST(Capsule, SceneJsonErrorsNameTheKeyPath) {
  const auto error = [](const std::function<void(nlohmann::json&)>& mutate) -> std::string {
    nlohmann::json j = capsule_scene();
    mutate(j);
    try {
      parse_scene_spec(j.dump(), ".");
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_EQ(error([](auto& j) { j["solids"][0]["radius"] = 0; }), "scene: solids[0].radius: must be finite and > 0");
  EXPECT_EQ(error([](auto& j) { j["solids"][0]["radius"] = -0.5; }), "scene: solids[0].radius: must be finite and > 0");
  EXPECT_EQ(error([](auto& j) { j["solids"][0].erase("p1"); }), "scene: solids[0].p1: missing required key");
  EXPECT_EQ(error([](auto& j) {
              j["solids"][0]["p0"] = {0, 1};
            }),
            "scene: solids[0].p0: must be an array of 3 numbers");
  EXPECT_EQ(error([](auto& j) { j["solids"][0]["p0"][1] = "y"; }), "scene: solids[0].p0[1]: must be a number");
  EXPECT_EQ(error([](auto& j) { j["solids"][0]["height"] = 1; }), "scene: solids[0].height: unknown key");
  EXPECT_EQ(error([](auto& j) { j["solids"][0]["type"] = "capsul"; }),
            "scene: solids[0].type: must be box|sphere|cylinder|plane|capsule, got 'capsul'");
}

}  // namespace
}  // namespace forcefield
