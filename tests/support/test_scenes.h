#pragma once
// Analytic scenes shared by the engine tests: camera, volume geometry and a few views.
#include <string>
#include <vector>

#include "forcefield/camera.h"
#include "forcefield/volume_config.h"
#include "scene/scene.h"

namespace forcefield::testing {

/// A small pinhole camera (pixel centres at integers): 160×120, 60° wide.
inline Intrinsics small_camera() { return pinhole(140.0, 140.0, 79.5, 59.5, 160, 120); }

/// 64³ voxels of 1 cm over [−0.32, 0.32]² × [−0.20, 0.44] m, μ = 5 cm.
inline VolumeConfig small_volume(MergeScheme merge) {
  VolumeConfig c = VolumeConfig::cube(64, 0.64, 0.05, Eigen::Vector3d(-0.32, -0.32, -0.20));
  c.merge = merge;
  return c;
}

struct TestScene {
  std::string name;
  Scene scene;
};

inline std::vector<TestScene> analytic_scenes() {
  std::vector<TestScene> out;
  {
    Plane slanted;
    slanted.point_W = Eigen::Vector3d(0, 0, 0);
    slanted.normal_W = Eigen::Vector3d(0.3, -0.2, 1.0).normalized();
    out.push_back({"slanted_plane", Scene({Solid(slanted)})});
  }
  {
    Plane wall;
    wall.point_W = Eigen::Vector3d(0, 0, -0.12);
    wall.normal_W = Eigen::Vector3d::UnitZ();
    Sphere sphere;
    sphere.center_W = Eigen::Vector3d(0.02, -0.03, 0.04);
    sphere.radius_m = 0.1;
    out.push_back({"sphere_before_wall", Scene({Solid(wall), Solid(sphere)})});
  }
  {
    Box box;
    box.center_W = Eigen::Vector3d(0.0, 0.02, 0.0);
    box.size_m = Eigen::Vector3d(0.22, 0.16, 0.12);
    box.R_W_B = Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    Plane floor;
    floor.point_W = Eigen::Vector3d(0, 0, -0.06);
    floor.normal_W = Eigen::Vector3d::UnitZ();
    out.push_back({"box_on_floor", Scene({Solid(box), Solid(floor)})});
  }
  return out;
}

/// Three views from above, 0.6–0.8 m from the origin, looking at it.
inline std::vector<Eigen::Matrix4d> three_views() {
  return {look_at_T_W_C({0.05, -0.10, 0.75}, {0, 0, 0}, Eigen::Vector3d::UnitY()),
          look_at_T_W_C({0.35, 0.20, 0.60}, {0, 0, 0}, Eigen::Vector3d::UnitZ()),
          look_at_T_W_C({-0.30, 0.25, 0.65}, {0.02, 0, 0}, Eigen::Vector3d::UnitZ())};
}

}  // namespace forcefield::testing
