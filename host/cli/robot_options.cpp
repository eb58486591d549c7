#include "cli/robot_options.h"

#include "cli/option_types.h"
#include "forcefield/camera.h"
#include "forcefield/error.h"

namespace forcefield::cli {

void add_robot_options(CLI::App& app, RobotOptionValues& values, const std::string& joints_from) {
  add_text(app, "--robot", values.robot, "BODY",
           "filter the robot's own body out of the depth: 'panda' (the default Panda model) or a robot body JSON\n"
           "file; " +
               joints_from);
  add_real_list(app, "--robot-base", values.base, 7, RealRange::finite(), "TX,TY,TZ,QX,QY,QZ,QW",
                "with --robot: the robot base pose in the world (groundtruth) frame, metres and a unit quaternion\n"
                "(default: the identity)");
  values.margin_option =
      add_real(app, "--robot-margin-m", values.margin_m, RealRange::non_negative(), "METRES",
               "with --robot: pixels within this distance of the body are masked too (cover the depth noise and the\n"
               "model's error; docs/self_filter.md)");
  values.blocks_forgetting_option = add_flag(
      app, "--robot-blocks-forgetting", values.blocks_forgetting,
      "with --robot and forgetting: read a masked pixel as free only up to the robot, so that nothing the robot\n"
      "hides is forgotten (default: free to the range, so that the robot cannot keep a ghost beside it alive;\n"
      "docs/dynamic.md)");
  values.hidden_decay_option = add_real(
      app, "--robot-hidden-decay", values.hidden_decay_rate, RealRange{0.0, 1.0, false, true}, "LAMBDA_H",
      "with --robot: a voxel behind the masked robot that holds a surface loses this fraction of its weight\n"
      "per frame, until it is unobserved (0: off; a real obstacle the robot hides from every camera fades too;\n"
      "docs/merging.md, \"What the robot hides\")");
}

void warn_unused_robot_options(const CLI::App& app, const RobotOptionValues& values) {
  if (values.robot) return;
  if (values.base) warn_ignored(app, "--robot-base", "does nothing without --robot");
  if (given(values.margin_option)) warn_ignored(app, "--robot-margin-m", "does nothing without --robot");
  if (values.blocks_forgetting) warn_ignored(app, "--robot-blocks-forgetting", "does nothing without --robot");
  if (given(values.hidden_decay_option)) warn_ignored(app, "--robot-hidden-decay", "does nothing without --robot");
}

control::RobotBody robot_body_from(const RobotOptionValues& values) {
  return *values.robot == "panda" ? control::default_panda_body() : control::load_robot_body(*values.robot);
}

Eigen::Isometry3d robot_base_from(const RobotOptionValues& values) {
  if (!values.base) return Eigen::Isometry3d::Identity();
  const std::vector<double>& b = *values.base;
  try {
    return Eigen::Isometry3d(pose_from_tum(Eigen::Vector3d(b[0], b[1], b[2]), b[3], b[4], b[5], b[6]));
  } catch (const Error& e) {
    throw Error(ErrorCode::kInvalidArgument, std::string("--robot-base: ") + e.what());
  }
}

}  // namespace forcefield::cli
