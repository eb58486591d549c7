// Scene files.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include <nlohmann/json.hpp>

#include "forcefield/error.h"
#include "scene/scene_json.h"

namespace forcefield {
namespace {

using json = nlohmann::json;

json valid_scene() {
  return json::parse(R"({
    "solids": [
      {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 2]},
      {"type": "box", "center": [0, 0, 0.1], "size": [0.2, 0.1, 0.2], "rpy_deg": [0, 0, 90]},
      {"type": "sphere", "center": [0.3, 0, 0.1], "radius": 0.1},
      {"type": "cylinder", "base_center": [0, 0.3, 0], "axis": [0, 0, 3], "radius": 0.025, "height": 0.1}
    ],
    "camera": {"width": 640, "height": 480, "fx": 600, "fy": 601, "cx": 319.5, "cy": 239.5,
               "min_depth_m": 0.1, "max_depth_m": 3.0},
    "trajectory": {"type": "orbit", "center": [0, 0, 0], "radius_m": 0.8, "height_m": 0.5,
                   "start_deg": 0, "end_deg": 90, "frames": 4},
    "noise": {"model": "d435", "subpixel": 0.1, "baseline_m": 0.055, "seed": 42, "shadows": false}
  })");
}

SceneSpec parse(const json& j) { return parse_scene_spec(j.dump(), "."); }

// A per-test scratch directory (process id in the name: ctest may run tests in parallel).
std::filesystem::path scratch_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("forcefield_test_scene_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

void write(const std::filesystem::path& file, const std::string& text) { std::ofstream(file) << text; }

TEST(SceneJson, ParsesAValidScene) {
  const SceneSpec spec = parse(valid_scene());
  ASSERT_EQ(spec.scene.solids().size(), 4u);
  const auto& plane = std::get<Plane>(spec.scene.solids()[0]);
  EXPECT_TRUE(plane.normal_W.isApprox(Eigen::Vector3d::UnitZ()));
  const auto& box = std::get<Box>(spec.scene.solids()[1]);
  EXPECT_TRUE((box.R_W_B * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY()));  // yaw 90°
  EXPECT_DOUBLE_EQ(std::get<Sphere>(spec.scene.solids()[2]).radius_m, 0.1);
  EXPECT_TRUE(std::get<Cylinder>(spec.scene.solids()[3]).axis_W.isApprox(Eigen::Vector3d::UnitZ()));
  EXPECT_EQ(spec.K.width, 640);
  EXPECT_EQ(spec.K.height, 480);
  EXPECT_DOUBLE_EQ(spec.K.fy, 601);
  EXPECT_DOUBLE_EQ(spec.K.cy, 239.5);
  EXPECT_DOUBLE_EQ(spec.min_depth_m, 0.1);
  EXPECT_DOUBLE_EQ(spec.max_depth_m, 3.0);
  ASSERT_EQ(spec.T_W_C.size(), 4u);
  ASSERT_EQ(spec.timestamps_s.size(), 4u);
  EXPECT_TRUE(spec.T_W_C.back().col(3).head<3>().isApprox(Eigen::Vector3d(0, 0.8, 0.5), 1e-12));
  EXPECT_EQ(spec.noise, NoiseModel::kD435);
  EXPECT_DOUBLE_EQ(spec.d435.subpixel, 0.1);
  EXPECT_DOUBLE_EQ(spec.d435.baseline_m, 0.055);
  EXPECT_EQ(spec.d435.seed, 42u);
  EXPECT_DOUBLE_EQ(spec.d435.quantisation_m, 0.001);  // default
  EXPECT_TRUE(spec.d435.left_band);
  EXPECT_FALSE(spec.d435.shadows);

  json j = valid_scene();
  j.erase("noise");
  EXPECT_EQ(parse(j).noise, NoiseModel::kNone);
  j["noise"] = {{"model", "none"}};
  EXPECT_EQ(parse(j).noise, NoiseModel::kNone);
}

TEST(SceneJson, ReadsTumPosesRelativeToTheSceneFile) {
  const auto dir = scratch_dir();
  std::filesystem::create_directories(dir / "traj");
  write(dir / "traj" / "gt.txt",
        "# timestamp tx ty tz qx qy qz qw\n"
        "\n"
        "1.5 0.1 0.2 0.3 0 0 0 1\n"
        "1.6 0.4 0.5 0.6 0 0 0.7071067811865476 0.7071067811865476\n");
  json j = valid_scene();
  j["trajectory"] = {{"type", "poses"}, {"file", "traj/gt.txt"}};
  write(dir / "scene.json", j.dump(2));
  const SceneSpec spec = load_scene_spec(dir / "scene.json");
  ASSERT_EQ(spec.T_W_C.size(), 2u);
  EXPECT_EQ(spec.timestamps_s, (std::vector<double>{1.5, 1.6}));
  EXPECT_TRUE(spec.T_W_C[0].col(3).head<3>().isApprox(Eigen::Vector3d(0.1, 0.2, 0.3)));
  EXPECT_TRUE(Eigen::Vector3d(spec.T_W_C[1].col(0).head<3>()).isApprox(Eigen::Vector3d::UnitY()));

  // Malformed line → kDataset naming file and line; missing file → kDataset.
  write(dir / "traj" / "gt.txt", "# header\n1.5 0.1 0.2 0.3 0 0 0 1\n1.6 0.4 0.5 0.6 0 0 1\n");
  try {
    load_scene_spec(dir / "scene.json");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kDataset);
    EXPECT_NE(std::string(e.what()).find("gt.txt:3"), std::string::npos) << e.what();
  }
  std::filesystem::remove(dir / "traj" / "gt.txt");
  try {
    load_scene_spec(dir / "scene.json");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kDataset);
  }
  try {
    load_scene_spec(dir / "missing.json");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kIo);
  }
  std::filesystem::remove_all(dir);
}

