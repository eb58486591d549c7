// The robot's body as capsules in the Panda's link frames (see robot_body.h).
#include "control/robot_body.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <system_error>

#include <nlohmann/json.hpp>

#include "forcefield/camera.h"
#include "forcefield/depth_mask.h"
#include "forcefield/error.h"

namespace forcefield::control {

static_assert(kMaxBodyCapsules == kMaxMaskCapsules, "a body must fit the depth mask's capsule bound");

namespace {

using json = nlohmann::json;

[[noreturn]] void fail(const std::string& path, const std::string& problem) {
  throw Error(ErrorCode::kInvalidArgument, "robot body: " + path + ": " + problem);
}

std::string frame_names() {
  std::string names;
  for (int f = 0; f < kPandaFrameCount; ++f) {
    names += (f ? "|" : "") + std::string(to_string(static_cast<PandaFrame>(f)));
  }
  return names;
}

std::string child(const std::string& path, std::string_view key) { return path + "." + std::string(key); }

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

Eigen::Vector3d vec3(const json& obj, const std::string& path, std::string_view key) {
  const json& j = required(obj, path, key);
  const std::string p = child(path, key);
  if (!j.is_array() || j.size() != 3) fail(p, "must be an array of 3 numbers");
  return {number(j[0], p + "[0]"), number(j[1], p + "[1]"), number(j[2], p + "[2]")};
}

BodyCapsule parse_capsule(const json& j, const std::string& path) {
  if (!j.is_object()) fail(path, "must be an object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& key = it.key();
    if (key != "name" && key != "frame" && key != "p0" && key != "p1" && key != "radius") {
      fail(child(path, key), "unknown key");
    }
  }
  BodyCapsule c;
  const json& frame = required(j, path, "frame");
  if (!frame.is_string()) fail(child(path, "frame"), "must be a string");
  if (!panda_frame_from_string(frame.get<std::string>(), c.frame)) {
    fail(child(path, "frame"), "unknown frame '" + frame.get<std::string>() + "' (" + frame_names() + ")");
  }
  c.name = to_string(c.frame);
  if (j.contains("name")) {
    if (!j["name"].is_string()) fail(child(path, "name"), "must be a string");
    c.name = j["name"].get<std::string>();
  }
  c.p0_X_m = vec3(j, path, "p0");
  c.p1_X_m = vec3(j, path, "p1");
  const json& radius = required(j, path, "radius");
  if (!radius.is_number()) fail(child(path, "radius"), "must be a number");
  c.radius_m = radius.get<double>();
  return c;
}

BodyCapsule capsule(const char* name, PandaFrame frame, Eigen::Vector3d p0_X_m, Eigen::Vector3d p1_X_m,
                    double radius_m) {
  return BodyCapsule{name, frame, p0_X_m, p1_X_m, radius_m};
}

}  // namespace

bool panda_frame_from_string(std::string_view name, PandaFrame& frame) {
  for (int f = 0; f < kPandaFrameCount; ++f) {
    if (name == to_string(static_cast<PandaFrame>(f))) {
      frame = static_cast<PandaFrame>(f);
      return true;
    }
  }
  return false;
}

RobotBody default_panda_body() {
  using F = PandaFrame;
  using V = Eigen::Vector3d;
  // Frame origins (panda.h's modified DH): link i's frame sits on joint i's axis (its z). In frame
  // i the next frame's origin is at (a, −d·sin α, d·cos α) of the next DH row: base → link1
  // (0, 0, 0.333); link2 → link3 (0, −0.316, 0); link3 → link4 (0.0825, 0, 0); link4 → link5
  // (−0.0825, 0.384, 0); link6 → link7 (0.088, 0, 0); link7 → flange (0, 0, 0.107). Each housing
  // of joint i+1 is fixed in link i, along joint i+1's axis as seen from frame i.
  RobotBody body;
  body.capsules = {
      // The base (link 0): the pedestal up to link 1's housing, ≈ 0.2 m across.
      capsule("link0", F::kBase, V(-0.03, 0, 0.09), V(0, 0, 0.15), 0.09),
      // Link 1: the vertical column from the base to the shoulder, and joint 2's housing (along
      // frame 1's y, the axis of joint 2).
      capsule("link1", F::kLink1, V(0, 0, -0.19), V(0, 0, -0.02), 0.08),
      capsule("joint2", F::kLink1, V(0, -0.075, 0), V(0, 0.075, 0), 0.08),
      // Link 2: the shoulder towards the upper arm (frame 2's −y).
      capsule("link2", F::kLink2, V(0, 0, 0), V(0, -0.16, 0), 0.075),
      // Link 3: the upper arm up to the elbow, the elbow's offset, and joint 4's housing (along
      // frame 3's −y).
      capsule("link3", F::kLink3, V(0, 0, -0.17), V(0, 0, 0), 0.075),
      capsule("joint4", F::kLink3, V(0.0825, 0.065, 0), V(0.0825, -0.065, 0), 0.075),
      // Link 4: from the elbow back onto the forearm's axis.
      capsule("link4", F::kLink4, V(0, 0, 0), V(-0.0825, 0.10, 0), 0.075),
      // Link 5: the forearm (frame 5's z) up to the wrist.
      capsule("link5", F::kLink5, V(0, 0, -0.28), V(0, 0, -0.03), 0.07),
      // Link 6: joint 6's housing (its axis, frame 6's z) and the offset to joint 7.
      capsule("joint6", F::kLink6, V(0, 0, -0.06), V(0, 0, 0.04), 0.075),
      capsule("link6", F::kLink6, V(0, 0, 0), V(0.088, 0, 0), 0.07),
      // Link 7: joint 7's housing down to the flange (frame 7's z).
      capsule("link7", F::kLink7, V(0, 0, -0.03), V(0, 0, 0.08), 0.065),
      // The Franka Hand (end-effector frame, z out of the gripper, fingers along y): the body
      // (±0.030 × ±0.100 m from the flange at z = −0.1034 to z = −0.045) and the two fingers
      // (y ±0.02 … ±0.03, x ±0.01, z −0.045 … 0).
      capsule("hand", F::kEndEffector, V(0, -0.07, -0.072), V(0, 0.07, -0.072), 0.045),
      capsule("finger_left", F::kEndEffector, V(0, 0.025, -0.042), V(0, 0.025, -0.012), 0.016),
      capsule("finger_right", F::kEndEffector, V(0, -0.025, -0.042), V(0, -0.025, -0.012), 0.016),
  };
  return body;
}

void validate(const RobotBody& body) {
  if (body.capsules.size() > kMaxBodyCapsules) {
    fail("capsules",
         std::to_string(body.capsules.size()) + " capsules exceed the bound of " + std::to_string(kMaxBodyCapsules));
  }
  for (size_t i = 0; i < body.capsules.size(); ++i) {
    const BodyCapsule& c = body.capsules[i];
    const std::string path = "capsules[" + std::to_string(i) + "]";
    const int f = static_cast<int>(c.frame);
    if (f < 0 || f >= kPandaFrameCount) fail(child(path, "frame"), "unknown frame " + std::to_string(f));
    if (!c.p0_X_m.allFinite()) fail(child(path, "p0"), "must be finite");
    if (!c.p1_X_m.allFinite()) fail(child(path, "p1"), "must be finite");
    if (!std::isfinite(c.radius_m) || c.radius_m <= 0) fail(child(path, "radius"), "must be finite and > 0");
  }
}

RobotBody parse_robot_body(std::string_view json_text) {
  json root;
  try {
    root = json::parse(json_text);
  } catch (const json::parse_error& e) {
    std::string what = e.what();
    if (const size_t tag_end = what.find("] "); what.starts_with("[json.exception.") && tag_end != std::string::npos) {
      what.erase(0, tag_end + 2);
    }
    throw Error(ErrorCode::kInvalidArgument, "robot body: JSON syntax error: " + what);
  }
  if (!root.is_object()) fail("(top level)", "must be an object");
  for (auto it = root.begin(); it != root.end(); ++it) {
    if (it.key() != "capsules") fail(it.key(), "unknown key");
  }
  const auto it = root.find("capsules");
  if (it == root.end()) fail("capsules", "missing required key");
  if (!it->is_array()) fail("capsules", "must be an array");
  if (it->size() > kMaxBodyCapsules) {
    fail("capsules", std::to_string(it->size()) + " capsules exceed the bound of " + std::to_string(kMaxBodyCapsules));
  }
  RobotBody body;
  for (size_t i = 0; i < it->size(); ++i) {
    body.capsules.push_back(parse_capsule((*it)[i], "capsules[" + std::to_string(i) + "]"));
  }
  validate(body);
  return body;
}

RobotBody load_robot_body(const std::filesystem::path& file) {
  const std::string name = "robot body file " + file.string();
  std::error_code ec;
  if (std::filesystem::is_directory(file, ec)) throw Error(ErrorCode::kIo, name + ": is a directory, not a file");
  if (!std::filesystem::exists(file, ec)) throw Error(ErrorCode::kIo, name + ": file not found");
  std::ifstream in(file, std::ios::binary);
  if (!in) throw Error(ErrorCode::kIo, name + ": cannot open");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw Error(ErrorCode::kIo, name + ": read failed");
  try {
    return parse_robot_body(text.str());
  } catch (const Error& e) {
    const std::string what = e.what();
    if (e.code() != ErrorCode::kInvalidArgument || !what.starts_with("robot body: ")) throw;
    throw Error(e.code(), name + ": " + what.substr(12));
  }
}

std::string robot_body_to_json(const RobotBody& body) {
  json capsules = json::array();
  for (const BodyCapsule& c : body.capsules) {
    capsules.push_back({{"name", c.name},
                        {"frame", to_string(c.frame)},
                        {"p0", {c.p0_X_m.x(), c.p0_X_m.y(), c.p0_X_m.z()}},
                        {"p1", {c.p1_X_m.x(), c.p1_X_m.y(), c.p1_X_m.z()}},
                        {"radius", c.radius_m}});
  }
  return json{{"capsules", capsules}}.dump(2) + "\n";
}

std::vector<Capsule> posed_body_W(const RobotBody& body, const PandaKinematics& robot, const Eigen::VectorXd& q_rad,
                                  const Eigen::Isometry3d& T_W_B) {
  validate(body);
  if (q_rad.size() != kPandaJoints) {
    throw Error(ErrorCode::kInvalidArgument,
                "q: expected " + std::to_string(kPandaJoints) + " joint angles, got " + std::to_string(q_rad.size()));
  }
  for (int i = 0; i < kPandaJoints; ++i) {
    if (!std::isfinite(q_rad[i])) {
      throw Error(ErrorCode::kInvalidArgument, "q[" + std::to_string(i) + "]: must be finite");
    }
  }
  validate_pose(T_W_B.matrix());
  const PandaPoses T_B = robot.forward_kinematics(JointVector(q_rad));
  std::vector<Capsule> out;
  out.reserve(body.capsules.size());
  for (const BodyCapsule& c : body.capsules) {
    const Eigen::Isometry3d T_W_X = T_W_B * T_B[static_cast<size_t>(c.frame)];
    out.push_back(Capsule{T_W_X * c.p0_X_m, T_W_X * c.p1_X_m, c.radius_m});
  }
  return out;
}

std::vector<MaskCapsule> body_mask_capsules_C(std::span<const Capsule> body_W, const Eigen::Matrix4d& T_W_C) {
  validate_pose(T_W_C);
  std::vector<MaskCapsule> out;
  out.reserve(body_W.size());
  for (const Capsule& c : body_W) out.push_back(mask_capsule_from_world(c.p0_W, c.p1_W, c.radius_m, T_W_C));
  return out;
}

void add_posed_body(Scene& scene, const RobotBody& body, const PandaKinematics& robot, const Eigen::VectorXd& q_rad,
                    const Eigen::Isometry3d& T_W_B) {
  const std::vector<Capsule> capsules = posed_body_W(body, robot, q_rad, T_W_B);
  for (const Capsule& c : capsules) normalized(c);  // every one valid before the scene changes
  for (const Capsule& c : capsules) scene.add(c);
}

}  // namespace forcefield::control
