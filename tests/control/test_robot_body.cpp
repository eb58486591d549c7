// The robot body model: the default Panda capsules cover the kinematic chain, posing follows the
// forward kinematics, bad joint states and body files are typed errors naming the key path.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>

#include <nlohmann/json.hpp>

#include "control/panda.h"
#include "control/robot_body.h"
#include "forcefield/error.h"
#include "scene/scene.h"

namespace forcefield::control {
namespace {

using Eigen::Vector3d;

// Positions computed twice the same way differ only by rounding.
constexpr double kPoseTolerance_m = 1e-12;
// Points of the kinematic chain sampled every this many metres.
constexpr double kChainSampleSpacing_m = 0.005;

JointVector random_q(std::mt19937_64& rng, const JointLimits& l) {
  JointVector q;
  for (int i = 0; i < kPandaJoints; ++i)
    q[i] = std::uniform_real_distribution<double>(l.q_min_rad[i], l.q_max_rad[i])(rng);
  return q;
}

double body_distance(const std::vector<Capsule>& capsules, const Vector3d& p_W) {
  double d = INFINITY;
  for (const Capsule& c : capsules) d = std::min(d, signed_distance(c, p_W));
  return d;
}

Eigen::Isometry3d some_base_pose() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.rotate(Eigen::AngleAxisd(0.3, Vector3d::UnitZ()));
  T.translation() = Vector3d(0.2, -0.1, 0.75);
  return T;
}

TEST(RobotBody, DefaultPandaIsValidAndWithinTheBound) {
  const RobotBody body = default_panda_body();
  EXPECT_NO_THROW(validate(body));
  EXPECT_EQ(body.capsules.size(), 14u);
  EXPECT_LE(body.capsules.size(), kMaxBodyCapsules);
  for (const BodyCapsule& c : body.capsules) {
    EXPECT_GE(c.radius_m, 0.015) << c.name;
    EXPECT_LE(c.radius_m, 0.1) << c.name;
  }
}

// Every point of the chain of joint-frame origins (base → joint 2 → elbow → wrist → flange → the
// hand down to 3 cm above the TCP, where the fingers' gap begins) lies inside the body, for the
// ready pose and random joint states: the capsules follow their links.
TEST(RobotBody, DefaultPandaCoversTheKinematicChain) {
  const PandaKinematics robot;
  const RobotBody body = default_panda_body();
  std::mt19937_64 rng(5);
  std::vector<JointVector> qs{panda_ready_q(), JointVector::Zero()};
  for (int i = 0; i < 20; ++i) qs.push_back(random_q(rng, robot.limits()));
  const Eigen::Isometry3d T_W_B = some_base_pose();
  for (const JointVector& q : qs) {
    const std::vector<Capsule> capsules = posed_body_W(body, robot, q, T_W_B);
    const PandaPoses T = robot.forward_kinematics(q);
    auto at = [&](PandaFrame f, const Vector3d& p_X) { return T_W_B * T[static_cast<size_t>(f)] * p_X; };
    const std::vector<Vector3d> chain{
        at(PandaFrame::kBase, Vector3d(0, 0, 0.1)),      at(PandaFrame::kLink1, Vector3d::Zero()),
        at(PandaFrame::kLink3, Vector3d::Zero()),        at(PandaFrame::kLink4, Vector3d::Zero()),
        at(PandaFrame::kLink4, Vector3d(-0.0825, 0, 0)),  // the forearm's axis below the wrist
        at(PandaFrame::kLink5, Vector3d::Zero()),        at(PandaFrame::kLink7, Vector3d::Zero()),
        at(PandaFrame::kFlange, Vector3d::Zero()),       at(PandaFrame::kEndEffector, Vector3d(0, 0, -0.03)),
    };
    for (size_t s = 0; s + 1 < chain.size(); ++s) {
      const Vector3d a = chain[s], b = chain[s + 1];
      const int n = std::max(1, int(std::ceil((b - a).norm() / kChainSampleSpacing_m)));
      for (int k = 0; k <= n; ++k) {
        const Vector3d p = a + (b - a) * (double(k) / n);
        EXPECT_LT(body_distance(capsules, p), 0.0) << "segment " << s << " sample " << k << " q " << q.transpose();
      }
    }
    // The fingertips' outer faces (HandGeometry's 3 cm) are inside or on the finger capsules.
    EXPECT_LE(body_distance(capsules, at(PandaFrame::kEndEffector, Vector3d(0, 0.03, -0.002))), 0.0);
    EXPECT_LE(body_distance(capsules, at(PandaFrame::kEndEffector, Vector3d(0, -0.03, -0.002))), 0.0);
  }
}

TEST(RobotBody, PosedCapsulesFollowTheForwardKinematics) {
  const PandaKinematics robot;
  const RobotBody body = default_panda_body();
  const JointVector q = panda_ready_q();
  const Eigen::Isometry3d T_W_B = some_base_pose();
  const std::vector<Capsule> capsules = posed_body_W(body, robot, q, T_W_B);
  ASSERT_EQ(capsules.size(), body.capsules.size());
  const PandaPoses T = robot.forward_kinematics(q);
  for (size_t i = 0; i < capsules.size(); ++i) {
    const Eigen::Isometry3d T_W_X = T_W_B * T[static_cast<size_t>(body.capsules[i].frame)];
    EXPECT_LT((capsules[i].p0_W - T_W_X * body.capsules[i].p0_X_m).norm(), kPoseTolerance_m);
    EXPECT_LT((capsules[i].p1_W - T_W_X * body.capsules[i].p1_X_m).norm(), kPoseTolerance_m);
    EXPECT_EQ(capsules[i].radius_m, body.capsules[i].radius_m);
  }
  // The hand capsule sits just above the ready pose's TCP (0.3069, 0, 0.4869) in the base frame.
  const Vector3d tcp_W = T_W_B * Vector3d(0.3069, 0, 0.4869);
  EXPECT_NEAR((0.5 * (capsules[11].p0_W + capsules[11].p1_W) - tcp_W).norm(), 0.072, 1e-3);

  // Seen from a camera: p_C = T_W_C⁻¹ · p_W for both ends.
  Eigen::Matrix4d T_W_C = Eigen::Matrix4d::Identity();
  T_W_C.topLeftCorner<3, 3>() = Eigen::AngleAxisd(2.0, Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  T_W_C.topRightCorner<3, 1>() = Vector3d(1.2, 0.4, 0.9);
  const std::vector<MaskCapsule> capsules_C = body_mask_capsules_C(capsules, T_W_C);
  ASSERT_EQ(capsules_C.size(), capsules.size());
  for (size_t i = 0; i < capsules.size(); ++i) {
    const Eigen::Vector4d p0_C = T_W_C.inverse() * capsules[i].p0_W.homogeneous();
    const Eigen::Vector4d p1_C = T_W_C.inverse() * capsules[i].p1_W.homogeneous();
    EXPECT_LT((capsules_C[i].p0_C_m - p0_C.head<3>()).norm(), kPoseTolerance_m);
    EXPECT_LT((capsules_C[i].p1_C_m - p1_C.head<3>()).norm(), kPoseTolerance_m);
    EXPECT_EQ(capsules_C[i].radius_m, capsules[i].radius_m);
  }
  T_W_C(3, 0) = 0.5;  // not a rigid transform
  EXPECT_THROW(body_mask_capsules_C(capsules, T_W_C), Error);

  Scene scene;
  add_posed_body(scene, body, robot, q, T_W_B);
  EXPECT_EQ(scene.solids().size(), body.capsules.size());
  EXPECT_LT(scene.signed_distance(T_W_B * T[3].translation()), 0.0);  // the elbow is inside
}

std::string error_of(const std::function<void()>& f, ErrorCode code) {
  try {
    f();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), code) << e.what();
    return e.what();
  }
  ADD_FAILURE() << "no error";
  return "";
}

