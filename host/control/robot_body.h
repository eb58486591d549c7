#pragma once
// The robot's own body as capsules fixed in the Panda's link frames (panda.h), posed by the joint
// state q and the base pose T_W_B. It is what the depth mask (forcefield/depth_mask.h) removes
// from a camera's depth image before integration, so that the arm is never fused as an obstacle,
// and what a rendered scene adds to show the arm to its cameras.
//
// Frames: W = world, B = robot base, X = the frame a capsule is fixed in (any PandaFrame: "base",
// "link1" … "link7", "flange", "end_effector"). Metres, radians.
//
// Robot body files (JSON):
//
//   {
//     "capsules": [
//       {"name": "link1", "frame": "link1", "p0": [0, 0, -0.19], "p1": [0, 0, 0], "radius": 0.08},
//       {"frame": "end_effector", "p0": [0, -0.075, -0.07], "p1": [0, 0.075, -0.07], "radius": 0.045}
//     ]
//   }
//
// "capsules" is required (an array of at most kMaxBodyCapsules objects; it may be empty). Each
// capsule: "frame" (a PandaFrame name, as to_string(PandaFrame) spells it), "p0" and "p1"
// (arrays of 3 finite numbers: the segment's ends in that frame, metres; equal ends make a ball),
// "radius" (finite, > 0, metres) are required; "name" (a string) is optional (default: the frame
// name). Errors: unknown keys, missing keys, wrong types, non-finite numbers, a non-positive
// radius, an unknown frame name or too many capsules throw Error{kInvalidArgument} with the
// message "robot body: <key path>: <problem>", e.g. "robot body: capsules[3].radius: must be
// finite and > 0" or "robot body: capsules[0].frame: unknown frame 'link8' (base|link1|…)"; a
// JSON syntax error also; load_robot_body puts "robot body file <path>: " in front instead of
// "robot body: ", and a missing or unreadable file is Error{kIo} naming it.
//
// Thread safety: value types and pure functions; any thread.

#include <cstddef>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "control/panda.h"
#include "forcefield/depth_mask.h"
#include "scene/scene.h"

namespace forcefield::control {

/// Most capsules a body may have: the depth mask's bound (forcefield/depth_mask.h's
/// kMaxMaskCapsules, asserted equal in robot_body.cpp).
inline constexpr size_t kMaxBodyCapsules = 64;

/// A capsule fixed in the link frame `frame`: every point within radius_m of the segment
/// p0_X_m–p1_X_m (frame coordinates, metres).
struct BodyCapsule {
  std::string name;
  PandaFrame frame = PandaFrame::kBase;
  Eigen::Vector3d p0_X_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d p1_X_m = Eigen::Vector3d::Zero();
  double radius_m = 0.0;
};

struct RobotBody {
  std::vector<BodyCapsule> capsules;
};

/// The default Panda (FER) with the Franka Hand, 14 capsules. Segment lengths follow the DH
/// offsets of panda.h (0.333, 0.316, 0.0825, 0.384, 0.088, 0.107 m); radii are read off the arm's
/// published dimensional drawing (link housings about 0.12–0.15 m across) and the hand's outline
/// (control_points.h's HandGeometry). APPROXIMATE: each capsule was drawn to enclose its link's
/// housing with about 1 cm to spare, so the model is slightly conservative (it masks a little
/// more than the arm); it is not fitted to the CAD meshes. Give a measured model in JSON where
/// that matters.
RobotBody default_panda_body();

/// Throws Error{kInvalidArgument} ("robot body: capsules[i].<field>: <problem>") for more than
/// kMaxBodyCapsules capsules, a frame outside PandaFrame, a non-finite end or a radius that is
/// not finite and > 0.
void validate(const RobotBody& body);

/// Parses a robot body file's JSON text (schema above) and validates it.
RobotBody parse_robot_body(std::string_view json_text);
/// Reads and parses a robot body file.
RobotBody load_robot_body(const std::filesystem::path& file);
/// The JSON text of `body` (the schema above; parse_robot_body reads it back unchanged: numbers
/// are written with round-trip precision).
std::string robot_body_to_json(const RobotBody& body);

/// The frame named `name` (to_string(PandaFrame) spelling), or false.
bool panda_frame_from_string(std::string_view name, PandaFrame& frame);

/// The world-frame capsules of `body` at joint state q_rad (7 angles, radians) and base pose
/// T_W_B: p_W = T_W_B · T_B_X(q) · p_X for both ends, radius unchanged, in the body's order.
/// Throws Error{kInvalidArgument} for a q that is not 7 finite values ("q: …"), Error{kInvalidPose}
/// for a T_W_B that is not rigid (validate_pose), and validates the body.
std::vector<Capsule> posed_body_W(const RobotBody& body, const PandaKinematics& robot, const Eigen::VectorXd& q_rad,
                                  const Eigen::Isometry3d& T_W_B);

/// The posed body as the depth mask takes it: each world capsule seen from a camera at T_W_C
/// (mask_capsule_from_world). Throws Error{kInvalidPose} for a T_W_C that is not rigid.
std::vector<MaskCapsule> body_mask_capsules_C(std::span<const Capsule> body_W, const Eigen::Matrix4d& T_W_C);

/// Adds the posed body (posed_body_W) to `scene` as capsule solids, so that render_depth sees the
/// arm. Validates everything before adding anything: on error the scene is unchanged.
void add_posed_body(Scene& scene, const RobotBody& body, const PandaKinematics& robot, const Eigen::VectorXd& q_rad,
                    const Eigen::Isometry3d& T_W_B);

}  // namespace forcefield::control
