// The reach and packing scenarios of `forcefield simulate` (see scenarios.h).
#include "control/scenarios.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "forcefield/error.h"

namespace forcefield::control {

namespace {

Box make_box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  Box b;
  b.center_W = 0.5 * (lo + hi);
  b.size_m = hi - lo;
  return b;
}

Intrinsics d435_depth_640() { return pinhole(385.0, 385.0, 319.5, 239.5, 640, 480); }

// The hand pointing straight down, fingers opening along world ∓y (the ready orientation).
Eigen::Matrix3d hand_down() { return Eigen::Vector3d(1, -1, -1).asDiagonal(); }

Eigen::Isometry3d base_pose_W() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(-0.5, 0.0, 0.0);
  return T;
}

JointVector start_configuration(const Eigen::Vector3d& p_B, const Eigen::Matrix3d& R_B_EE) {
  const PandaKinematics robot;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R_B_EE;
  T.translation() = p_B;
  JointVector q;
  if (!robot.inverse_kinematics(T, panda_ready_q(), q)) {
    throw Error(ErrorCode::kInvalidArgument, "scenario: the start pose is not reachable");
  }
  return q;
}

// A hand-down straight-line reach from start_W to goal_W (world) in move_s, the run lasting
// duration_s, with the gripper's control and probe points; the goal counts within 1 cm per axis.
SimConfig hand_down_reach(const std::string& name, const Eigen::Vector3d& start_W, const Eigen::Vector3d& goal_W,
                          double move_s, double duration_s, const HandGeometry& hand, const ScenarioOptions& o) {
  SimConfig c;
  c.name = name;
  c.T_W_B = base_pose_W();
  c.reach.start_B_m = c.T_W_B.inverse() * start_W;
  c.reach.goal_B_m = c.T_W_B.inverse() * goal_W;
  c.reach.R_B_EE = hand_down();
  c.reach.move_s = move_s;
  c.duration_s = duration_s;
  c.q_start_rad = start_configuration(c.reach.start_B_m, c.reach.R_B_EE);
  c.control_points = gripper_control_points(hand);
  c.probe_points = gripper_probe_points(hand);
  c.robot_forces = o.forces;
  c.robot_force_gain_Nm = o.robot_force_gain_Nm;
  c.goal_W_m = goal_W;
  c.goal_tolerance_m = Eigen::Vector3d::Constant(0.01);
  return c;
}

VolumeConfig scene_volume(int64_t resolution, const Eigen::Vector3d& center_W) {
  if (resolution < 16 || resolution > 512) {
    throw Error(ErrorCode::kInvalidArgument, "scenario: resolution must be in 16 … 512");
  }
  const double size_m = 0.8;
  VolumeConfig v = VolumeConfig::cube(resolution, size_m, 0.08, center_W - Eigen::Vector3d::Constant(0.5 * size_m));
  v.merge = MergeScheme::kExp;  // the paper's choice for the user study, exp(n = 3)
  return v;
}

}  // namespace

Eigen::Vector3d PackingBox::opening_center_W(int i) const {
  if (i < 0 || i > 2) throw Error(ErrorCode::kInvalidArgument, "packing: opening must be 0, 1 or 2");
  return {0.0, double(i - 1) * pitch_m, lid_top_m};
}

std::vector<Solid> PackingBox::solids() const {
  std::vector<Solid> out;
  const double z0 = lid_top_m - lid_thickness_m, z1 = lid_top_m, h = 0.5 * opening_m;
  // Lid: two strips along y beside the openings, and the separators between them.
  out.push_back(make_box({h, -half_y_m, z0}, {half_x_m, half_y_m, z1}));
  out.push_back(make_box({-half_x_m, -half_y_m, z0}, {-h, half_y_m, z1}));
  double y = -half_y_m;
  for (int i = 0; i <= 3; ++i) {
    const double y_next = i < 3 ? opening_center_W(i).y() - h : half_y_m;
    if (y_next > y) out.push_back(make_box({-h, y, z0}, {h, y_next, z1}));
    y = i < 3 ? opening_center_W(i).y() + h : y;
  }
  // Walls, up to the lid.
  out.push_back(make_box({half_x_m - wall_m, -half_y_m, 0.0}, {half_x_m, half_y_m, z0}));
  out.push_back(make_box({-half_x_m, -half_y_m, 0.0}, {-half_x_m + wall_m, half_y_m, z0}));
  out.push_back(make_box({-half_x_m + wall_m, half_y_m - wall_m, 0.0}, {half_x_m - wall_m, half_y_m, z0}));
  out.push_back(make_box({-half_x_m + wall_m, -half_y_m, 0.0}, {half_x_m - wall_m, -half_y_m + wall_m, z0}));
  return out;
}

