#include "scene/scene_json.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <initializer_list>
#include <numbers>
#include <sstream>
#include <string>
#include <system_error>
#include <type_traits>
#include <variant>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "forcefield/error.h"

namespace forcefield {
namespace {

using json = nlohmann::json;

[[noreturn]] void fail(const std::string& path, const std::string& problem) {
  throw Error(ErrorCode::kInvalidArgument, "scene: " + path + ": " + problem);
}

std::string child(const std::string& path, std::string_view key) {
  return path.empty() ? std::string(key) : path + "." + std::string(key);
}
std::string element(const std::string& path, size_t i) { return path + "[" + std::to_string(i) + "]"; }

void check_object(const json& j, const std::string& path, std::initializer_list<std::string_view> allowed) {
  if (!j.is_object()) fail(path.empty() ? "(top level)" : path, "must be an object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (std::find(allowed.begin(), allowed.end(), it.key()) == allowed.end()) {
      fail(child(path, it.key()), "unknown key");
    }
  }
}

const json& required(const json& obj, const std::string& path, std::string_view key) {
  const auto it = obj.find(key);
  if (it == obj.end()) fail(child(path, key), "missing required key");
  return *it;
}

double number(const json& j, const std::string& path) {
  if (!j.is_number()) fail(path, "must be a number");
  const double x = j.get<double>();
  if (!std::isfinite(x)) fail(path, "must be finite");
  return x;
}
double number(const json& obj, const std::string& path, std::string_view key) {
  return number(required(obj, path, key), child(path, key));
}
double positive(const json& obj, const std::string& path, std::string_view key) {
  const double x = number(obj, path, key);
  if (x <= 0) fail(child(path, key), "must be > 0");
  return x;
}

int64_t integer(const json& obj, const std::string& path, std::string_view key) {
  const json& j = required(obj, path, key);
  if (!j.is_number_integer()) fail(child(path, key), "must be an integer");
  if (j.is_number_unsigned() && j.get<uint64_t>() > uint64_t(INT64_MAX)) {
    fail(child(path, key), "is too large");
  }
  return j.get<int64_t>();
}
int positive_int(const json& obj, const std::string& path, std::string_view key) {
  const int64_t x = integer(obj, path, key);
  if (x <= 0 || x > 1'000'000'000) fail(child(path, key), "must be an integer in [1, 1e9]");
  return static_cast<int>(x);
}

std::string string_at(const json& obj, const std::string& path, std::string_view key) {
  const json& j = required(obj, path, key);
  if (!j.is_string()) fail(child(path, key), "must be a string");
  return j.get<std::string>();
}

Eigen::Vector3d vec3(const json& obj, const std::string& path, std::string_view key) {
  const json& j = required(obj, path, key);
  const std::string p = child(path, key);
  if (!j.is_array() || j.size() != 3) fail(p, "must be an array of 3 numbers");
  return {number(j[0], element(p, 0)), number(j[1], element(p, 1)), number(j[2], element(p, 2))};
}

Eigen::Matrix3d rotation_from_rpy_deg(const Eigen::Vector3d& rpy_deg) {
  const Eigen::Vector3d r = rpy_deg * (std::numbers::pi / 180.0);
  return (Eigen::AngleAxisd(r.z(), Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(r.y(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(r.x(), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

SolidMotion parse_motion(const json& j, const std::string& path) {
  check_object(j, path, {"keys", "from_s", "until_s"});
  SolidMotion m;
  if (j.contains("keys")) {
    const json& keys = j["keys"];
    const std::string kp = child(path, "keys");
    if (!keys.is_array() || keys.empty()) fail(kp, "must be a non-empty array of {\"t\", \"offset\"}");
    if (keys.size() > 100000) fail(kp, "has more than 100000 keys");
    for (size_t i = 0; i < keys.size(); ++i) {
      const std::string p = element(kp, i);
      check_object(keys[i], p, {"t", "offset"});
      const double t = number(keys[i], p, "t");
      if (!m.key_t_s.empty() && !(t > m.key_t_s.back()))
        fail(child(p, "t"), "must be greater than the previous key's t");
      m.key_t_s.push_back(t);
      m.key_offset_W.push_back(vec3(keys[i], p, "offset"));
    }
  }
  if (j.contains("from_s")) m.from_s = number(j, path, "from_s");
  if (j.contains("until_s")) m.until_s = number(j, path, "until_s");
  if (!(m.from_s < m.until_s)) fail(child(path, "until_s"), "must be greater than from_s");
  return m;
}

Solid parse_solid(const json& j, const std::string& path, SolidMotion& motion) {
  if (!j.is_object()) fail(path, "must be an object");
  const std::string type = string_at(j, path, "type");
  motion = j.contains("motion") ? parse_motion(j["motion"], child(path, "motion")) : SolidMotion{};
  Solid solid;
  if (type == "box") {
    check_object(j, path, {"type", "center", "size", "rpy_deg", "motion"});
    Box b;
    b.center_W = vec3(j, path, "center");
    b.size_m = vec3(j, path, "size");
    if (j.contains("rpy_deg")) b.R_W_B = rotation_from_rpy_deg(vec3(j, path, "rpy_deg"));
    solid = b;
  } else if (type == "sphere") {
    check_object(j, path, {"type", "center", "radius", "motion"});
    solid = Sphere{vec3(j, path, "center"), number(j, path, "radius")};
  } else if (type == "cylinder") {
    check_object(j, path, {"type", "base_center", "axis", "radius", "height", "motion"});
    solid = Cylinder{vec3(j, path, "base_center"), vec3(j, path, "axis"), number(j, path, "radius"),
                     number(j, path, "height")};
  } else if (type == "plane") {
    check_object(j, path, {"type", "point", "normal", "motion"});
    solid = Plane{vec3(j, path, "point"), vec3(j, path, "normal")};
  } else if (type == "capsule") {
    check_object(j, path, {"type", "p0", "p1", "radius", "motion"});
    solid = Capsule{vec3(j, path, "p0"), vec3(j, path, "p1"), number(j, path, "radius")};
  } else {
    fail(child(path, "type"), "must be box|sphere|cylinder|plane|capsule, got '" + type + "'");
  }
  try {
    return normalized(solid);  // messages are "<field>: <problem>" with the JSON key names
  } catch (const Error& e) {
    throw Error(ErrorCode::kInvalidArgument, "scene: " + child(path, e.what()));
  }
}

void parse_camera(const json& j, SceneSpec& spec) {
  const std::string path = "camera";
  check_object(j, path, {"width", "height", "fx", "fy", "cx", "cy", "min_depth_m", "max_depth_m"});
  spec.K.width = positive_int(j, path, "width");
  spec.K.height = positive_int(j, path, "height");
  spec.K.fx = positive(j, path, "fx");
  spec.K.fy = positive(j, path, "fy");
  spec.K.cx = number(j, path, "cx");
  spec.K.cy = number(j, path, "cy");
  spec.min_depth_m = number(j, path, "min_depth_m");
  if (spec.min_depth_m < 0) fail("camera.min_depth_m", "must be >= 0");
  spec.max_depth_m = number(j, path, "max_depth_m");
  if (spec.max_depth_m <= spec.min_depth_m) fail("camera.max_depth_m", "must be > min_depth_m");
}

void read_tum_poses(const std::filesystem::path& file, SceneSpec& spec) {
  std::error_code ec;
  if (std::filesystem::is_directory(file, ec)) {
    throw Error(ErrorCode::kDataset, "poses file " + file.string() + ": is a directory, not a file");
  }
  std::ifstream in(file);
  if (!in) throw Error(ErrorCode::kDataset, "poses file " + file.string() + ": cannot open");
  std::string line;
  for (int line_no = 1; std::getline(in, line); ++line_no) {
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream fields(line);
    double v[8];
    std::string extra;
    bool ok = true;
    for (double& x : v) ok = ok && static_cast<bool>(fields >> x) && std::isfinite(x);
    if (!ok || (fields >> extra)) {
      throw Error(ErrorCode::kDataset, "poses file " + file.string() + ":" + std::to_string(line_no) +
                                           ": expected 'timestamp tx ty tz qx qy qz qw'");
    }
    try {
      spec.T_W_C.push_back(pose_from_tum({v[1], v[2], v[3]}, v[4], v[5], v[6], v[7]));
    } catch (const Error& e) {
      throw Error(ErrorCode::kDataset, "poses file " + file.string() + ":" + std::to_string(line_no) + ": " + e.what());
    }
    spec.timestamps_s.push_back(v[0]);
  }
  if (spec.T_W_C.empty()) throw Error(ErrorCode::kDataset, "poses file " + file.string() + ": no poses");
}

void parse_trajectory(const json& j, const std::filesystem::path& base_dir, SceneSpec& spec) {
  const std::string path = "trajectory";
  if (!j.is_object()) fail(path, "must be an object");
  const std::string type = string_at(j, path, "type");
  if (type == "orbit") {
    check_object(j, path, {"type", "center", "radius_m", "height_m", "start_deg", "end_deg", "frames"});
    const Eigen::Vector3d center = vec3(j, path, "center");
    const double radius = positive(j, path, "radius_m");
    const double height = number(j, path, "height_m");
    const double start = number(j, path, "start_deg"), end = number(j, path, "end_deg");
    const int frames = positive_int(j, path, "frames");
    spec.T_W_C = orbit_trajectory(center, radius, height, start, end, frames);
    for (int i = 0; i < frames; ++i) spec.timestamps_s.push_back(i / 30.0);
  } else if (type == "poses") {
    check_object(j, path, {"type", "file"});
    const std::filesystem::path file = string_at(j, path, "file");
    read_tum_poses(file.is_absolute() ? file : base_dir / file, spec);
  } else {
    fail("trajectory.type", "must be orbit|poses, got '" + type + "'");
  }
}

void parse_noise(const json& j, SceneSpec& spec) {
  const std::string path = "noise";
  if (!j.is_object()) fail(path, "must be an object");
  const std::string model = string_at(j, path, "model");
  if (model == "none") {
    check_object(j, path, {"model"});
    spec.noise = NoiseModel::kNone;
    return;
  }
  if (model != "d435") fail("noise.model", "must be none|d435, got '" + model + "'");
  check_object(j, path,
               {"model", "subpixel", "baseline_m", "seed", "quantisation_m", "left_band", "shadows",
                "shadow_edge_probability", "flying_pixel_probability", "flying_min_disparity_px"});
  spec.noise = NoiseModel::kD435;
  D435NoiseParams& p = spec.d435;
  if (j.contains("subpixel")) {
    p.subpixel = number(j, path, "subpixel");
    if (p.subpixel < 0) fail("noise.subpixel", "must be >= 0");
  }
  if (j.contains("baseline_m")) p.baseline_m = positive(j, path, "baseline_m");
  if (j.contains("seed")) {
    const json& s = j["seed"];
    if (!s.is_number_unsigned()) fail("noise.seed", "must be a non-negative integer");
    p.seed = s.get<uint64_t>();
  }
  if (j.contains("quantisation_m")) {
    p.quantisation_m = number(j, path, "quantisation_m");
    if (p.quantisation_m < 0) fail("noise.quantisation_m", "must be >= 0 (0 = off)");
  }
  for (const char* key : {"left_band", "shadows"}) {
    if (!j.contains(key)) continue;
    if (!j[key].is_boolean()) fail(child(path, key), "must be true or false");
    (std::string_view(key) == "left_band" ? p.left_band : p.shadows) = j[key].get<bool>();
  }
  for (const char* key : {"shadow_edge_probability", "flying_pixel_probability"}) {
    if (!j.contains(key)) continue;
    const double value = number(j, path, key);
    if (!(value >= 0 && value <= 1)) fail(child(path, key), "must be in [0, 1]");
    (std::string_view(key) == "shadow_edge_probability" ? p.shadow_edge_probability : p.flying_pixel_probability) =
        value;
  }
  if (j.contains("flying_min_disparity_px")) p.flying_min_disparity_px = positive(j, path, "flying_min_disparity_px");
}

Solid translated(const Solid& solid, const Eigen::Vector3d& d) {
  return std::visit(
      [&](auto s) -> Solid {
        using T = std::decay_t<decltype(s)>;
        if constexpr (std::is_same_v<T, Box> || std::is_same_v<T, Sphere>) {
          s.center_W += d;
        } else if constexpr (std::is_same_v<T, Cylinder>) {
          s.base_center_W += d;
        } else if constexpr (std::is_same_v<T, Plane>) {
          s.point_W += d;
        } else {
          s.p0_W += d;
          s.p1_W += d;
        }
        return s;
      },
      solid);
}

}  // namespace

Eigen::Vector3d SolidMotion::offset_at(double t_s) const {
  if (key_t_s.empty()) return Eigen::Vector3d::Zero();
  if (t_s <= key_t_s.front()) return key_offset_W.front();
  if (t_s >= key_t_s.back()) return key_offset_W.back();
  const size_t i = size_t(std::upper_bound(key_t_s.begin(), key_t_s.end(), t_s) - key_t_s.begin());  // t in [i−1, i)
  const double a = (t_s - key_t_s[i - 1]) / (key_t_s[i] - key_t_s[i - 1]);
  return (1 - a) * key_offset_W[i - 1] + a * key_offset_W[i];
}

bool has_motion(const SceneSpec& spec) {
  return std::any_of(spec.motions.begin(), spec.motions.end(), [](const SolidMotion& m) { return m.moves(); });
}

Scene scene_at(const SceneSpec& spec, double t_s) {
  if (!has_motion(spec)) return spec.scene;
  Scene out;
  const auto& solids = spec.scene.solids();
  for (size_t i = 0; i < solids.size(); ++i) {
    const SolidMotion& m = i < spec.motions.size() ? spec.motions[i] : SolidMotion{};
    if (!(t_s >= m.from_s && t_s < m.until_s)) continue;
    out.add(translated(solids[i], m.offset_at(t_s)));
  }
  return out;
}

SceneSpec parse_scene_spec(std::string_view json_text, const std::filesystem::path& base_dir) {
  json root;
  try {
    root = json::parse(json_text);
  } catch (const json::parse_error& e) {
    // nlohmann's text without its "[json.exception.parse_error.101] " tag: "parse error at line L, column C: …".
    std::string what = e.what();
    if (const size_t tag_end = what.find("] "); what.starts_with("[json.exception.") && tag_end != std::string::npos) {
      what.erase(0, tag_end + 2);
    }
    throw Error(ErrorCode::kInvalidArgument, "scene: JSON syntax error: " + what);
  }
  check_object(root, "", {"solids", "camera", "trajectory", "noise"});
  SceneSpec spec;
  const json& solids = required(root, "", "solids");
  if (!solids.is_array()) fail("solids", "must be an array");
  for (size_t i = 0; i < solids.size(); ++i) {
    SolidMotion motion;
    spec.scene.add(parse_solid(solids[i], element("solids", i), motion));
    spec.motions.push_back(std::move(motion));
  }
  parse_camera(required(root, "", "camera"), spec);
  parse_trajectory(required(root, "", "trajectory"), base_dir, spec);
  if (root.contains("noise")) parse_noise(root["noise"], spec);
  return spec;
}

SceneSpec load_scene_spec(const std::filesystem::path& scene_file) {
  const std::string name = "scene file " + scene_file.string();
  std::error_code ec;
  if (std::filesystem::is_directory(scene_file, ec)) {
    throw Error(ErrorCode::kIo, name + ": is a directory, not a scene file (JSON)");
  }
  if (!std::filesystem::exists(scene_file, ec)) throw Error(ErrorCode::kIo, name + ": file not found");
  std::ifstream in(scene_file, std::ios::binary);
  if (!in) throw Error(ErrorCode::kIo, name + ": cannot open");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw Error(ErrorCode::kIo, name + ": read failed");
  try {
    return parse_scene_spec(text.str(), scene_file.parent_path());
  } catch (const Error& e) {
    // Name the file in front of the key path ("scene: camera.fx: …" → "scene file F: camera.fx: …");
    // errors about a poses file already name that file and line.
    std::string what = e.what();
    if (e.code() != ErrorCode::kInvalidArgument || !what.starts_with("scene: ")) throw;
    throw Error(e.code(), name + ": " + what.substr(7));
  }
}

}  // namespace forcefield
