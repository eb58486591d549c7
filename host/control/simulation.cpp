// Closed-loop simulation of the impedance-controlled Panda with force-pass wrenches and TTI
// haptics (see simulation.h).
#include "control/simulation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>

#include "forcefield/error.h"

namespace forcefield::control {

namespace {

void require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, message);
}

double wall_ms() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void validate(const SimConfig& c) {
  require(std::isfinite(c.dt_s) && c.dt_s > 0, "SimConfig.dt_s: must be > 0");
  require(std::isfinite(c.force_period_s) && c.force_period_s >= c.dt_s, "SimConfig.force_period_s: must be >= dt_s");
  require(std::isfinite(c.log_period_s) && c.log_period_s >= c.dt_s, "SimConfig.log_period_s: must be >= dt_s");
  require(std::isfinite(c.duration_s) && c.duration_s > 0, "SimConfig.duration_s: must be > 0");
  require(!c.control_points.empty(), "SimConfig.control_points: at least one is needed");
  require(c.control_points.size() <= kMaxControlPoints, "SimConfig.control_points: too many");
  require(std::isfinite(c.robot_force_gain_Nm) && c.robot_force_gain_Nm >= 0,
          "SimConfig.robot_force_gain_Nm: must be >= 0");
  require(c.q_start_rad.allFinite(), "SimConfig.q_start_rad: must be finite");
  require(c.goal_tolerance_m.allFinite() && (c.goal_tolerance_m.array() > 0).all(),
          "SimConfig.goal_tolerance_m: must be > 0");
  if (c.teleoperation) {
    require(c.teleop.op.waypoints_B_m.size() >= 2, "SimConfig.teleop.op.waypoints_B_m: at least two waypoints");
    validate(c.teleop.mapping);
    validate(c.teleop.tti);
  } else {
    require(std::isfinite(c.reach.move_s) && c.reach.move_s > 0, "SimConfig.reach.move_s: must be > 0");
  }
}

}  // namespace

double minimum_jerk(double t_s, double T_s) {
  const double s = std::clamp(t_s / T_s, 0.0, 1.0);
  return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
}

ArmPlantParams ArmPlantParams::panda_like() {
  // Joint-side inertias (link plus reflected motor rotor) of the order of the Panda's: the
  // shoulder joints carry the whole arm, the wrist little. kg·m² and N·m·s/rad.
  ArmPlantParams p;
  p.inertia_kgm2 << 0.80, 0.80, 0.50, 0.50, 0.15, 0.15, 0.05;
  p.viscous_Nms_per_rad << 0.5, 0.5, 0.5, 0.5, 0.1, 0.1, 0.05;
  return p;
}

ArmPlant::ArmPlant(const PandaKinematics& robot, const ArmPlantParams& params, const JointVector& q0_rad)
    : robot_(robot), params_(params), q_(q0_rad), dq_(JointVector::Zero()) {
  require((params.inertia_kgm2.array() > 0).all() && params.inertia_kgm2.allFinite(),
          "ArmPlantParams.inertia_kgm2: must be > 0");
  require((params.viscous_Nms_per_rad.array() >= 0).all(), "ArmPlantParams.viscous_Nms_per_rad: must be >= 0");
  require(q0_rad.allFinite(), "ArmPlant: q0 must be finite");
}

void ArmPlant::step(const JointVector& tau_Nm, double dt_s) {
  const JointVector ddq = (tau_Nm - params_.viscous_Nms_per_rad.cwiseProduct(dq_)).cwiseQuotient(params_.inertia_kgm2);
  dq_ += dt_s * ddq;  // semi-implicit Euler: velocity first, then position with the new velocity
  q_ += dt_s * dq_;
  const JointLimits& lim = robot_.limits();
  for (int i = 0; i < kPandaJoints; ++i) {
    if (q_[i] < lim.q_min_rad[i] || q_[i] > lim.q_max_rad[i]) {
      q_[i] = std::clamp(q_[i], lim.q_min_rad[i], lim.q_max_rad[i]);
      dq_[i] = 0.0;  // a hard stop
      ++position_hits_;
    }
  }
}