TEST(RobotBody, BadJointStatesAndPosesAreTypedErrorsAndChangeNothing) {
  const PandaKinematics robot;
  const RobotBody body = default_panda_body();
  Scene scene;
  scene.add(Sphere{{0, 0, 0}, 1.0});
  const Eigen::Isometry3d I = Eigen::Isometry3d::Identity();
  EXPECT_EQ(
      error_of([&] { add_posed_body(scene, body, robot, Eigen::VectorXd::Zero(6), I); }, ErrorCode::kInvalidArgument),
      "q: expected 7 joint angles, got 6");
  EXPECT_EQ(error_of([&] { posed_body_W(body, robot, Eigen::VectorXd::Zero(8), I); }, ErrorCode::kInvalidArgument),
            "q: expected 7 joint angles, got 8");
  Eigen::VectorXd q = panda_ready_q();
  q[3] = NAN;
  EXPECT_EQ(error_of([&] { add_posed_body(scene, body, robot, q, I); }, ErrorCode::kInvalidArgument),
            "q[3]: must be finite");
  q[3] = INFINITY;
  EXPECT_EQ(error_of([&] { posed_body_W(body, robot, q, I); }, ErrorCode::kInvalidArgument), "q[3]: must be finite");
  Eigen::Isometry3d scaled = I;
  scaled.linear() *= 1.5;
  error_of([&] { add_posed_body(scene, body, robot, panda_ready_q(), scaled); }, ErrorCode::kInvalidPose);
  RobotBody bad = body;
  bad.capsules[4].radius_m = 0.0;
  EXPECT_EQ(error_of([&] { add_posed_body(scene, bad, robot, panda_ready_q(), I); }, ErrorCode::kInvalidArgument),
            "robot body: capsules[4].radius: must be finite and > 0");
  bad.capsules[4].radius_m = NAN;
  error_of([&] { validate(bad); }, ErrorCode::kInvalidArgument);
  bad = body;
  bad.capsules[2].p1_X_m.x() = INFINITY;
  EXPECT_EQ(error_of([&] { validate(bad); }, ErrorCode::kInvalidArgument),
            "robot body: capsules[2].p1: must be finite");
  bad = body;
  bad.capsules.resize(kMaxBodyCapsules + 1, body.capsules[0]);
  error_of([&] { validate(bad); }, ErrorCode::kInvalidArgument);
  EXPECT_EQ(scene.solids().size(), 1u);  // nothing was added by any failed call
}

