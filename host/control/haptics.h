#pragma once
// Operator side (paper §IV-B): the time-to-impact (TTI) haptic force of eq. 22–23 and a
// haptic-device interface with a simulated device.
//
//   v_d = min(v·F, 0) / ‖f‖              (22)
//   F_Ω = Φ(k_Ω · v_d · v̂)               (23)
//
// v = the device velocity in robot axes (m/s), F = the force-pass vector (1/m, pointing away from
// the obstacle, so v·F < 0 while approaching). v·F = −v_n/d where v_n is the approach speed along
// F̂ and d the distance: the numerator is minus the INVERSE time to impact (1/s).
//
// ‖f‖ is not defined in the paper. TtiParams::reference_force_inv_m chooses it:
//  * 0 (default): ‖f‖ = ‖F‖. v_d = −(approach speed along F̂) in m/s and F_Ω = Φ(−k_Ω·v_n·v̂):
//    a brake against the motion, proportional to the approach speed, the same at any distance
//    inside the force pass's reach (where F ≠ 0). k_Ω in N·s/m.
//  * f_ref > 0: ‖f‖ = f_ref, a constant (1/m). v_d = −v_n·‖F‖/f_ref ≈ −v_n/(d·f_ref) =
//    −(1/TTI)/f_ref: the brake grows as the time to impact shrinks; at d = 1/f_ref it equals
//    the first reading. k_Ω in N·s/m still.
// Φ limits |F_Ω| to the device's force limit (12 N, the omega.7's continuous force) with the
// shape of ForceClamp (tanh by default: smooth, never above the limit), and TtiHaptics limits the
// rate of change of the commanded force. v̂ = 0 when v = 0; the force is 0 when moving away
// (v·F ≥ 0) or when F = 0.

#include <string>

#include <Eigen/Core>

#include "forcefield/force.h"

namespace forcefield::control {

struct TtiParams {
  double gain_Ns_per_m = 40.0;           // k_Ω
  double force_limit_N = 12.0;           // Φ's limit: the omega.7's continuous force
  ForceClamp clamp = ForceClamp::kTanh;  // Φ's shape: kHard = min(|x|, L), kTanh = L·tanh(|x|/L)
  double rate_limit_N_per_s = 200.0;     // most change of F_Ω per second (12 N in 60 ms)
  double reference_force_inv_m = 0.0;    // ‖f‖ of eq. 22: 0 → ‖F‖, else this constant (1/m)
};
/// Throws Error{kInvalidArgument} naming the field: gain < 0, limit ≤ 0, rate ≤ 0,
/// reference < 0, anything non-finite, an unknown clamp.
void validate(const TtiParams& params);

struct TtiResult {
  Eigen::Vector3d force_R_N = Eigen::Vector3d::Zero();  // F_Ω in robot axes
  double v_d_mps = 0.0;                                 // eq. 22 (≤ 0)
  double approach_speed_mps = 0.0;                      // max(−v·F̂, 0)
  bool clamped = false;                                 // Φ reduced the magnitude (hard) / ‖k·v_d‖ > limit (tanh)
  bool rate_limited = false;                            // the rate limit bound (TtiHaptics only)
};

/// eq. 22–23 with Φ, no rate limit. v_R_mps and F_R_inv_m in the same (robot) axes.
TtiResult tti_force(const Eigen::Vector3d& v_R_mps, const Eigen::Vector3d& F_R_inv_m, const TtiParams& params);

/// eq. 22–23 with the rate limit: the commanded force moves towards tti_force() by at most
/// rate_limit·dt per step (as a vector).
class TtiHaptics {
 public:
  explicit TtiHaptics(const TtiParams& params = {});
  TtiResult step(const Eigen::Vector3d& v_R_mps, const Eigen::Vector3d& F_R_inv_m, double dt_s);
  void reset() { last_R_N_.setZero(); }
  const TtiParams& params() const { return params_; }
  const Eigen::Vector3d& last_force_R_N() const { return last_R_N_; }

 private:
  TtiParams params_;
  Eigen::Vector3d last_R_N_ = Eigen::Vector3d::Zero();
};

/// A haptic device's state in its own axes D (SI units).
struct HapticState {
  Eigen::Vector3d p_D_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_D_mps = Eigen::Vector3d::Zero();
};

/// The interface a haptic device implements (a vendor SDK such as Force Dimension's DHD can
/// implement it later): read position/velocity, command a force, all in the device's axes.
class HapticDevice {
 public:
  virtual ~HapticDevice() = default;
  virtual std::string name() const = 0;
  virtual HapticState state() const = 0;
  /// Commands a force (device axes, N). The device clips it to its limit.
  virtual void set_force(const Eigen::Vector3d& f_D_N) = 0;
  virtual double force_limit_N() const = 0;
};

/// How device axes map onto robot axes: p_B = p_B_origin + scale·R_B_D·(p_D − p_D_origin),
/// v_B = scale·R_B_D·v_D, and a force in robot axes is felt as f_D = R_B_Dᵀ·f_B (newtons are
/// not scaled).
struct DeviceMapping {
  Eigen::Matrix3d R_B_D = Eigen::Matrix3d::Identity();
  double scale = 1.0;
  Eigen::Vector3d p_B_origin_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d p_D_origin_m = Eigen::Vector3d::Zero();

  Eigen::Vector3d position_B(const Eigen::Vector3d& p_D_m) const;
  Eigen::Vector3d velocity_B(const Eigen::Vector3d& v_D_mps) const;
  Eigen::Vector3d position_D(const Eigen::Vector3d& p_B_m) const;  // inverse of position_B
  Eigen::Vector3d force_D(const Eigen::Vector3d& f_B_N) const;
};
/// Throws Error{kInvalidArgument} for a non-rotation R_B_D or scale ≤ 0 / non-finite.
void validate(const DeviceMapping& mapping);

/// A simulated device: a point mass (the handle with the hand's own mass in it) with viscous
/// friction, driven by the hand's force and the commanded force (clipped to the limit), inside a
/// cylindrical workspace (the omega.7's ∅160 × 110 mm) whose walls are stiff springs.
struct SimulatedDeviceParams {
  double mass_kg = 0.6;
  double damping_Ns_per_m = 2.0;
  double force_limit_N = 12.0;
  double workspace_radius_m = 0.080;
  double workspace_half_height_m = 0.055;
  double wall_stiffness_N_per_m = 2000.0;
};

class SimulatedHapticDevice : public HapticDevice {
 public:
  explicit SimulatedHapticDevice(const SimulatedDeviceParams& params = {}, const HapticState& initial = {});
  std::string name() const override { return "simulated omega.7-like device"; }
  HapticState state() const override { return state_; }
  void set_force(const Eigen::Vector3d& f_D_N) override;
  double force_limit_N() const override { return params_.force_limit_N; }

  /// Advances by dt_s (semi-implicit Euler) under the hand's force (device axes, N).
  void step(const Eigen::Vector3d& hand_force_D_N, double dt_s);
  const Eigen::Vector3d& commanded_force_D_N() const { return force_D_N_; }

 private:
  SimulatedDeviceParams params_;
  HapticState state_;
  Eigen::Vector3d force_D_N_ = Eigen::Vector3d::Zero();
};

}  // namespace forcefield::control