ScriptedOperator::ScriptedOperator(const OperatorParams& params) : params_(params) {
  require(params.waypoints_B_m.size() >= 2, "OperatorParams.waypoints_B_m: at least two");
  require(params.speed_mps > 0 && params.hand_stiffness_N_per_m >= 0 && params.hand_damping_Ns_per_m >= 0 &&
              params.hand_force_max_N > 0 && params.wait_lag_m > 0,
          "OperatorParams: speed, force limit and wait lag must be > 0, gains >= 0");
  cumulative_m_.push_back(0.0);
  for (size_t i = 1; i < params.waypoints_B_m.size(); ++i) {
    cumulative_m_.push_back(cumulative_m_.back() + (params.waypoints_B_m[i] - params.waypoints_B_m[i - 1]).norm());
  }
  length_m_ = cumulative_m_.back();
  target_B_ = params.waypoints_B_m.front();
}

Eigen::Vector3d ScriptedOperator::point_at(double s_m) const {
  const auto& w = params_.waypoints_B_m;
  if (s_m <= 0) return w.front();
  for (size_t i = 1; i < w.size(); ++i) {
    if (s_m <= cumulative_m_[i]) {
      const double seg = cumulative_m_[i] - cumulative_m_[i - 1];
      const double a = seg > 0 ? (s_m - cumulative_m_[i - 1]) / seg : 1.0;
      return w[i - 1] + a * (w[i] - w[i - 1]);
    }
  }
  return w.back();
}

Eigen::Vector3d ScriptedOperator::advance(const Eigen::Vector3d& device_B_m, double dt_s) {
  // Full speed while the device keeps up (lag ≤ wait_lag), stopping linearly at twice that.
  const double lag = (target_B_ - device_B_m).norm();
  const double rate = std::clamp((2.0 * params_.wait_lag_m - lag) / params_.wait_lag_m, 0.0, 1.0);
  s_m_ = std::min(length_m_, s_m_ + rate * params_.speed_mps * dt_s);
  target_B_ = point_at(s_m_);
  return target_B_;
}

Eigen::Vector3d ScriptedOperator::hand_force_D_N(const DeviceMapping& mapping, const HapticState& device) const {
  const Eigen::Vector3d target_D = mapping.position_D(target_B_);
  Eigen::Vector3d f =
      params_.hand_stiffness_N_per_m * (target_D - device.p_D_m) - params_.hand_damping_Ns_per_m * device.v_D_mps;
  const double n = f.norm();
  if (n > params_.hand_force_max_N) f *= params_.hand_force_max_N / n;
  return f;
}