TEST(RobotBody, JsonRoundTripsTheDefaultModel) {
  const RobotBody body = default_panda_body();
  const RobotBody back = parse_robot_body(robot_body_to_json(body));
  ASSERT_EQ(back.capsules.size(), body.capsules.size());
  for (size_t i = 0; i < body.capsules.size(); ++i) {
    EXPECT_EQ(back.capsules[i].name, body.capsules[i].name);
    EXPECT_EQ(back.capsules[i].frame, body.capsules[i].frame);
    EXPECT_EQ(back.capsules[i].p0_X_m, body.capsules[i].p0_X_m);
    EXPECT_EQ(back.capsules[i].p1_X_m, body.capsules[i].p1_X_m);
    EXPECT_EQ(back.capsules[i].radius_m, body.capsules[i].radius_m);
  }
  // "name" is optional and defaults to the frame's name; an empty list is a body without capsules.
  const RobotBody minimal =
      parse_robot_body(R"({"capsules": [{"frame": "link7", "p0": [0, 0, 0], "p1": [0, 0, 0.1], "radius": 0.05}]})");
  ASSERT_EQ(minimal.capsules.size(), 1u);
  EXPECT_EQ(minimal.capsules[0].name, "link7");
  EXPECT_EQ(minimal.capsules[0].frame, PandaFrame::kLink7);
  EXPECT_TRUE(parse_robot_body(R"({"capsules": []})").capsules.empty());
}