Scenario reach_scenario(const ScenarioOptions& o) {
  Scenario s;
  s.name = "reach";
  const HandGeometry hand;
  // The straight path runs along +y at x = 0 (world), 0.30 m above the table; a cylinder of
  // radius 4 cm stands at y = 0 so that the hand body's +x side (x = +0.03) would cut
  // overlap_m into it (the fingers and the TCP pass outside it).
  Cylinder cylinder;
  cylinder.radius_m = 0.04;
  cylinder.height_m = 0.45;
  cylinder.base_center_W = Eigen::Vector3d(hand.body_half_x_m - o.overlap_m + cylinder.radius_m, 0.0, 0.0);
  s.scene.add(Plane{});  // the table, z = 0
  s.scene.add(cylinder);
  s.description = "straight-line reach past a cylinder (r = 4 cm) that the hand body would cut " +
                  std::to_string(o.overlap_m * 1e3).substr(0, 4) + " mm into";
  s.K = d435_depth_640();
  s.camera_poses_W = orbit_trajectory({0.0, 0.0, 0.15}, 0.55, 0.40, 0.0, 345.0, std::max(1, o.frames));
  s.volume = scene_volume(o.resolution, {0.0, 0.0, 0.25});

  s.sim = hand_down_reach("reach", {0.0, -0.25, 0.30}, {0.0, 0.25, 0.30}, 4.0, 6.0, hand, o);
  return s;
}

Scenario packing_scenario(const ScenarioOptions& o) {
  Scenario s;
  s.name = "packing";
  const PackingBox box;
  const HandGeometry hand;
  const double cube_m = 0.04;
  s.scene.add(Plane{});
  for (const Solid& solid : box.solids()) s.scene.add(solid);
  s.description = "teleoperated packing: a 4 cm cube into opening " + std::to_string(o.opening) +
                  " (10 cm square) of a box lid, operator aim error (" +
                  std::to_string(o.aim_error_W_m.x() * 1e3).substr(0, 4) + ", " +
                  std::to_string(o.aim_error_W_m.y() * 1e3).substr(0, 4) + ") mm";
  s.K = d435_depth_640();
  s.camera_poses_W = orbit_trajectory({0.0, 0.0, 0.15}, 0.55, 0.45, 0.0, 345.0, std::max(1, o.frames));
  // Views from above into each opening, as the arm-mounted camera of the study would give.
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d c = box.opening_center_W(i);
    s.camera_poses_W.push_back(
        look_at_T_W_C(c + Eigen::Vector3d(0.20, 0.05, 0.45), c - Eigen::Vector3d(0, 0, 0.1), Eigen::Vector3d::UnitZ()));
  }
  s.volume = scene_volume(o.resolution, {0.0, 0.0, 0.25});

  SimConfig& c = s.sim;
  c.name = "packing";
  c.T_W_B = base_pose_W();
  const Eigen::Isometry3d T_B_W = c.T_W_B.inverse();
  const Eigen::Vector3d opening_W = box.opening_center_W(o.opening);
  // The cube is held centred on the TCP. The operator lowers it 2 cm into the opening (its centre
  // 2 cm below the lid's top; the hand body then clears the lid by 2.5 cm) and lets go. It is
  // delivered when its footprint lies inside the opening (centre within the opening shrunk by
  // half the cube) and its bottom is at most 1 cm above the lid's top, so that it drops in.
  const Eigen::Vector3d goal_W = opening_W - Eigen::Vector3d(0, 0, 0.02);
  const Eigen::Vector3d aimed_W = goal_W + o.aim_error_W_m;
  const std::vector<Eigen::Vector3d> path_W = {
      {-0.05, -0.25, 0.40},                   // start, up and to the side
      aimed_W + Eigen::Vector3d(0, 0, 0.12),  // above the (misjudged) opening
      aimed_W,                                // down into it
  };
  TeleopTask& t = c.teleop;
  for (const auto& p : path_W) t.op.waypoints_B_m.push_back(T_B_W * p);
  t.op.speed_mps = 0.08;
  t.R_B_EE = hand_down();
  // The device faces the robot from the operator's side: its x and y are the robot's −x and −y.
  t.mapping.R_B_D = Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  t.mapping.scale = 3.0;
  Eigen::Vector3d lo = t.op.waypoints_B_m.front(), hi = lo;
  for (const auto& p : t.op.waypoints_B_m) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  t.mapping.p_B_origin_m = 0.5 * (lo + hi);
  t.tti.gain_Ns_per_m = o.tti_gain_Ns_per_m;
  t.tti.reference_force_inv_m = o.tti_reference_inv_m;
  t.haptics = o.forces && o.haptics_with_forces;
  c.teleoperation = true;
  c.duration_s = 14.0;
  c.q_start_rad = start_configuration(t.op.waypoints_B_m.front(), t.R_B_EE);

  c.control_points = gripper_control_points(hand);
  for (const ControlPoint& p : held_cube_corners(cube_m, Eigen::Vector3d::Zero())) {
    if (p.p_X_m.z() > 0) c.control_points.push_back(p);  // the cube's lower corners (EE z points down)
  }
  c.probe_points = gripper_probe_points(hand);
  const auto cube = box_surface_points("cube", PandaFrame::kEndEffector, Eigen::Vector3d::Constant(-0.5 * cube_m),
                                       Eigen::Vector3d::Constant(0.5 * cube_m), 0.01);
  c.probe_points.insert(c.probe_points.end(), cube.begin(), cube.end());
  c.robot_forces = o.forces;
  c.robot_force_gain_Nm = o.robot_force_gain_Nm;
  c.goal_W_m = goal_W;
  c.goal_tolerance_m =
      Eigen::Vector3d(0.5 * (box.opening_m - cube_m), 0.5 * (box.opening_m - cube_m), 0.02 + 0.5 * cube_m + 0.01);
  return s;
}

