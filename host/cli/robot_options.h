#pragma once
// The self-filter's options, shared by `fuse` and `serve` (docs/self_filter.md): --robot (the body
// model), --robot-base (its pose in the world) and --robot-margin-m. One declaration, so both mask
// the same body the same way.
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Geometry>

#include "control/robot_body.h"

namespace forcefield::cli {

// --robot-margin-m's default: about 3 σ of the D435's depth noise at 1 m plus the body model's
// slack (docs/self_filter.md measured 3 cm ≈ 2σ leaving 105 arm voxels, 6 cm ≈ 4σ 2).
inline constexpr double kDefaultRobotMargin_m = 0.04;

/// What the robot options set. Value type of one command line: owned and read by the thread that
/// parses it.
struct RobotOptionValues {
  std::optional<std::string> robot;         // 'panda' or a robot body JSON file
  std::optional<std::vector<double>> base;  // TX,TY,TZ,QX,QY,QZ,QW
  double margin_m = kDefaultRobotMargin_m;
  bool blocks_forgetting = false;  // IntegrationParams::robot_blocks_forgetting
  double hidden_decay_rate = 0.0;  // IntegrationParams::robot_hidden_decay_rate
  CLI::Option* margin_option = nullptr;
  CLI::Option* blocks_forgetting_option = nullptr;
  CLI::Option* hidden_decay_option = nullptr;
};

/// Adds --robot, --robot-base, --robot-margin-m, --robot-blocks-forgetting, --robot-hidden-decay;
/// `joints_from` ends --robot's help (where each frame's joint state comes from).
void add_robot_options(CLI::App& app, RobotOptionValues& values, const std::string& joints_from);
/// Warns about --robot-base / --robot-margin-m / --robot-blocks-forgetting / --robot-hidden-decay
/// given without --robot.
void warn_unused_robot_options(const CLI::App& app, const RobotOptionValues& values);
/// The body model of --robot (Error{kDataset} naming the file or link for a bad JSON).
control::RobotBody robot_body_from(const RobotOptionValues& values);
/// T_W_B of --robot-base (identity when not given; Error{kInvalidArgument} naming the option).
Eigen::Isometry3d robot_base_from(const RobotOptionValues& values);

}  // namespace forcefield::cli