TEST(RobotBody, JsonErrorsNameTheKeyPath) {
  using json = nlohmann::json;
  const json valid = json::parse(R"({"capsules": [
      {"name": "a", "frame": "link1", "p0": [0, 0, 0], "p1": [0, 0, 0.1], "radius": 0.05},
      {"frame": "end_effector", "p0": [0, 0, 0], "p1": [0, 0.1, 0], "radius": 0.02}]})");
  struct Case {
    std::function<void(json&)> mutate;
    std::string message;
  };
  const std::vector<Case> cases{
      {[](json& j) { j["joints"] = 1; }, "robot body: joints: unknown key"},
      {[](json& j) { j.erase("capsules"); }, "robot body: capsules: missing required key"},
      {[](json& j) { j["capsules"] = json::object(); }, "robot body: capsules: must be an array"},
      {[](json& j) { j["capsules"][1]["colour"] = "red"; }, "robot body: capsules[1].colour: unknown key"},
      {[](json& j) { j["capsules"][1]["radius"] = 0; }, "robot body: capsules[1].radius: must be finite and > 0"},
      {[](json& j) { j["capsules"][0]["radius"] = -0.01; }, "robot body: capsules[0].radius: must be finite and > 0"},
      {[](json& j) { j["capsules"][0]["radius"] = "5"; }, "robot body: capsules[0].radius: must be a number"},
      {[](json& j) { j["capsules"][1]["frame"] = "link8"; },
       "robot body: capsules[1].frame: unknown frame 'link8' "
       "(base|link1|link2|link3|link4|link5|link6|link7|flange|end_effector)"},
      {[](json& j) { j["capsules"][1]["frame"] = 3; }, "robot body: capsules[1].frame: must be a string"},
      {[](json& j) { j["capsules"][0].erase("p1"); }, "robot body: capsules[0].p1: missing required key"},
      {[](json& j) {
         j["capsules"][0]["p0"] = {0, 0};
       },
       "robot body: capsules[0].p0: must be an array of 3 numbers"},
      {[](json& j) { j["capsules"][0]["p0"][2] = nullptr; }, "robot body: capsules[0].p0[2]: must be a number"},
      {[](json& j) { j["capsules"][0]["name"] = 7; }, "robot body: capsules[0].name: must be a string"},
      {[](json& j) { j["capsules"][0] = 7; }, "robot body: capsules[0]: must be an object"},
      {[](json& j) { j = json::array(); }, "robot body: (top level): must be an object"},
      {[](json& j) {
         for (int i = 0; i < 70; ++i) j["capsules"].push_back(j["capsules"][0]);
       },
       "robot body: capsules: 72 capsules exceed the bound of 64"},
  };
  for (const Case& c : cases) {
    json j = valid;
    c.mutate(j);
    EXPECT_EQ(error_of([&] { parse_robot_body(j.dump()); }, ErrorCode::kInvalidArgument), c.message);
  }
  EXPECT_EQ(error_of([&] { parse_robot_body("{\"capsules\": ["); }, ErrorCode::kInvalidArgument)
                .rfind("robot body: JSON syntax error: ", 0),
            0u);
}

TEST(RobotBody, FilesNameThemselvesInErrors) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("forcefield_test_robot_body_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::filesystem::path good = dir / "body.json", bad = dir / "bad.json";
  std::ofstream(good) << robot_body_to_json(default_panda_body());
  std::ofstream(bad) << R"({"capsules": [{"frame": "link1", "p0": [0, 0, 0], "p1": [0, 0, 1], "radius": 0}]})";
  EXPECT_EQ(load_robot_body(good).capsules.size(), default_panda_body().capsules.size());
  EXPECT_EQ(error_of([&] { load_robot_body(bad); }, ErrorCode::kInvalidArgument),
            "robot body file " + bad.string() + ": capsules[0].radius: must be finite and > 0");
  EXPECT_EQ(error_of([&] { load_robot_body(dir / "missing.json"); }, ErrorCode::kIo),
            "robot body file " + (dir / "missing.json").string() + ": file not found");
  error_of([&] { load_robot_body(dir); }, ErrorCode::kIo);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace forcefield::control
