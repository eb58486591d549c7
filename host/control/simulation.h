#pragma once
// Closed-loop simulation of the Panda under the impedance controller of eq. 19–21, with the
// force pass's wrench as 𝓕_ext and, for teleoperation, the TTI haptic force of eq. 22–23 acting
// on a simulated device held by a scripted operator.
//
// Plant (modelling choice, see docs/control.md): the 7 joints with a constant diagonal inertia
// and viscous friction, M·q̈ = τ − b·q̇, gravity and Coriolis taken as exactly compensated by τ_ff
// (on the real arm the robot adds gravity itself; Coriolis is small at these speeds), hard stops
// at the position limits. The controller sees the real Jacobian, so the task-space behaviour
// (stiffness, the redundancy, J-dependent damping, torque limits) is that of the arm; only the
// transients depend on the inertia chosen.
//
// The force pass and the clearance are callbacks so this library needs no GPU: the caller
// supplies the force field (ForceQuery on a fused TSDF, or the CPU reference) and the analytic
// signed distance of the scene.

#include <functional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "control/control_points.h"
#include "control/haptics.h"
#include "control/impedance.h"
#include "control/panda.h"
#include "forcefield/force.h"

namespace forcefield::control {

/// What the force pass returns for the control points: per-point results and the wrench of
/// eq. 16–18 about the frame R (axes of R, torque about R's origin, 1/m and 1/m·m).
struct FieldSample {
  std::vector<ForceResult> points;
  Wrench wrench_R;
};
/// The force pass: control points in world coordinates and the pose of R in the world.
using ForceFieldFn =
    std::function<FieldSample(std::span<const Eigen::Vector3d> p_cp_W, const Eigen::Isometry3d& T_W_R)>;
/// The analytic signed distance of the scene (metres, world frame): the ground truth.
using DistanceFn = std::function<double(const Eigen::Vector3d& p_W)>;

struct ArmPlantParams {
  JointVector inertia_kgm2;  // diagonal joint-space inertia
  JointVector viscous_Nms_per_rad;
  static ArmPlantParams panda_like();
};

/// The plant above; q is kept within the position limits (hard stops), hits are counted.
class ArmPlant {
 public:
  ArmPlant(const PandaKinematics& robot, const ArmPlantParams& params, const JointVector& q0_rad);
  void step(const JointVector& tau_Nm, double dt_s);
  const JointVector& q_rad() const { return q_; }
  const JointVector& dq_radps() const { return dq_; }
  int position_limit_hits() const { return position_hits_; }

 private:
  const PandaKinematics& robot_;
  ArmPlantParams params_;
  JointVector q_, dq_;
  int position_hits_ = 0;
};

/// A straight-line reach: the desired TCP pose moves from start to goal on a minimum-jerk
/// profile in move_s, then holds. Orientation fixed.
struct ReachTask {
  Eigen::Vector3d start_B_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d goal_B_m = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_B_EE = Eigen::Matrix3d::Identity();
  double move_s = 3.0;
};

/// A scripted operator: moves a hand that holds the haptic device along waypoints (the TCP
/// positions the operator means, robot base frame, mapped into device space) at a nominal speed.
/// The hand is a spring–damper towards the script's current point, its force saturated at
/// hand_force_max_N; the script waits (advances more slowly) while the device lags behind it by
/// more than wait_lag_m (in robot metres), as a person does who feels the device resist.
struct OperatorParams {
  std::vector<Eigen::Vector3d> waypoints_B_m;  // first = where the device starts
  double speed_mps = 0.10;                     // nominal TCP speed along the path
  double hand_stiffness_N_per_m = 300.0;       // in device metres
  double hand_damping_Ns_per_m = 20.0;
  double hand_force_max_N = 10.0;
  double wait_lag_m = 0.02;  // robot metres
};

/// The scripted hand: the current target point on the path and the force it applies.
class ScriptedOperator {
 public:
  explicit ScriptedOperator(const OperatorParams& params);
  /// Advances the script by dt_s given the device's TCP-equivalent position (robot frame) and
  /// returns the hand's target in the robot frame.
  Eigen::Vector3d advance(const Eigen::Vector3d& device_B_m, double dt_s);
  /// The hand force (device axes) towards the target, from the device's state.
  Eigen::Vector3d hand_force_D_N(const DeviceMapping& mapping, const HapticState& device) const;
  double progress_m() const { return s_m_; }
  double path_length_m() const { return length_m_; }
  bool finished() const { return s_m_ >= length_m_; }
  const Eigen::Vector3d& target_B_m() const { return target_B_; }