SimResult run_simulation(const SimConfig& c, const ForceFieldFn& field, const DistanceFn& distance,
                         const std::function<void(double t_s)>& progress, const WorldStepFn& world) {
  validate(c);
  require(static_cast<bool>(field) || !c.robot_forces, "run_simulation: robot forces need a force field");
  require(static_cast<bool>(distance), "run_simulation: a distance function is needed");
  const bool haptics = c.teleoperation && c.teleop.haptics;
  require(static_cast<bool>(field) || !haptics, "run_simulation: haptics need a force field");

  const PandaKinematics robot;
  ImpedanceController controller(robot, c.gains, c.dt_s);
  ArmPlant plant(robot, c.plant, c.q_start_rad);
  std::vector<ControlPoint> probes = c.control_points;
  probes.insert(probes.end(), c.probe_points.begin(), c.probe_points.end());

  // Operator side (teleoperation only).
  ScriptedOperator op(c.teleoperation ? c.teleop.op
                                      : OperatorParams{{Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX()}});
  HapticState device0;
  if (c.teleoperation) device0.p_D_m = c.teleop.mapping.position_D(c.teleop.op.waypoints_B_m.front());
  SimulatedHapticDevice device(c.teleop.device, device0);
  TtiHaptics tti(c.teleoperation ? c.teleop.tti : TtiParams{});

  SimResult result;
  SimSummary& s = result.summary;
  s.name = c.name;
  s.robot_forces = c.robot_forces;
  s.haptics = haptics;
  s.min_clearance_m = std::numeric_limits<double>::infinity();

  const auto steps = static_cast<long long>(std::llround(c.duration_s / c.dt_s));
  const auto force_every = std::max<long long>(1, std::llround(c.force_period_s / c.dt_s));
  const auto log_every = std::max<long long>(1, std::llround(c.log_period_s / c.dt_s));
  const double k_null = c.nullspace_stiffness_Nm_per_rad;
  const double d_null = 2.0 * std::sqrt(std::max(k_null, 0.0));

  FieldSample sample;
  Vector6d wrench_ext_B = Vector6d::Zero();
  Eigen::Vector3d F_B_inv_m = Eigen::Vector3d::Zero();  // the wrench's force in base axes (1/m)
  bool in_contact = false, armed = true;
  double force_ms_total = 0;
  TtiResult haptic;
  double hand_force_N = 0;

  for (long long n = 0; n <= steps; ++n) {
    const double t = double(n) * c.dt_s;
    const JointVector q = plant.q_rad(), dq = plant.dq_radps();
    const PandaPoses T_B = robot.forward_kinematics(q);
    const Eigen::Isometry3d& T_B_EE = T_B[static_cast<size_t>(PandaFrame::kEndEffector)];
    if (world) world(t, q);

    // Desired pose.
    Eigen::Isometry3d T_B_EEd = Eigen::Isometry3d::Identity();
    if (c.teleoperation) {
      T_B_EEd.linear() = c.teleop.R_B_EE;
      T_B_EEd.translation() = c.teleop.mapping.position_B(device.state().p_D_m);
    } else {
      T_B_EEd.linear() = c.reach.R_B_EE;
      T_B_EEd.translation() =
          c.reach.start_B_m + minimum_jerk(t, c.reach.move_s) * (c.reach.goal_B_m - c.reach.start_B_m);
    }

    // Force pass (zero-order hold between queries), wrench about the TCP frame R = EE.
    if (field && (c.robot_forces || haptics) && n % force_every == 0) {
      const std::vector<Eigen::Vector3d> p_cp_W = control_point_positions_W(T_B, c.T_W_B, c.control_points);
      const double t0 = wall_ms();
      sample = field(p_cp_W, c.T_W_B * T_B_EE);
      force_ms_total += wall_ms() - t0;
      ++s.force_queries;
      F_B_inv_m = T_B_EE.linear() * sample.wrench_R.force_R;
      wrench_ext_B = c.robot_forces
                         ? external_wrench_B(sample.wrench_R, T_B_EE, T_B_EE.translation(), c.robot_force_gain_Nm)
                         : Vector6d::Zero();
    }

    // Controller (eq. 19–21) and plant.
    ControllerInput in;
    in.q_rad = q;
    in.dq_radps = dq;
    in.T_B_EE_desired = T_B_EEd;
    in.wrench_ext_B = wrench_ext_B;
    in.tau_nullspace_Nm =
        nullspace_torque(robot.jacobian(T_B, PandaFrame::kEndEffector), q, dq, c.q_start_rad, k_null, d_null);
    const ControllerOutput out = controller.step(in);
    plant.step(out.tau_Nm, c.dt_s);

    // Operator side: TTI force on the device, the scripted hand, the device's dynamics.
    if (c.teleoperation) {
      const HapticState st = device.state();
      if (haptics) {
        haptic = tti.step(c.teleop.mapping.velocity_B(st.v_D_mps), F_B_inv_m, c.dt_s);
        device.set_force(c.teleop.mapping.force_D(haptic.force_R_N));
        if (haptic.rate_limited) ++s.haptic_rate_limited_steps;
        s.peak_haptic_force_N = std::max(s.peak_haptic_force_N, haptic.force_R_N.norm());
      } else {
        device.set_force(Eigen::Vector3d::Zero());
      }
      op.advance(c.teleop.mapping.position_B(st.p_D_m), c.dt_s);
      const Eigen::Vector3d f_hand = op.hand_force_D_N(c.teleop.mapping, st);
      hand_force_N = f_hand.norm();
      device.step(f_hand, c.dt_s);
    }

    // Ground truth: clearance of the gripper to the analytic scene.
    const std::vector<Eigen::Vector3d> p_probe_W = control_point_positions_W(T_B, c.T_W_B, probes);
    double clearance = std::numeric_limits<double>::infinity();
    for (const auto& p : p_probe_W) clearance = std::min(clearance, distance(p));
    if (clearance < s.min_clearance_m) {
      s.min_clearance_m = clearance;
      s.min_clearance_t_s = t;
    }
    if (clearance < 0) {
      s.penetration_time_s += c.dt_s;
      s.max_penetration_depth_m = std::max(s.max_penetration_depth_m, -clearance);
      if (!in_contact && armed) {
        ++s.penetrations;
        armed = false;
      }
      in_contact = true;
    } else {
      in_contact = false;
      if (clearance > c.penetration_hysteresis_m) armed = true;
    }

    // Peaks and limits.
    const Eigen::Vector3d F_ext = wrench_ext_B.head<3>(), M_ext = wrench_ext_B.tail<3>();
    s.peak_ext_force_N = std::max(s.peak_ext_force_N, F_ext.norm());
    s.peak_ext_torque_Nm = std::max(s.peak_ext_torque_Nm, M_ext.norm());
    s.peak_wrench_force_inv_m = std::max(s.peak_wrench_force_inv_m, F_B_inv_m.norm());
    s.peak_abs_tau_Nm = s.peak_abs_tau_Nm.cwiseMax(out.tau_Nm.cwiseAbs());
    bool rate = false, torque = false;
    for (size_t i = 0; i < static_cast<size_t>(kPandaJoints); ++i) {
      rate = rate || out.limits.rate_limited[i];
      torque = torque || out.limits.torque_limited[i];
    }
    s.rate_limit_steps += int(rate);
    s.torque_limit_steps += int(torque);
    const JointLimitReport jl = check_joint_limits(robot.limits(), plant.q_rad(), plant.dq_radps());
    bool vel = false;
    for (bool v : jl.velocity) vel = vel || v;
    s.joint_velocity_limit_steps += int(vel);

    if (n % log_every == 0) {
      SimSample row;
      row.t_s = t;
      row.clearance_m = clearance;
      row.tcp_W_m = c.T_W_B * T_B_EE.translation();
      row.desired_W_m = c.T_W_B * T_B_EEd.translation();
      row.wrench_force_inv_m = F_B_inv_m.norm();
      row.n_cp = sample.wrench_R.n_cp;
      row.ext_force_N = F_ext.norm();
      row.ext_torque_Nm = M_ext.norm();
      row.max_abs_tau_Nm = out.tau_Nm.cwiseAbs().maxCoeff();
      row.limits_bound = out.limits.count();
      row.haptic_force_N = haptics ? haptic.force_R_N.norm() : 0.0;
      row.approach_speed_mps = haptics ? haptic.approach_speed_mps : 0.0;
      row.hand_force_N = hand_force_N;
      row.device_D_m = device.state().p_D_m;
      result.samples.push_back(row);
      if (progress) progress(t);
    }
  }

  const Eigen::Vector3d tcp_W = c.T_W_B * robot.pose(plant.q_rad(), PandaFrame::kEndEffector).translation();
  s.final_tcp_W_m = tcp_W;
  s.final_goal_error_m = (tcp_W - c.goal_W_m).norm();
  s.goal_reached = ((tcp_W - c.goal_W_m).cwiseAbs().array() <= c.goal_tolerance_m.array()).all();
  s.joint_position_limit_hits = plant.position_limit_hits();
  s.force_pass_ms_mean = s.force_queries > 0 ? force_ms_total / s.force_queries : 0.0;
  s.operator_finished = !c.teleoperation || op.finished();
  return result;
}

