#pragma once
// Control points (paper §III-C, Fig. 3a): points fixed in a link frame of the arm at which the
// force pass is queried; their world positions follow from q and the base pose T_W_B.
//
// Frames: W = world (the TSDF's frame), B = robot base, X = the link frame a point is fixed in.
// The Franka Hand frame EE has z pointing out of the gripper (the approach direction) and y along
// which the fingers open (see panda.h).

#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "control/panda.h"

namespace forcefield::control {

struct ControlPoint {
  std::string name;
  PandaFrame frame = PandaFrame::kEndEffector;
  Eigen::Vector3d p_X_m = Eigen::Vector3d::Zero();  // position in `frame`, metres
};

/// World positions p_W = T_W_B · T_B_X(q) · p_X of every point.
std::vector<Eigen::Vector3d> control_point_positions_W(const PandaPoses& T_B, const Eigen::Isometry3d& T_W_B,
                                                       std::span<const ControlPoint> points);
std::vector<Eigen::Vector3d> control_point_positions_W(const PandaKinematics& robot, const Eigen::VectorXd& q_rad,
                                                       const Eigen::Isometry3d& T_W_B,
                                                       std::span<const ControlPoint> points);

/// Outline of the Franka Hand in its EE frame (approximate, from the hand's drawings; metres):
/// fingertips end at the TCP (z = 0) at y = ±finger_outer_y, the fingers reach up to the hand
/// body at z = −0.045, the body is ±0.030 (x) × ±0.100 (y) and reaches up to the flange at
/// z = −0.1034.
struct HandGeometry {
  double finger_outer_y_m = 0.03;  // outer face of a finger (fingers holding a 4 cm cube)
  double finger_inner_y_m = 0.02;  // inner face (the pads on the cube)
  double finger_half_x_m = 0.01;   // finger half width along x
  double finger_length_m = 0.045;  // fingertip (z = 0) to the hand body
  double body_half_x_m = 0.030;
  double body_half_y_m = 0.100;
  double body_top_z_m = -0.1034;  // the flange
};

/// Control points around the gripper as in the paper's Fig. 3a: the two fingertips (outer
/// faces), the point between them (the TCP, where a held object sits), the four lower corners of
/// the hand body and the middles of its two long lower edges (9 points).
std::vector<ControlPoint> gripper_control_points(const HandGeometry& hand = {});

/// Points for MEASURING clearance (not for forces): the surfaces of the hand body and of the two
/// fingers, modelled as boxes, sampled on a grid no coarser than spacing_m along every edge
/// (edges and corners included). A convex obstacle can hide between samples by at most about
/// spacing²/(8·radius) (2.5 mm for 2 cm and a 4 cm cylinder), a sharp edge by up to spacing/2.
std::vector<ControlPoint> gripper_probe_points(const HandGeometry& hand = {}, double body_spacing_m = 0.02,
                                               double finger_spacing_m = 0.01);

/// Samples of the surface of the box [lo, hi] (frame `frame`), at most spacing_m apart along
/// each axis, corners included.
std::vector<ControlPoint> box_surface_points(const std::string& name, PandaFrame frame, const Eigen::Vector3d& lo,
                                             const Eigen::Vector3d& hi, double spacing_m);

/// The eight corners of a cube of edge `edge_m` held centred at `center_EE_m` (EE frame).
std::vector<ControlPoint> held_cube_corners(double edge_m, const Eigen::Vector3d& center_EE_m);

}  // namespace forcefield::control
