// The ray-cast depth renderer and the camera trajectories.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "forcefield/error.h"
#include "scene/scene.h"

namespace forcefield {
namespace {

using Eigen::Vector3d;

Intrinsics small_camera() { return pinhole(150, 140, 79.5, 61.0, 160, 120); }

// A floor plane z = 0 and a sphere on it; the z-depth through each pixel centre is computed
// here independently (unit ray, textbook ray–plane and ray–sphere formulas) and compared.
TEST(SceneRender, PlaneAndSphereMatchIndependentIntersection) {
  const Vector3d centre{0.1, 0.05, 0.15};
  const double radius = 0.12;
  Scene scene;
  scene.add(Plane{{0, 0, 0}, {0, 0, 1}});
  scene.add(Sphere{centre, radius});
  const Intrinsics K = small_camera();
  const Eigen::Matrix4d T_W_C = look_at_T_W_C({0.5, -0.4, 0.6}, {0.05, 0.02, 0.05}, {0, 0, 1});
  const double min_depth = 0.3, max_depth = 1.0;
  const DepthImage depth = render_depth(scene, K, T_W_C, min_depth, max_depth);
  ASSERT_EQ(depth.width, K.width);
  ASSERT_EQ(depth.height, K.height);
  ASSERT_EQ(depth.depth_m.size(), size_t(K.width * K.height));

  const Eigen::Matrix3d R = T_W_C.topLeftCorner<3, 3>();
  const Vector3d o = T_W_C.topRightCorner<3, 1>();
  int sphere_pixels = 0, plane_pixels = 0, clipped = 0;
  for (int v = 0; v < K.height; ++v) {
    for (int u = 0; u < K.width; ++u) {
      const Vector3d ray_C = unproject(K, u, v, 1.0).normalized();
      const Vector3d d = R * ray_C;
      double t = INFINITY;
      bool sphere = false;
      if (d.z() < 0) t = -o.z() / d.z();
      const Vector3d oc = o - centre;
      const double b = oc.dot(d), disc = b * b - (oc.squaredNorm() - radius * radius);
      if (disc >= 0 && -b - std::sqrt(disc) > 0 && -b - std::sqrt(disc) < t) {
        t = -b - std::sqrt(disc);
        sphere = true;
      }
      double z = std::isfinite(t) ? t * ray_C.z() : 0.0;
      if (z < min_depth || z > max_depth) {
        clipped += z > 0;
        z = 0;
      }
      const float got = depth.at(u, v);
      if (z == 0) {
        EXPECT_EQ(got, 0.0f) << u << "," << v;
      } else {
        EXPECT_NEAR(got, z, 2e-7 * z) << u << "," << v;  // float rounding of the stored value
        (sphere ? sphere_pixels : plane_pixels)++;
      }
    }
  }
  EXPECT_GT(sphere_pixels, 1000);
  EXPECT_GT(plane_pixels, 1000);
  EXPECT_GT(clipped, 100);  // the far floor is beyond max_depth
}

TEST(SceneRender, BoxAndCylinderPixelsBackProjectOntoTheSurface) {
  Scene scene;
  scene.add(Plane{{0, 0, 0}, {0, 0, 1}});
  Box box;
  box.center_W = {-0.1, 0.1, 0.05};
  box.size_m = {0.15, 0.1, 0.1};
  box.R_W_B = Eigen::AngleAxisd(0.5, Vector3d::UnitZ()).toRotationMatrix();
  scene.add(box);
  scene.add(Cylinder{{0.12, -0.05, 0}, {0, 0, 1}, 0.025, 0.1});
  const Intrinsics K = small_camera();
  const Eigen::Matrix4d T_W_C = look_at_T_W_C({0.3, 0.4, 0.5}, {0, 0, 0.05}, {0, 0, 1});
  const DepthImage depth = render_depth(scene, K, T_W_C, 0.05, 5.0);
  int valid = 0;
  for (int v = 0; v < K.height; ++v) {
    for (int u = 0; u < K.width; ++u) {
      const double z = depth.at(u, v);
      if (z == 0) continue;
      ++valid;
      const Vector3d p_C = unproject(K, u, v, z);
      const Vector3d p_W = T_W_C.topLeftCorner<3, 3>() * p_C + T_W_C.topRightCorner<3, 1>();
      EXPECT_NEAR(scene.signed_distance(p_W), 0.0, 1e-6) << u << "," << v;
    }
  }
  EXPECT_EQ(valid, K.width * K.height);  // looking down at the floor: everything is hit
}

TEST(SceneRender, CameraInsideASolidAndInvalidArguments) {
  Scene scene;
  scene.add(Sphere{{0, 0, 0}, 1});
  const Intrinsics K = small_camera();
  const DepthImage inside = render_depth(scene, K, Eigen::Matrix4d::Identity(), 0.0, 10.0);
  for (float z : inside.depth_m) EXPECT_EQ(z, 0.0f);
  Eigen::Matrix4d bad = Eigen::Matrix4d::Identity();
  bad(0, 0) = 2;
  EXPECT_THROW(render_depth(scene, K, bad, 0.1, 1.0), Error);
  EXPECT_THROW(render_depth(scene, K, Eigen::Matrix4d::Identity(), 1.0, 1.0), Error);
  EXPECT_THROW(render_depth(scene, Intrinsics{}, Eigen::Matrix4d::Identity(), 0.1, 1.0), Error);
}

TEST(SceneRender, VgaWithFourSolidsIsFast) {
  Scene scene;
  scene.add(Plane{{0, 0, 0}, {0, 0, 1}});
  scene.add(Box{{-0.1, 0.1, 0.05}, {0.15, 0.1, 0.1}, Eigen::Matrix3d::Identity()});
  scene.add(Sphere{{0.1, 0.1, 0.06}, 0.06});
  scene.add(Cylinder{{0.12, -0.05, 0}, {0, 0, 1}, 0.025, 0.1});
  const Intrinsics K = pinhole(600, 600, 319.5, 239.5, 640, 480);
  const Eigen::Matrix4d T_W_C = look_at_T_W_C({0.4, 0.3, 0.5}, {0, 0, 0.05}, {0, 0, 1});
  render_depth(scene, K, T_W_C, 0.1, 3.0);  // warm-up
  const auto t0 = std::chrono::steady_clock::now();
  const DepthImage depth = render_depth(scene, K, T_W_C, 0.1, 3.0);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::printf("render_depth 640x480, 4 solids: %.1f ms\n", ms);
  RecordProperty("render_ms", std::to_string(ms));
#ifdef NDEBUG  // optimised builds only; loose for shared CI machines (typically 20–50 ms)
  EXPECT_LT(ms, 1000.0);
#endif
  EXPECT_GT(depth.at(320, 240), 0.0f);
}

void expect_rigid(const Eigen::Matrix4d& T) {
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  EXPECT_TRUE(T.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1)));
}

