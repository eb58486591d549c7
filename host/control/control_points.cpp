// Control points on the arm and the hand (see control_points.h).
#include "control/control_points.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "forcefield/error.h"

namespace forcefield::control {

std::vector<Eigen::Vector3d> control_point_positions_W(const PandaPoses& T_B, const Eigen::Isometry3d& T_W_B,
                                                       std::span<const ControlPoint> points) {
  std::vector<Eigen::Vector3d> p_W;
  p_W.reserve(points.size());
  for (const ControlPoint& cp : points) {
    const int f = static_cast<int>(cp.frame);
    if (f < 0 || f >= kPandaFrameCount) {
      throw Error(ErrorCode::kInvalidArgument, "control point '" + cp.name + "': unknown frame");
    }
    p_W.push_back(T_W_B * (T_B[static_cast<size_t>(f)] * cp.p_X_m));
  }
  return p_W;
}

std::vector<Eigen::Vector3d> control_point_positions_W(const PandaKinematics& robot, const Eigen::VectorXd& q_rad,
                                                       const Eigen::Isometry3d& T_W_B,
                                                       std::span<const ControlPoint> points) {
  if (q_rad.size() != kPandaJoints) {
    throw Error(ErrorCode::kInvalidArgument, "control_point_positions_W: q must have 7 entries");
  }
  return control_point_positions_W(robot.forward_kinematics(JointVector(q_rad)), T_W_B, points);
}

std::vector<ControlPoint> gripper_control_points(const HandGeometry& h) {
  const double body_z = -h.finger_length_m;
  const double bx = h.body_half_x_m, by = h.body_half_y_m;
  return {
      {"fingertip_left", PandaFrame::kEndEffector, {0, h.finger_outer_y_m, 0}},
      {"fingertip_right", PandaFrame::kEndEffector, {0, -h.finger_outer_y_m, 0}},
      {"tcp", PandaFrame::kEndEffector, {0, 0, 0}},
      {"hand_corner_front_left", PandaFrame::kEndEffector, {bx, by, body_z}},
      {"hand_corner_front_right", PandaFrame::kEndEffector, {bx, -by, body_z}},
      {"hand_corner_back_left", PandaFrame::kEndEffector, {-bx, by, body_z}},
      {"hand_corner_back_right", PandaFrame::kEndEffector, {-bx, -by, body_z}},
      {"hand_edge_front", PandaFrame::kEndEffector, {bx, 0, body_z}},
      {"hand_edge_back", PandaFrame::kEndEffector, {-bx, 0, body_z}},
  };
}

std::vector<ControlPoint> box_surface_points(const std::string& name, PandaFrame frame, const Eigen::Vector3d& lo,
                                             const Eigen::Vector3d& hi, double spacing_m) {
  if (!(spacing_m > 0) || !lo.allFinite() || !hi.allFinite() || (hi.array() < lo.array()).any()) {
    throw Error(ErrorCode::kInvalidArgument, "box_surface_points: need lo <= hi and spacing > 0");
  }
  std::array<int, 3> n{};
  for (int a = 0; a < 3; ++a)
    n[static_cast<size_t>(a)] = std::max(1, int(std::ceil((hi[a] - lo[a]) / spacing_m - 1e-9)));
  std::vector<ControlPoint> out;
  for (int i = 0; i <= n[0]; ++i)
    for (int j = 0; j <= n[1]; ++j)
      for (int k = 0; k <= n[2]; ++k) {
        const bool surface = i == 0 || i == n[0] || j == 0 || j == n[1] || k == 0 || k == n[2];
        if (!surface) continue;
        const Eigen::Vector3d t(double(i) / n[0], double(j) / n[1], double(k) / n[2]);
        out.push_back({name, frame, lo + t.cwiseProduct(hi - lo)});
      }
  return out;
}

std::vector<ControlPoint> gripper_probe_points(const HandGeometry& h, double body_spacing_m, double finger_spacing_m) {
  const double body_z = -h.finger_length_m;
  std::vector<ControlPoint> out =
      box_surface_points("hand_body", PandaFrame::kEndEffector, {-h.body_half_x_m, -h.body_half_y_m, h.body_top_z_m},
                         {h.body_half_x_m, h.body_half_y_m, body_z}, body_spacing_m);
  const double inner_y = h.finger_inner_y_m;
  for (const double sy : {1.0, -1.0}) {
    const Eigen::Vector3d a(-h.finger_half_x_m, sy * inner_y, body_z),
        b(h.finger_half_x_m, sy * h.finger_outer_y_m, 0.0);
    const auto f =
        box_surface_points("finger", PandaFrame::kEndEffector, a.cwiseMin(b), a.cwiseMax(b), finger_spacing_m);
    out.insert(out.end(), f.begin(), f.end());
  }
  return out;
}

std::vector<ControlPoint> held_cube_corners(double edge_m, const Eigen::Vector3d& center_EE_m) {
  if (!(edge_m > 0) || !center_EE_m.allFinite()) {
    throw Error(ErrorCode::kInvalidArgument, "held_cube_corners: edge must be > 0, centre finite");
  }
  std::vector<ControlPoint> out;
  const double h = 0.5 * edge_m;
  for (const double x : {-h, h})
    for (const double y : {-h, h})
      for (const double z : {-h, h})
        out.push_back({"cube_corner", PandaFrame::kEndEffector, center_EE_m + Eigen::Vector3d(x, y, z)});
  return out;
}

}  // namespace forcefield::control