TEST(SceneJson, ErrorsNameTheKeyPath) {
  struct Case {
    const char* key_path;
    std::function<void(json&)> mutate;
  };
  const std::vector<Case> cases{
      {"solids[2].radius", [](json& j) { j["solids"][2]["radius"] = -0.1; }},
      {"solids[3].axis",
       [](json& j) {
         j["solids"][3]["axis"] = {0, 0, 0};
       }},
      {"solids[3].height", [](json& j) { j["solids"][3].erase("height"); }},
      {"solids[1].size",
       [](json& j) {
         j["solids"][1]["size"] = {1, 0, 1};
       }},
      {"solids[1].center",
       [](json& j) {
         j["solids"][1]["center"] = {1, 2};
       }},
      {"solids[1].center[2]", [](json& j) { j["solids"][1]["center"][2] = "z"; }},
      {"solids[0].colour", [](json& j) { j["solids"][0]["colour"] = "red"; }},
      {"solids[0].type", [](json& j) { j["solids"][0]["type"] = "torus"; }},
      {"solids[0].normal",
       [](json& j) {
         j["solids"][0]["normal"] = {0, 0, 0};
       }},
      {"solids[2]", [](json& j) { j["solids"][2] = 5; }},
      {"solids", [](json& j) { j["solids"] = json::object(); }},
      {"lights", [](json& j) { j["lights"] = json::array(); }},
      {"camera.fx", [](json& j) { j["camera"]["fx"] = "600"; }},
      {"camera.cy", [](json& j) { j["camera"].erase("cy"); }},
      {"camera.width", [](json& j) { j["camera"]["width"] = 640.5; }},
      {"camera.height", [](json& j) { j["camera"]["height"] = 0; }},
      {"camera.max_depth_m", [](json& j) { j["camera"]["max_depth_m"] = 0.05; }},
      {"camera", [](json& j) { j.erase("camera"); }},
      {"trajectory.frames", [](json& j) { j["trajectory"]["frames"] = 0; }},
      {"trajectory.radius_m", [](json& j) { j["trajectory"]["radius_m"] = -1; }},
      {"trajectory.type", [](json& j) { j["trajectory"]["type"] = "spline"; }},
      {"trajectory.speed", [](json& j) { j["trajectory"]["speed"] = 1; }},
      {"noise.seed", [](json& j) { j["noise"]["seed"] = -1; }},
      {"noise.baseline_m", [](json& j) { j["noise"]["baseline_m"] = 0; }},
      {"noise.left_band", [](json& j) { j["noise"]["left_band"] = 1; }},
      {"noise.model", [](json& j) { j["noise"]["model"] = "kinect"; }},
      {"noise.flying_pixel_probability", [](json& j) { j["noise"]["flying_pixel_probability"] = 1.5; }},
      {"noise.shadow_edge_probability", [](json& j) { j["noise"]["shadow_edge_probability"] = -0.5; }},
      {"noise.flying_min_disparity_px", [](json& j) { j["noise"]["flying_min_disparity_px"] = 0; }},
      {"noise.seed",
       [](json& j) {
         j["noise"] = {{"model", "none"}, {"seed", 1}};
       }},
  };
  for (const Case& c : cases) {
    json j = valid_scene();
    c.mutate(j);
    try {
      parse(j);
      ADD_FAILURE() << c.key_path << ": no error";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << c.key_path;
      const std::string expected = std::string("scene: ") + c.key_path + ":";
      EXPECT_EQ(std::string(e.what()).rfind(expected, 0), 0u) << "got: " << e.what();
    }
  }
  try {
    parse_scene_spec("{\"solids\": [", ".");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
  }
}

