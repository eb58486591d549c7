// Time-to-impact haptic force (eq. 22–23) and the simulated haptic device (see haptics.h).
#include "control/haptics.h"

#include <algorithm>
#include <cmath>

#include <Eigen/LU>

#include "forcefield/error.h"

namespace forcefield::control {

namespace {

void require(bool ok, const char* message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, message);
}

// Φ of eq. 23 on a vector: limits the magnitude, keeps the direction.
Eigen::Vector3d clamp_magnitude(const Eigen::Vector3d& x, double limit, ForceClamp shape, bool& clamped) {
  const double n = x.norm();
  clamped = n > limit;
  if (n == 0.0) return x;
  const double m = shape == ForceClamp::kHard ? std::min(n, limit) : limit * std::tanh(n / limit);
  return x * (m / n);
}

}  // namespace

void validate(const TtiParams& p) {
  require(std::isfinite(p.gain_Ns_per_m) && p.gain_Ns_per_m >= 0, "TtiParams.gain_Ns_per_m: must be finite and >= 0");
  require(std::isfinite(p.force_limit_N) && p.force_limit_N > 0, "TtiParams.force_limit_N: must be finite and > 0");
  require(std::isfinite(p.rate_limit_N_per_s) && p.rate_limit_N_per_s > 0,
          "TtiParams.rate_limit_N_per_s: must be finite and > 0");
  require(std::isfinite(p.reference_force_inv_m) && p.reference_force_inv_m >= 0,
          "TtiParams.reference_force_inv_m: must be finite and >= 0");
  require(p.clamp == ForceClamp::kHard || p.clamp == ForceClamp::kTanh, "TtiParams.clamp: unknown shape");
}

TtiResult tti_force(const Eigen::Vector3d& v_R_mps, const Eigen::Vector3d& F_R_inv_m, const TtiParams& params) {
  validate(params);
  require(v_R_mps.allFinite() && F_R_inv_m.allFinite(), "tti_force: v and F must be finite");
  TtiResult r;
  const double F_norm = F_R_inv_m.norm();
  const double v_norm = v_R_mps.norm();
  if (F_norm == 0.0 || v_norm == 0.0) return r;
  const double v_dot_F = v_R_mps.dot(F_R_inv_m);  // (m/s)(1/m) = −1/TTI while approaching
  r.approach_speed_mps = std::max(-v_dot_F / F_norm, 0.0);
  const double f_norm = params.reference_force_inv_m > 0 ? params.reference_force_inv_m : F_norm;
  r.v_d_mps = std::min(v_dot_F, 0.0) / f_norm;  // eq. 22
  const Eigen::Vector3d unclamped = params.gain_Ns_per_m * r.v_d_mps * (v_R_mps / v_norm);
  r.force_R_N = clamp_magnitude(unclamped, params.force_limit_N, params.clamp, r.clamped);  // eq. 23
  return r;
}

TtiHaptics::TtiHaptics(const TtiParams& params) : params_(params) { validate(params_); }

TtiResult TtiHaptics::step(const Eigen::Vector3d& v_R_mps, const Eigen::Vector3d& F_R_inv_m, double dt_s) {
  require(std::isfinite(dt_s) && dt_s > 0, "TtiHaptics::step: dt must be finite and > 0");
  TtiResult r = tti_force(v_R_mps, F_R_inv_m, params_);
  const Eigen::Vector3d delta = r.force_R_N - last_R_N_;
  const double max_step = params_.rate_limit_N_per_s * dt_s;
  if (delta.norm() > max_step) {
    r.force_R_N = last_R_N_ + delta * (max_step / delta.norm());
    r.rate_limited = true;
  }
  last_R_N_ = r.force_R_N;
  return r;
}

void validate(const DeviceMapping& m) {
  const Eigen::Matrix3d& R = m.R_B_D;
  require(R.allFinite() && (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-6 &&
              std::abs(R.determinant() - 1.0) < 1e-6,
          "DeviceMapping.R_B_D: must be a rotation");
  require(std::isfinite(m.scale) && m.scale > 0, "DeviceMapping.scale: must be finite and > 0");
  require(m.p_B_origin_m.allFinite() && m.p_D_origin_m.allFinite(), "DeviceMapping: origins must be finite");
}

Eigen::Vector3d DeviceMapping::position_B(const Eigen::Vector3d& p_D_m) const {
  return p_B_origin_m + scale * (R_B_D * (p_D_m - p_D_origin_m));
}
Eigen::Vector3d DeviceMapping::velocity_B(const Eigen::Vector3d& v_D_mps) const { return scale * (R_B_D * v_D_mps); }
Eigen::Vector3d DeviceMapping::position_D(const Eigen::Vector3d& p_B_m) const {
  return p_D_origin_m + R_B_D.transpose() * (p_B_m - p_B_origin_m) / scale;
}
Eigen::Vector3d DeviceMapping::force_D(const Eigen::Vector3d& f_B_N) const { return R_B_D.transpose() * f_B_N; }

SimulatedHapticDevice::SimulatedHapticDevice(const SimulatedDeviceParams& params, const HapticState& initial)
    : params_(params), state_(initial) {
  require(params.mass_kg > 0 && std::isfinite(params.mass_kg), "SimulatedDeviceParams.mass_kg: must be > 0");
  require(params.damping_Ns_per_m >= 0, "SimulatedDeviceParams.damping_Ns_per_m: must be >= 0");
  require(params.force_limit_N > 0, "SimulatedDeviceParams.force_limit_N: must be > 0");
  require(params.workspace_radius_m > 0 && params.workspace_half_height_m > 0,
          "SimulatedDeviceParams: workspace must be > 0");
}

void SimulatedHapticDevice::set_force(const Eigen::Vector3d& f_D_N) {
  require(f_D_N.allFinite(), "SimulatedHapticDevice::set_force: force must be finite");
  const double n = f_D_N.norm();
  force_D_N_ = n > params_.force_limit_N ? Eigen::Vector3d(f_D_N * (params_.force_limit_N / n)) : f_D_N;
}

void SimulatedHapticDevice::step(const Eigen::Vector3d& hand_force_D_N, double dt_s) {
  require(std::isfinite(dt_s) && dt_s > 0, "SimulatedHapticDevice::step: dt must be > 0");
  Eigen::Vector3d f = hand_force_D_N + force_D_N_ - params_.damping_Ns_per_m * state_.v_D_mps;
  // Workspace walls: a cylinder about the device's z axis.
  const Eigen::Vector3d& p = state_.p_D_m;
  const double r = p.head<2>().norm();
  if (r > params_.workspace_radius_m) {
    f.head<2>() -= params_.wall_stiffness_N_per_m * (r - params_.workspace_radius_m) * p.head<2>() / r;
  }
  if (std::abs(p.z()) > params_.workspace_half_height_m) {
    f.z() -=
        params_.wall_stiffness_N_per_m * (std::abs(p.z()) - params_.workspace_half_height_m) * (p.z() > 0 ? 1.0 : -1.0);
  }
  state_.v_D_mps += dt_s * f / params_.mass_kg;
  state_.p_D_m += dt_s * state_.v_D_mps;
}

}  // namespace forcefield::control
