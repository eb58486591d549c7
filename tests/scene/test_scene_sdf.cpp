// Signed distance, gradient and ray intersection of the analytic solids.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/Geometry>

#include "forcefield/error.h"
#include "scene/scene.h"

namespace forcefield {
namespace {

using Eigen::Vector3d;

// Deterministic uniform in [lo, hi) (our own mapping, not std::uniform_real_distribution).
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

Box test_box() {
  Box b;
  b.center_W = {0.1, -0.2, 0.3};
  b.size_m = {2, 4, 6};
  b.R_W_B = (Eigen::AngleAxisd(0.4, Vector3d::UnitZ()) * Eigen::AngleAxisd(-0.7, Vector3d(1, 1, 0).normalized()))
                .toRotationMatrix();
  return normalized(b);
}
Cylinder test_cylinder() { return normalized(Cylinder{{0.2, 0.1, -0.3}, {1, 1, 0.5}, 0.7, 1.5}); }

// Independent reference distances: min over the faces of the distance to the clamped closest
// point, signed by an inside test.
double reference_box_distance(const Box& b, const Vector3d& p_W) {
  const Vector3d p = b.R_W_B.transpose() * (p_W - b.center_W);
  const Vector3d h = 0.5 * b.size_m;
  double best = INFINITY;
  for (int axis = 0; axis < 3; ++axis) {
    for (double side : {-1.0, 1.0}) {
      Vector3d c = p.cwiseMax(-h).cwiseMin(h);  // clamp into the box, then onto the face
      c[axis] = side * h[axis];
      best = std::min(best, (p - c).norm());
    }
  }
  const bool inside = (p.cwiseAbs() - h).maxCoeff() <= 0;
  return inside ? -best : best;
}

double reference_cylinder_distance(const Cylinder& c, const Vector3d& p_W) {
  const Vector3d v = p_W - c.base_center_W;
  const double along = v.dot(c.axis_W);
  const Vector3d radial = v - along * c.axis_W;
  const double rho = radial.norm();
  // Mantle: closest point at radius r, height clamped to [0, H].
  const double mantle = std::hypot(rho - c.radius_m, along - std::clamp(along, 0.0, c.height_m));
  // Caps: closest point on the disc at height 0 or H, radius clamped to [0, r].
  const double rho_clamped = std::min(rho, c.radius_m);
  const double cap0 = std::hypot(rho - rho_clamped, along);
  const double cap1 = std::hypot(rho - rho_clamped, along - c.height_m);
  const double d = std::min({mantle, cap0, cap1});
  const bool inside = rho <= c.radius_m && along >= 0 && along <= c.height_m;
  return inside ? -d : d;
}

TEST(SceneSdf, BoxFacesEdgesCornersAndInside) {
  const Box b{{0, 0, 0}, {2, 4, 6}, Eigen::Matrix3d::Identity()};     // half extents 1, 2, 3
  EXPECT_DOUBLE_EQ(signed_distance(b, {3, 0, 0}), 2.0);               // face
  EXPECT_DOUBLE_EQ(signed_distance(b, {2, 3, 0}), std::sqrt(2.0));    // edge
  EXPECT_DOUBLE_EQ(signed_distance(b, {-2, 3, -5}), std::sqrt(6.0));  // corner
  EXPECT_DOUBLE_EQ(signed_distance(b, {1, 2, 3}), 0.0);               // on the corner
  EXPECT_DOUBLE_EQ(signed_distance(b, {0.5, 0, 0}), -0.5);            // inside, nearest x face
  EXPECT_DOUBLE_EQ(signed_distance(b, {0, 0, 0}), -1.0);              // centre
  EXPECT_NEAR(signed_distance(b, {0, 1.9, -2.5}), -0.1, 1e-15);
  EXPECT_TRUE(sdf_gradient(b, {2, 3, 0}).isApprox(Vector3d(1, 1, 0).normalized()));
  EXPECT_TRUE(sdf_gradient(b, {-2, 3, -5}).isApprox(Vector3d(-1, 1, -2).normalized()));
  EXPECT_TRUE(sdf_gradient(b, {0, -1.9, 0.5}).isApprox(Vector3d(0, -1, 0)));
}

TEST(SceneSdf, CylinderMantleCapsRimAndInside) {
  const Cylinder c{{0, 0, 0}, {0, 0, 1}, 1.0, 2.0};
  EXPECT_DOUBLE_EQ(signed_distance(c, {3, 0, 1}), 2.0);               // beside the mantle
  EXPECT_DOUBLE_EQ(signed_distance(c, {0, 0.5, 3}), 1.0);             // above the top cap
  EXPECT_DOUBLE_EQ(signed_distance(c, {0.3, 0, -0.25}), 0.25);        // below the bottom cap
  EXPECT_NEAR(signed_distance(c, {0, 2, 3}), std::sqrt(2.0), 1e-15);  // beyond the rim
  EXPECT_NEAR(signed_distance(c, {0, -1.5, -2}), std::hypot(0.5, 2.0), 1e-15);
  EXPECT_DOUBLE_EQ(signed_distance(c, {1, 0, 2}), 0.0);       // on the rim
  EXPECT_DOUBLE_EQ(signed_distance(c, {0.5, 0, 1}), -0.5);    // inside, mantle nearest
  EXPECT_NEAR(signed_distance(c, {0, 0, 1.9}), -0.1, 1e-15);  // inside, cap nearest
  EXPECT_TRUE(sdf_gradient(c, {0, 2, 3}).isApprox(Vector3d(0, 1, 1).normalized()));
  EXPECT_TRUE(sdf_gradient(c, {0, 0, 1.9}).isApprox(Vector3d::UnitZ()));
  EXPECT_TRUE(sdf_gradient(c, {0, 0.5, 1}).isApprox(Vector3d::UnitY()));
}

TEST(SceneSdf, SpherePlaneAndNormalisation) {
  const Sphere s{{1, 2, 3}, 0.5};
  EXPECT_DOUBLE_EQ(signed_distance(s, {1, 2, 5}), 1.5);
  EXPECT_DOUBLE_EQ(signed_distance(s, {1, 2, 3}), -0.5);
  const Plane p = normalized(Plane{{0, 0, 1}, {0, 0, 2}});
  EXPECT_DOUBLE_EQ(p.normal_W.norm(), 1.0);
  EXPECT_DOUBLE_EQ(signed_distance(p, {5, -3, 3}), 2.0);    // in front: positive
  EXPECT_DOUBLE_EQ(signed_distance(p, {0, 0, 0.5}), -0.5);  // behind: inside the solid
  EXPECT_TRUE(sdf_gradient(p, {1, 1, 1}).isApprox(Vector3d::UnitZ()));
}

TEST(SceneSdf, RotatedBoxAndTiltedCylinderMatchBruteForceReference) {
  const Box b = test_box();
  const Cylinder c = test_cylinder();
  Uniform rng(7);
  for (int i = 0; i < 2000; ++i) {
    const Vector3d p = rng.vec(-5, 5);
    EXPECT_NEAR(signed_distance(b, p), reference_box_distance(b, p), 1e-12) << p.transpose();
    EXPECT_NEAR(signed_distance(c, p), reference_cylinder_distance(c, p), 1e-12) << p.transpose();
  }
  // Points placed exactly near edges, corners and the rim, inside and out.
  for (int i = 0; i < 500; ++i) {
    const Vector3d corner = b.center_W + b.R_W_B * (0.5 * b.size_m.cwiseProduct(Vector3d(1, -1, 1)));
    const Vector3d p = corner + rng.vec(-0.3, 0.3);
    EXPECT_NEAR(signed_distance(b, p), reference_box_distance(b, p), 1e-12);
    const Vector3d rim = c.base_center_W + c.height_m * c.axis_W + c.radius_m * c.axis_W.unitOrthogonal();
    const Vector3d q = rim + rng.vec(-0.3, 0.3);
    EXPECT_NEAR(signed_distance(c, q), reference_cylinder_distance(c, q), 1e-12);
  }
}

TEST(SceneSdf, GradientsAreUnitAndMatchCentralDifferences) {
  const std::vector<Solid> solids{test_box(), test_cylinder(), Sphere{{0.3, -0.2, 0.1}, 1.1},
                                  normalized(Plane{{0, 0, 0.2}, {0.3, -1, 2}})};
  Uniform rng(11);
  const double h = 1e-6;
  int compared = 0;
  for (const Solid& s : solids) {
    for (int i = 0; i < 1000; ++i) {
      const Vector3d p = rng.vec(-4, 4);
      Vector3d fd;
      for (int k = 0; k < 3; ++k) {
        const Vector3d e = h * Vector3d::Unit(k);
        fd[k] = (signed_distance(s, p + e) - signed_distance(s, p - e)) / (2 * h);
      }
      const Vector3d g = sdf_gradient(s, p);
      EXPECT_NEAR(g.norm(), 1.0, 1e-12);
      if (std::abs(fd.norm() - 1.0) > 1e-4) continue;  // straddles a kink (medial surface)
      EXPECT_LT((g - fd).norm(), 1e-6) << "solid " << s.index() << " at " << p.transpose();
      ++compared;
    }
  }
  EXPECT_GT(compared, 3900);
}

TEST(SceneSdf, SceneIsTheMinimumOverSolids) {
  Scene scene;
  EXPECT_EQ(scene.signed_distance({0, 0, 0}), INFINITY);
  EXPECT_THROW(scene.sdf_gradient({0, 0, 0}), Error);
  scene.add(Sphere{{0, 0, 0}, 1});
  scene.add(Box{{3, 0, 0}, {1, 1, 1}, Eigen::Matrix3d::Identity()});
  EXPECT_DOUBLE_EQ(scene.signed_distance({1.5, 0, 0}), 0.5);  // sphere and box tie
  EXPECT_DOUBLE_EQ(scene.signed_distance({3, 0, 1}), 0.5);
  EXPECT_TRUE(scene.sdf_gradient({3, 0, 1}).isApprox(Vector3d::UnitZ()));
  EXPECT_DOUBLE_EQ(scene.signed_distance({-3, 0, 0}), 2.0);
}

TEST(SceneSdf, InvalidSolidsThrowNamingTheField) {
  auto message = [](const Solid& s) {
    try {
      normalized(s);
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message(Sphere{{0, 0, 0}, -1}).rfind("radius:", 0), 0u);
  EXPECT_EQ(message(Cylinder{{0, 0, 0}, {0, 0, 0}, 1, 1}).rfind("axis:", 0), 0u);
  EXPECT_EQ(message(Cylinder{{0, 0, 0}, {0, 0, 1}, 1, 0}).rfind("height:", 0), 0u);
  EXPECT_EQ(message(Plane{{0, 0, 0}, {0, 0, 0}}).rfind("normal:", 0), 0u);
  EXPECT_EQ(message(Box{{0, 0, 0}, {1, -1, 1}, Eigen::Matrix3d::Identity()}).rfind("size:", 0), 0u);
  EXPECT_EQ(message(Box{{0, 0, 0}, {1, 1, 1}, 2 * Eigen::Matrix3d::Identity()}).rfind("rotation:", 0), 0u);
  EXPECT_EQ(message(Box{{0, NAN, 0}, {1, 1, 1}, Eigen::Matrix3d::Identity()}).rfind("center:", 0), 0u);
  Scene scene;
  EXPECT_THROW(scene.add(Sphere{{0, 0, 0}, 0}), Error);
  EXPECT_TRUE(scene.empty());
}

TEST(SceneRay, SimpleHitsMissesAndInsideOrigins) {
  const Sphere s{{0, 0, 0}, 1};
  EXPECT_DOUBLE_EQ(*intersect_ray(s, {0, 0, -5}, {0, 0, 1}), 4.0);
  EXPECT_DOUBLE_EQ(*intersect_ray(s, {0, 0, -5}, {0, 0, 2}), 2.0);   // t in units of |dir|
  EXPECT_DOUBLE_EQ(*intersect_ray(s, {0, 0, 0.5}, {0, 0, 1}), 0.0);  // inside
  EXPECT_FALSE(intersect_ray(s, {0, 0, 5}, {0, 0, 1}));              // behind the origin
  EXPECT_FALSE(intersect_ray(s, {0, 1.01, -5}, {0, 0, 1}));          // miss

  const Box b{{0, 0, 0}, {2, 2, 2}, Eigen::Matrix3d::Identity()};
  EXPECT_DOUBLE_EQ(*intersect_ray(b, {-5, 0.5, 0.5}, {1, 0, 0}), 4.0);
  EXPECT_DOUBLE_EQ(*intersect_ray(b, {-5, 1, 0}, {1, 0, 0}), 4.0);  // grazes a face, parallel
  EXPECT_FALSE(intersect_ray(b, {-5, 1.001, 0}, {1, 0, 0}));
  EXPECT_DOUBLE_EQ(*intersect_ray(b, {3, 3, 0}, {-1, -1, 0}), 2.0);  // through the edge

  const Cylinder c{{0, 0, 0}, {0, 0, 1}, 1, 2};
  EXPECT_DOUBLE_EQ(*intersect_ray(c, {0.5, 0, -1}, {0, 0, 1}), 1.0);  // bottom cap, along axis
  EXPECT_FALSE(intersect_ray(c, {1.5, 0, -1}, {0, 0, 1}));            // parallel, outside
  EXPECT_DOUBLE_EQ(*intersect_ray(c, {-5, 0, 1}, {1, 0, 0}), 4.0);    // mantle
  EXPECT_FALSE(intersect_ray(c, {-5, 0, 2.1}, {1, 0, 0}));            // above the top cap

  const Plane p{{0, 0, 1}, {0, 0, 1}};
  EXPECT_DOUBLE_EQ(*intersect_ray(p, {0, 0, 3}, {0, 0.6, -0.8}), 2.5);
  EXPECT_FALSE(intersect_ray(p, {0, 0, 3}, {0, 0, 1}));
  EXPECT_FALSE(intersect_ray(p, {0, 0, 3}, {1, 0, 0}));
  EXPECT_DOUBLE_EQ(*intersect_ray(p, {0, 0, 0}, {1, 0, 0}), 0.0);  // origin inside the half-space
}

// Random rays: a hit lies on the surface (|SDF| ≈ 0) with the ray outside before it; a miss
// stays outside along the sampled ray.
TEST(SceneRay, HitsAgreeWithTheSignedDistance) {
  const std::vector<Solid> solids{test_box(), test_cylinder(), Sphere{{0.3, -0.2, 0.1}, 1.1},
                                  normalized(Plane{{0, 0, 0.2}, {0.3, -1, 2}})};
  Uniform rng(5);
  for (const Solid& s : solids) {
    int hits = 0;
    for (int i = 0; i < 1000; ++i) {
      Vector3d o = rng.vec(-6, 6);
      if (signed_distance(s, o) <= 0) continue;
      const Vector3d d = (rng.vec(-1.5, 1.5) - o).normalized() + 0.2 * rng.vec(-1, 1);
      const std::optional<double> t = intersect_ray(s, o, d);
      const double t_end = t ? *t : 20.0;
      for (int k = 0; k < 200; ++k) {
        EXPECT_GT(signed_distance(s, o + (t_end * k / 200.0) * d), -1e-12);
      }
      if (t) {
        ++hits;
        EXPECT_NEAR(signed_distance(s, o + *t * d), 0.0, 1e-9) << "solid " << s.index();
      }
    }
    EXPECT_GT(hits, 100) << "solid " << s.index();
  }
}

}  // namespace
}  // namespace forcefield
