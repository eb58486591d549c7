#pragma once
// The two closed-loop scenarios of `forcefield simulate`, as data: the analytic scene (ground
// truth for the clearance and the source of the rendered depth frames), the camera views and
// volume to fuse it into, and the simulation config.
//
//  (a) reach: the hand moves on a straight line to a goal; a vertical cylinder stands so that
//      the hand body's side would cut `overlap_m` into it on the straight path.
//  (b) packing: a scripted operator on a haptic device drives the hand, holding a 4 cm cube,
//      into one of three square openings in the lid of a box (the paper's user study); the
//      operator misjudges where the opening is by `aim_error_W_m`, so the fingers would land on
//      the lid's edge.
//  (c) crossing: the hand holds a pose over the table while a box slides along +y into it (so
//      that the box would cut `crossing_overlap_m` into the hand body), rests, and slides away
//      again. Two fixed cameras (one with `overhead_camera` off) stream depth at `live_rate_hz`
//      during the run; each frame is
//      rendered with the posed arm in view, the arm masked out (the self-filter) and fused with
//      forgetting, so the arm has to move aside while the box is there and may come back only
//      once the volume has forgotten it (docs/dynamic.md).
//
// World W: the table top is z = 0 (solid below), the scene around the origin; the robot base
// stands on the table at (−0.5, 0, 0), axes aligned with W.

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "control/simulation.h"
#include "forcefield/camera.h"
#include "forcefield/volume_config.h"
#include "scene/scene.h"

namespace forcefield::control {

struct Scenario {
  std::string name;  // "reach" | "packing" | "crossing"
  std::string description;
  Scene scene;                                  // analytic, world frame (for a changing world: the scene at t = 0)
  Intrinsics K;                                 // the depth camera (a D435 depth stream at 640×480)
  std::vector<Eigen::Matrix4d> camera_poses_W;  // fused before the run starts
  double min_depth_m = 0.1, max_depth_m = 3.0;
  VolumeConfig volume;
  ForceParams force_params;
  double wrench_f_max_inv_m = 100.0;  // combine_wrench's clamp (1/m)
  SimConfig sim;                      // robot_forces / haptics as asked

  // A world that changes during the run (crossing); empty for the static scenarios.
  std::function<Scene(double t_s)> world_at;  // the analytic scene at simulated time t
  // The fixed cameras streaming depth, each at live_rate_hz (camera id = index); the first also
  // gives the views fused before the run.
  std::vector<Eigen::Matrix4d> live_cameras_T_W_C;
  double live_rate_hz = 30.0;                           // their frame rate
  double forget_rate = 0.0, forget_threshold_mu = 0.5;  // IntegrationParams of every fused frame
  ForgetCame forget_came = ForgetCame::kSeenThrough;    // IntegrationParams::forget_came
  bool robot_blocks_forgetting = false;                 // IntegrationParams::robot_blocks_forgetting
  double robot_hidden_decay_rate = 0.0;                 // IntegrationParams::robot_hidden_decay_rate
  bool self_filter = true;                              // render the posed arm into the live frames and mask it out
  double robot_margin_m = 0.02;                         // the mask's margin around the arm's capsules
  // How far the live camera reports depth (the D435's quoted maximum range is about 10 m); frames
  // are integrated up to max_depth_m only, and a pixel beyond it is forgetting's free-space
  // evidence up to max_depth_m (depth_pyramid.h, mask_invalid_depth). Without it the table beyond
  // 3 m would read as missing and block the evidence around the departed box.
  double live_sensor_range_m = 10.0;
  bool changing() const { return static_cast<bool>(world_at); }
};

struct ScenarioOptions {
  bool forces = true;                // robot 𝓕_ext (and, for packing, the haptic force) on
  int64_t resolution = 128;          // voxels along each axis of the 0.8 m volume
  int frames = 24;                   // depth views to fuse
  double robot_force_gain_Nm = 0.4;  // N per (1/m), see docs/control.md
  double tti_gain_Ns_per_m = 40.0;
  double tti_reference_inv_m = 0.0;  // ‖f‖ of eq. 22 (0: ‖F‖)
  double overlap_m = 0.015;          // (a) how far the straight path cuts into the cylinder
  int opening = 2;                   // (b) which opening, 0 … 2 (along +y)
  Eigen::Vector3d aim_error_W_m = Eigen::Vector3d(0.02, 0.035, 0.0);  // (b) operator's misjudgement
  bool haptics_with_forces = true;                                    // (b) forces on also turns the haptic force on
  double crossing_overlap_m = 0.03;                   // (c) how far the resting box would cut into the hand body
  double forget_rate = 0.5;                           // (c) IntegrationParams::forget_rate of the fused frames
  double forget_threshold_mu = 0.5;                   // (c) IntegrationParams::forget_threshold_mu
  ForgetCame forget_came = ForgetCame::kSeenThrough;  // (c) IntegrationParams::forget_came
  bool self_filter = true;                            // (c) the arm rendered into the live frames and masked out
  double live_rate_hz = 30.0;                         // (c) the live camera's frame rate
  bool robot_blocks_forgetting = false;  // (c) IntegrationParams::robot_blocks_forgetting of the fused frames
  bool overhead_camera = true;           // (c) a second live camera above the table, beside the first
  double robot_hidden_decay_rate = 0.0;  // (c) IntegrationParams::robot_hidden_decay_rate of the fused frames
  double robot_margin_m = 0.02;          // (c) the self-filter's margin around the arm's capsules
};

Scenario reach_scenario(const ScenarioOptions& options);
Scenario packing_scenario(const ScenarioOptions& options);
Scenario crossing_scenario(const ScenarioOptions& options);

/// Scenario (c)'s obstacle: a box standing on the table at x = x_m that slides along +y from
/// y_out_m (outside the 0.8 m volume) to y_in_m between enter_s and arrive_s (minimum jerk),
/// rests until leave_s and slides back out by gone_s. Outside [enter_s, gone_s] it is not in the
/// scene. Throws Error{kInvalidArgument} unless enter_s < arrive_s ≤ leave_s < gone_s.
struct CrossingBox {
  Eigen::Vector3d size_m = Eigen::Vector3d(0.30, 0.10, 0.42);
  double x_m = 0.0;
  double y_out_m = -0.55, y_in_m = -0.12;
  double enter_s = 1.0, arrive_s = 4.0, leave_s = 5.0, gone_s = 7.0;
  std::optional<Box> at(double t_s) const;
};

/// The box with three openings of scenario (b): lid top at z = lid_top_m, openings
/// opening_m × opening_m centred at (0, y_i) with y_i = (i − 1)·pitch_m.
struct PackingBox {
  double lid_top_m = 0.20;
  double lid_thickness_m = 0.02;
  double wall_m = 0.02;
  double opening_m = 0.10;
  double pitch_m = 0.13;
  double half_x_m = 0.12;  // outer half size along x
  double half_y_m = 0.21;  // outer half size along y
  Eigen::Vector3d opening_center_W(int i) const;
  std::vector<Solid> solids() const;
};

}  // namespace forcefield::control