void write_samples_csv(const std::string& path, const SimResult& result) {
  const std::filesystem::path p(path);
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path());
  std::ofstream f(path);
  if (!f) throw Error(ErrorCode::kIo, "cannot write " + path);
  f << "t_s,clearance_m,tcp_x_m,tcp_y_m,tcp_z_m,desired_x_m,desired_y_m,desired_z_m,wrench_force_inv_m,n_cp,"
       "ext_force_N,ext_torque_Nm,max_abs_tau_Nm,limits_bound,haptic_force_N,approach_speed_mps,hand_force_N,"
       "device_x_m,device_y_m,device_z_m\n";
  char line[512];
  for (const SimSample& r : result.samples) {
    std::snprintf(line, sizeof line,
                  "%.4f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%u,%.6f,%.6f,%.6f,%d,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f\n",
                  r.t_s, r.clearance_m, r.tcp_W_m.x(), r.tcp_W_m.y(), r.tcp_W_m.z(), r.desired_W_m.x(),
                  r.desired_W_m.y(), r.desired_W_m.z(), r.wrench_force_inv_m, r.n_cp, r.ext_force_N, r.ext_torque_Nm,
                  r.max_abs_tau_Nm, r.limits_bound, r.haptic_force_N, r.approach_speed_mps, r.hand_force_N,
                  r.device_D_m.x(), r.device_D_m.y(), r.device_D_m.z());
    f << line;
  }
  f.close();  // the last buffer is written here: a full disk must not go unnoticed
  if (!f) throw Error(ErrorCode::kIo, "error writing " + path);
}

}  // namespace forcefield::control