std::optional<Box> CrossingBox::at(double t_s) const {
  if (!(enter_s < arrive_s && arrive_s <= leave_s && leave_s < gone_s)) {
    throw Error(ErrorCode::kInvalidArgument, "crossing box: needs enter_s < arrive_s <= leave_s < gone_s");
  }
  if (!(t_s >= enter_s && t_s <= gone_s)) return std::nullopt;
  const double in = minimum_jerk(t_s - enter_s, arrive_s - enter_s);
  const double out = t_s > leave_s ? minimum_jerk(t_s - leave_s, gone_s - leave_s) : 0.0;
  const double y = y_out_m + (in - out) * (y_in_m - y_out_m);
  Box b;
  b.size_m = size_m;
  b.center_W = Eigen::Vector3d(x_m, y, 0.5 * size_m.z());
  return b;
}

Scenario crossing_scenario(const ScenarioOptions& o) {
  Scenario s;
  s.name = "crossing";
  const HandGeometry hand;
  // The hand holds still at goal_W, pointing down. The box slides along +y at x = 0 until its +y
  // face would cut crossing_overlap_m into the hand body's −y end (y = −body_half_y_m); its top
  // (0.42 m) is above the hand body (0.345 … 0.403 m), so the whole side of the body is in its way.
  const Eigen::Vector3d goal_W(0.0, 0.0, 0.30);
  CrossingBox box;
  box.y_in_m = goal_W.y() - hand.body_half_y_m + o.crossing_overlap_m - 0.5 * box.size_m.y();
  if (!std::isfinite(o.crossing_overlap_m) || o.crossing_overlap_m < 0 || o.crossing_overlap_m > 0.15) {
    throw Error(ErrorCode::kInvalidArgument, "crossing: the overlap must be in 0 … 0.15 m");
  }
  if (!std::isfinite(o.live_rate_hz) || o.live_rate_hz <= 0 || o.live_rate_hz > 1000) {
    throw Error(ErrorCode::kInvalidArgument, "crossing: the live camera's rate must be in (0, 1000] Hz");
  }
  (void)box.at(0.0);     // validates the timing
  s.scene.add(Plane{});  // the table; the box is not there at t = 0
  s.world_at = [box](double t_s) {
    Scene scene;
    scene.add(Plane{});
    if (const std::optional<Box> b = box.at(t_s)) scene.add(*b);
    return scene;
  };
  s.description = "the hand holds still while a box (30 x 10 x 42 cm) slides into it (" +
                  std::to_string(o.crossing_overlap_m * 1e3).substr(0, 4) +
                  " mm into the hand body) from t = " + std::to_string(box.enter_s).substr(0, 3) +
                  " s, rests, and has gone at t = " + std::to_string(box.gone_s).substr(0, 3) + " s";
  s.K = d435_depth_640();
  // One fixed camera in front of and above the scene, seeing the box's +x face and the hand; and
  // (overhead_camera) one 1.5 m above the table looking down, as a workcell's ceiling camera. From
  // the first alone the hand, once the box has pushed it aside, hides the place where the box's
  // face was for as long as what is fused there holds it aside (docs/dynamic.md).
  s.live_cameras_T_W_C.push_back(look_at_T_W_C({0.80, 0.60, 0.70}, {0.05, -0.10, 0.30}, Eigen::Vector3d::UnitZ()));
  if (o.overhead_camera) {
    s.live_cameras_T_W_C.push_back(look_at_T_W_C({0.10, 0.00, 1.50}, {0.00, -0.05, 0.25}, Eigen::Vector3d::UnitX()));
  }
  s.camera_poses_W.assign(static_cast<size_t>(std::max(1, o.frames)), s.live_cameras_T_W_C.front());
  s.live_rate_hz = o.live_rate_hz;
  s.forget_rate = o.forget_rate;
  s.forget_threshold_mu = o.forget_threshold_mu;
  s.forget_came = o.forget_came;
  s.robot_blocks_forgetting = o.robot_blocks_forgetting;
  s.robot_hidden_decay_rate = o.robot_hidden_decay_rate;
  s.robot_margin_m = o.robot_margin_m;
  s.self_filter = o.self_filter;
  s.volume = scene_volume(o.resolution, {0.0, 0.0, 0.25});

  s.sim = hand_down_reach("crossing", goal_W, goal_W, 1.0, 10.0, hand, o);  // start = goal: hold
  return s;
}

}  // namespace forcefield::control