/// Runs f, expects a forcefield::Error with `code`, returns its message.
std::string error_text(const std::function<void()>& f, ErrorCode code) {
  try {
    f();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), code) << e.what();
    return e.what();
  }
  ADD_FAILURE() << "no error";
  return "";
}

TEST(SceneJson, MovingSolidsFollowTheirKeysAndExistOnlyInTheirInterval) {
  json j = valid_scene();
  j["solids"][2]["motion"] = json::parse(R"({"keys": [{"t": 1.0, "offset": [0, 0.4, 0]},
                                                     {"t": 2.0, "offset": [0, 0, 0]}],
                                            "from_s": 0.5, "until_s": 3.0})");
  const SceneSpec spec = parse(j);
  ASSERT_TRUE(has_motion(spec));
  EXPECT_FALSE(has_motion(parse(valid_scene())));
  ASSERT_EQ(spec.motions.size(), 4u);
  EXPECT_EQ(scene_at(spec, 0.2).solids().size(), 3u) << "before from_s the sphere does not exist";
  EXPECT_EQ(scene_at(spec, 3.0).solids().size(), 3u) << "until_s is exclusive";
  const auto sphere_at = [&](double t) { return std::get<Sphere>(scene_at(spec, t).solids()[2]).center_W; };
  EXPECT_TRUE(sphere_at(0.5).isApprox(Eigen::Vector3d(0.3, 0.4, 0.1))) << "held before the first key";
  EXPECT_TRUE(sphere_at(1.5).isApprox(Eigen::Vector3d(0.3, 0.2, 0.1))) << "linear between keys";
  EXPECT_TRUE(sphere_at(2.5).isApprox(Eigen::Vector3d(0.3, 0.0, 0.1))) << "held after the last key";
  // The other solids do not move; the scene at rest is the parsed one.
  EXPECT_TRUE(std::get<Box>(scene_at(spec, 1.5).solids()[1]).center_W.isApprox(Eigen::Vector3d(0, 0, 0.1)));
  EXPECT_TRUE(std::get<Sphere>(spec.scene.solids()[2]).center_W.isApprox(Eigen::Vector3d(0.3, 0, 0.1)));
  // The committed scenario (a) of issue 15: the box is there from 1.0 s to 2.6 s, at rest 1.13–2.47 s.
  const SceneSpec dynamic_box =
      load_scene_spec(std::filesystem::path(FORCEFIELD_SOURCE_DIR) / "host/scenes/dynamic_box.json");
  EXPECT_EQ(scene_at(dynamic_box, 0.5).solids().size(), 2u);
  ASSERT_EQ(scene_at(dynamic_box, 2.0).solids().size(), 3u);
  EXPECT_TRUE(std::get<Box>(scene_at(dynamic_box, 2.0).solids()[2]).center_W.isApprox(Eigen::Vector3d(0, 0, 0.15)));
  EXPECT_EQ(scene_at(dynamic_box, 2.7).solids().size(), 2u);
}