 private:
  Eigen::Vector3d point_at(double s_m) const;
  OperatorParams params_;
  std::vector<double> cumulative_m_;
  double length_m_ = 0, s_m_ = 0;
  Eigen::Vector3d target_B_ = Eigen::Vector3d::Zero();
};

struct TeleopTask {
  OperatorParams op;
  DeviceMapping mapping;  // device ↔ robot axes, scale and origins (set by the caller)
  SimulatedDeviceParams device;
  TtiParams tti;
  bool haptics = true;                                   // the TTI force is sent to the device
  Eigen::Matrix3d R_B_EE = Eigen::Matrix3d::Identity();  // orientation control off: held fixed
};

struct SimConfig {
  std::string name;
  Eigen::Isometry3d T_W_B = Eigen::Isometry3d::Identity();
  JointVector q_start_rad = panda_ready_q();  // also the nullspace rest posture
  std::vector<ControlPoint> control_points;   // force pass
  std::vector<ControlPoint> probe_points;     // clearance (the control points are added)
  ImpedanceGains gains = ImpedanceGains::diagonal();
  double nullspace_stiffness_Nm_per_rad = 10.0;
  double dt_s = 0.001;           // control and plant step
  double force_period_s = 0.01;  // force pass every this (zero-order hold between)
  double log_period_s = 0.01;
  double duration_s = 6.0;
  bool robot_forces = true;          // 𝓕_ext on the robot (eq. 21)
  double robot_force_gain_Nm = 0.4;  // N per (1/m): 𝓕_ext = gain · wrench
  bool teleoperation = false;        // false: ReachTask; true: TeleopTask
  ReachTask reach;
  TeleopTask teleop;
  Eigen::Vector3d goal_W_m = Eigen::Vector3d::Zero();                  // where the TCP should end
  Eigen::Vector3d goal_tolerance_m = Eigen::Vector3d::Constant(0.01);  // per axis, world
  double penetration_hysteresis_m = 0.001;  // a new penetration needs clearance above this first
  ArmPlantParams plant = ArmPlantParams::panda_like();
};

/// One logged sample (every log_period_s).
struct SimSample {
  double t_s = 0;
  double clearance_m = 0;  // min analytic signed distance over probe + control points
  Eigen::Vector3d tcp_W_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d desired_W_m = Eigen::Vector3d::Zero();
  double wrench_force_inv_m = 0;  // ‖F‖ of eq. 16 (1/m)
  uint32_t n_cp = 0;
  double ext_force_N = 0;    // ‖F_ext‖ applied (0 when robot forces are off)
  double ext_torque_Nm = 0;  // ‖M_ext‖ about the TCP
  double max_abs_tau_Nm = 0;
  int limits_bound = 0;       // (joint, limit) pairs that bound this step
  double haptic_force_N = 0;  // ‖F_Ω‖ commanded (0 without haptics)
  double approach_speed_mps = 0;
  double hand_force_N = 0;
  Eigen::Vector3d device_D_m = Eigen::Vector3d::Zero();
};

struct SimSummary {
  std::string name;
  bool robot_forces = false, haptics = false;
  double min_clearance_m = 0;
  double min_clearance_t_s = 0;
  int penetrations = 0;                // entries into penetration (with hysteresis)
  double max_penetration_depth_m = 0;  // max(0, −clearance)
  double penetration_time_s = 0;
  bool goal_reached = false;
  double final_goal_error_m = 0;  // ‖TCP − goal‖ at the end
  Eigen::Vector3d final_tcp_W_m = Eigen::Vector3d::Zero();
  double peak_ext_force_N = 0, peak_ext_torque_Nm = 0;
  double peak_wrench_force_inv_m = 0;
  JointVector peak_abs_tau_Nm = JointVector::Zero();
  int rate_limit_steps = 0, torque_limit_steps = 0;  // steps in which any joint was limited
  int joint_position_limit_hits = 0, joint_velocity_limit_steps = 0;
  double peak_haptic_force_N = 0;
  int haptic_rate_limited_steps = 0;
  double force_pass_ms_mean = 0;  // wall time of one force-field callback
  int force_queries = 0;
  bool operator_finished = true;  // teleoperation: the script reached its last waypoint
};

struct SimResult {
  SimSummary summary;
  std::vector<SimSample> samples;
};

/// A world that changes while the arm moves: called once per control step, before that step's
/// force pass and clearance, with the simulated time and the arm's joint state. The caller moves
/// its obstacles (what `distance` measures against) and feeds new depth frames into the volume
/// behind `field` here (scenario "crossing", docs/dynamic.md).
using WorldStepFn = std::function<void(double t_s, const JointVector& q_rad)>;

/// Runs one closed-loop simulation. `progress` (optional) is called with the simulated time now
/// and then; `world` (optional) as WorldStepFn says. Throws Error{kInvalidArgument} for an
/// invalid config.
SimResult run_simulation(const SimConfig& config, const ForceFieldFn& field, const DistanceFn& distance,
                         const std::function<void(double t_s)>& progress = {}, const WorldStepFn& world = {});

/// Writes the samples as CSV (header line, one row per sample, SI units in the column names).
void write_samples_csv(const std::string& path, const SimResult& result);

/// Minimum-jerk interpolation 10s³ − 15s⁴ + 6s⁵ of s = t/T ∈ [0, 1] (clamped).
double minimum_jerk(double t_s, double T_s);

}  // namespace forcefield::control