Eigen::Vector2d project(const Intrinsics& K, const Eigen::Matrix4d& T_W_C, const Vector3d& p_W) {
  const Vector3d p_C = T_W_C.topLeftCorner<3, 3>().transpose() * (p_W - T_W_C.topRightCorner<3, 1>());
  return forcefield::project(K, p_C);
}

TEST(SceneTrajectory, LookAtIsRigidAndCentresTheTarget) {
  const Vector3d eye{1, 2, 3}, target{-0.5, 0.3, 0.2}, up{0, 0, 1};
  const Eigen::Matrix4d T = look_at_T_W_C(eye, target, up);
  expect_rigid(T);
  EXPECT_TRUE(Vector3d(T.col(3).head<3>()).isApprox(eye));
  const Intrinsics K = small_camera();
  EXPECT_LT((project(K, T, target) - Eigen::Vector2d(K.cx, K.cy)).norm(), 1e-9);
  const Vector3d p_C = T.topLeftCorner<3, 3>().transpose() * (target - eye);
  EXPECT_GT(p_C.z(), 0);                                // in front of the camera
  EXPECT_LT(T.col(1).head<3>().dot(up), 0);             // camera y points down
  EXPECT_NEAR(T.col(0).head<3>().dot(up), 0.0, 1e-12);  // no roll: x is horizontal
  // A point above the target appears above the principal point (smaller v).
  EXPECT_LT(project(K, T, target + 0.1 * up).y(), K.cy);

  EXPECT_THROW(look_at_T_W_C(eye, eye, up), Error);
  EXPECT_THROW(look_at_T_W_C({0, 0, 1}, {0, 0, 0}, up), Error);  // looking along up
  EXPECT_THROW(look_at_T_W_C(eye, target, {0, 0, 0}), Error);
}

TEST(SceneTrajectory, OrbitCirclesTheCentreInclusiveOfBothAngles) {
  const Vector3d centre{0.2, -0.1, 0.3};
  const auto poses = orbit_trajectory(centre, 0.8, 0.5, 30, 120, 4);
  ASSERT_EQ(poses.size(), 4u);
  const Intrinsics K = small_camera();
  for (size_t i = 0; i < poses.size(); ++i) {
    expect_rigid(poses[i]);
    const Vector3d eye = poses[i].topRightCorner<3, 1>();
    const double angle = (30.0 + 30.0 * double(i)) * std::numbers::pi / 180.0;
    EXPECT_TRUE(eye.isApprox(centre + Vector3d(0.8 * std::cos(angle), 0.8 * std::sin(angle), 0.5), 1e-12));
    EXPECT_LT((project(K, poses[i], centre) - Eigen::Vector2d(K.cx, K.cy)).norm(), 1e-9);
  }
  const auto single = orbit_trajectory(centre, 0.8, 0.5, 30, 120, 1);
  ASSERT_EQ(single.size(), 1u);
  EXPECT_TRUE(single[0].isApprox(poses[0]));
  EXPECT_THROW(orbit_trajectory(centre, 0.8, 0.5, 0, 90, 0), Error);
  EXPECT_THROW(orbit_trajectory(centre, -1, 0.5, 0, 90, 3), Error);
}

}  // namespace
}  // namespace forcefield
