#pragma once
// The self-filter scene shared by the depth-mask tests: a Panda (the default capsule body,
// control/robot_body.h) standing on a table at the world origin in its ready pose, a box beside
// it, and external cameras that see the arm from three sides.
#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "control/panda.h"
#include "control/robot_body.h"
#include "forcefield/camera.h"
#include "forcefield/depth_mask.h"
#include "scene/scene.h"

namespace forcefield::testing {

struct SelfFilterScene {
  control::PandaKinematics robot;
  control::RobotBody body = control::default_panda_body();
  control::JointVector q = control::panda_ready_q();
  Eigen::Isometry3d T_W_B = Eigen::Isometry3d::Identity();  // the base on the table at the origin
  Scene environment;                                        // table and box only
  Scene scene;                                              // environment + the posed arm
  std::vector<Capsule> body_W;                              // the posed arm

  SelfFilterScene() {
    environment.add(Plane{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ()});  // table top z = 0
    Box box;
    box.center_W = Eigen::Vector3d(0.45, -0.45, 0.10);
    box.size_m = Eigen::Vector3d(0.2, 0.2, 0.2);
    environment.add(box);
    scene = environment;
    control::add_posed_body(scene, body, robot, q, T_W_B);
    body_W = control::posed_body_W(body, robot, q, T_W_B);
  }

  /// Signed distance to the arm's capsules (metres, negative inside).
  double body_distance(const Eigen::Vector3d& p_W) const {
    double d = INFINITY;
    for (const Capsule& c : body_W) d = std::min(d, signed_distance(c, p_W));
    return d;
  }

  /// The posed arm in the frame of a camera at T_W_C.
  std::vector<MaskCapsule> body_C(const Eigen::Matrix4d& T_W_C) const {
    return control::body_mask_capsules_C(body_W, T_W_C);
  }
};

/// 320 × 240 pixels, 63° wide, principal point off the image centre (so that a swapped or
/// half-pixel-shifted convention shows).
inline Intrinsics self_filter_camera() { return pinhole(260.0, 255.0, 161.3, 118.6, 320, 240); }

/// Three external views, 1.4–1.8 m from the arm, each seeing the arm, the table and the box.
inline std::vector<Eigen::Matrix4d> self_filter_views() {
  const Eigen::Vector3d target(0.25, -0.05, 0.35);
  return {look_at_T_W_C({1.45, 0.75, 1.05}, target, Eigen::Vector3d::UnitZ()),
          look_at_T_W_C({1.25, -1.05, 0.85}, target, Eigen::Vector3d::UnitZ()),
          look_at_T_W_C({-0.55, 1.15, 1.20}, target, Eigen::Vector3d::UnitZ())};
}

/// A wrist camera on the hand (8 cm off the hand's axis, 10 cm above the TCP, outside every
/// capsule), looking at a point 5 cm beyond the fingertips: it sees both fingers close up, and
/// the table.
inline Eigen::Matrix4d self_filter_wrist_view(const SelfFilterScene& s) {
  const Eigen::Isometry3d T_W_EE = s.T_W_B * s.robot.pose(s.q, control::PandaFrame::kEndEffector);
  return look_at_T_W_C(T_W_EE * Eigen::Vector3d(0.08, 0, -0.10), T_W_EE * Eigen::Vector3d(0, 0, 0.05),
                       T_W_EE.linear() * Eigen::Vector3d::UnitX());
}

inline constexpr double kSelfFilterMinDepthM = 0.05, kSelfFilterMaxDepthM = 4.0;

}  // namespace forcefield::testing
