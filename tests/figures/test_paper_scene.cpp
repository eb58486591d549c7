// The paper's scene file host/scenes/paper_cylinder.json (found in the source tree, FORCEFIELD_SOURCE_DIR).
#include <gtest/gtest.h>

#include <filesystem>

#include "scene/scene.h"
#include "scene/scene_json.h"

namespace forcefield {
namespace {

std::filesystem::path paper_scene_file() {
  return std::filesystem::path(FORCEFIELD_SOURCE_DIR) / "host" / "scenes" / "paper_cylinder.json";
}

TEST(PaperScene, ParsesWithThirtyPosesLookingAtTheCylinder) {
  const auto file = paper_scene_file();
  ASSERT_TRUE(std::filesystem::exists(file)) << file;
  const SceneSpec spec = load_scene_spec(file);
  ASSERT_EQ(spec.T_W_C.size(), 30u);
  EXPECT_EQ(spec.timestamps_s.size(), 30u);
  EXPECT_EQ(spec.scene.solids().size(), 2u);
  EXPECT_EQ(spec.K.width, 640);
  EXPECT_EQ(spec.K.height, 480);
  EXPECT_EQ(spec.K.fx, 385.0);  // the D435 depth stream at 640×480
  EXPECT_EQ(spec.K.fy, 385.0);
  EXPECT_EQ(spec.K.cx, 319.5);
  EXPECT_EQ(spec.K.cy, 239.5);
  EXPECT_EQ(spec.min_depth_m, 0.1);
  EXPECT_EQ(spec.max_depth_m, 3.0);
  EXPECT_EQ(spec.noise, NoiseModel::kD435);
  EXPECT_EQ(spec.d435.seed, 1u);
  // The cylinder: Ø 5 cm, 10 cm tall on the table at the origin.
  const auto& cylinder = std::get<Cylinder>(spec.scene.solids()[1]);
  EXPECT_EQ(cylinder.radius_m, 0.025);
  EXPECT_EQ(cylinder.height_m, 0.10);
  EXPECT_NEAR(spec.scene.signed_distance({0, 0, 0.05}), -0.025, 1e-12);
  // Every camera looks at the cylinder's centre from 0.45 m out and 0.30 m up, over 150°.
  const Eigen::Vector3d target(0, 0, 0.05);
  for (const auto& T : spec.T_W_C) {
    const Eigen::Vector3d eye = T.topRightCorner<3, 1>();
    const Eigen::Vector3d z_W = T.block<3, 1>(0, 2);
    EXPECT_NEAR((eye - target).head<2>().norm(), 0.45, 1e-9);
    EXPECT_NEAR(eye.z() - target.z(), 0.30, 1e-9);
    EXPECT_GT(z_W.dot((target - eye).normalized()), 1.0 - 1e-9);
  }
  const Eigen::Vector3d first = spec.T_W_C.front().topRightCorner<3, 1>(),
                        last = spec.T_W_C.back().topRightCorner<3, 1>();
  const double arc_deg = std::acos(first.head<2>().normalized().dot(last.head<2>().normalized())) * 180.0 / M_PI;
  EXPECT_NEAR(arc_deg, 150.0, 1e-6);
  // The image centre sees the cylinder (nearer than its axis at 0.54 m).
  const DepthImage depth = render_depth(spec.scene, spec.K, spec.T_W_C[15], spec.min_depth_m, spec.max_depth_m);
  const double centre_depth = depth.at(320, 240);
  EXPECT_GT(centre_depth, 0.45);
  EXPECT_LT(centre_depth, std::hypot(0.45, 0.30));
}

}  // namespace
}  // namespace forcefield