TEST(SceneJson, BadMotionsNameTheKeyPath) {
  const std::vector<std::pair<std::string, std::string>> cases{
      {"solids[1].motion.keys[1].t", R"({"keys": [{"t": 1, "offset": [0, 0, 0]}, {"t": 1, "offset": [0, 1, 0]}]})"},
      {"solids[1].motion.keys[0].t", R"({"keys": [{"offset": [0, 0, 0]}]})"},
      {"solids[1].motion.keys[0].offset", R"({"keys": [{"t": 0, "offset": [0, 0]}]})"},
      {"solids[1].motion.keys", R"({"keys": []})"},
      {"solids[1].motion.until_s", R"({"from_s": 2, "until_s": 1})"},
      {"solids[1].motion.speed", R"({"speed": 1})"},
      {"solids[1].motion.from_s", R"({"from_s": "soon"})"},
  };
  for (const auto& [key_path, motion] : cases) {
    json j = valid_scene();
    j["solids"][1]["motion"] = json::parse(motion);
    try {
      parse(j);
      ADD_FAILURE() << key_path << ": no error";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      EXPECT_NE(std::string(e.what()).find("scene: " + key_path + ":"), std::string::npos) << e.what();
    }
  }
}

TEST(SceneJson, FileErrorsNameTheFileAndShowNoLibraryInternals) {
  const std::filesystem::path dir = scratch_dir();
  // A directory given as the scene file says so.
  std::filesystem::create_directories(dir / "scenes.json");
  const std::string folder = error_text([&] { load_scene_spec(dir / "scenes.json"); }, ErrorCode::kIo);
  EXPECT_NE(folder.find((dir / "scenes.json").string() + ": is a directory"), std::string::npos) << folder;
  EXPECT_NE(error_text([&] { load_scene_spec(dir / "absent.json"); }, ErrorCode::kIo).find("file not found"),
            std::string::npos);

  // A bad value names the file and the key path.
  json j = valid_scene();
  j["camera"]["fx"] = -1;
  write(dir / "scene.json", j.dump(2));
  const std::string value = error_text([&] { load_scene_spec(dir / "scene.json"); }, ErrorCode::kInvalidArgument);
  EXPECT_EQ(value.rfind("scene file " + (dir / "scene.json").string() + ": camera.fx:", 0), 0u) << value;

  // A syntax error gives nlohmann's line and column, without its "[json.exception…]" tag.
  write(dir / "scene.json", "{\n  \"solids\": [\n  oops\n}");
  const std::string syntax = error_text([&] { load_scene_spec(dir / "scene.json"); }, ErrorCode::kInvalidArgument);
  EXPECT_NE(syntax.find((dir / "scene.json").string()), std::string::npos) << syntax;
  EXPECT_NE(syntax.find("line 3"), std::string::npos) << syntax;
  EXPECT_EQ(syntax.find("json.exception"), std::string::npos) << syntax;

  // A poses file that is a directory.
  j = valid_scene();
  j["trajectory"] = {{"type", "poses"}, {"file", "traj"}};
  std::filesystem::create_directories(dir / "traj");
  write(dir / "scene.json", j.dump(2));
  EXPECT_NE(error_text([&] { load_scene_spec(dir / "scene.json"); }, ErrorCode::kDataset).find("is a directory"),
            std::string::npos);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace forcefield
