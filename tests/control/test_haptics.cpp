// The time-to-impact haptic force of eq. 22–23, the device mapping, the simulated device and the
// scripted operator.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "control/haptics.h"
#include "control/simulation.h"
#include "forcefield/error.h"

namespace forcefield::control {
namespace {

// F points away from the obstacle (here +z: the obstacle is below), 1/d with d = 5 cm.
const Eigen::Vector3d kF_inv_m(0, 0, 20.0);

TtiParams hard(double limit_N = 1e9) {
  TtiParams p;
  p.clamp = ForceClamp::kHard;
  p.force_limit_N = limit_N;
  return p;
}

TEST(TimeToImpact, ZeroWhenMovingAwayOrAlongTheSurface) {
  const TtiParams p;
  for (const Eigen::Vector3d& v : {Eigen::Vector3d(0, 0, 0.2), Eigen::Vector3d(0.3, -0.1, 0.05),
                                   Eigen::Vector3d(0.2, 0.1, 0.0), Eigen::Vector3d(0, 0, 0)}) {
    const TtiResult r = tti_force(v, kF_inv_m, p);
    EXPECT_EQ(r.force_R_N.norm(), 0.0) << v.transpose();
    EXPECT_EQ(r.v_d_mps, 0.0);
    EXPECT_EQ(r.approach_speed_mps, 0.0);
  }
  // No force vector (outside the force pass's reach): no haptic force either.
  EXPECT_EQ(tti_force(Eigen::Vector3d(0, 0, -0.2), Eigen::Vector3d::Zero(), p).force_R_N.norm(), 0.0);
}

TEST(TimeToImpact, LinearInTheApproachSpeedAndAgainstTheMotion) {
  const TtiParams p = hard();
  const Eigen::Vector3d dir = Eigen::Vector3d(0.6, 0.0, -0.8);  // 80 % of the speed is approach
  std::printf("  speed  approach  |F_Omega| (k = %.0f N s/m)\n", p.gain_Ns_per_m);
  for (const double speed : {0.05, 0.1, 0.2, 0.4}) {
    const Eigen::Vector3d v = speed * dir;
    const TtiResult r = tti_force(v, kF_inv_m, p);
    std::printf("  %.2f   %.3f     %.3f N\n", speed, r.approach_speed_mps, r.force_R_N.norm());
    EXPECT_NEAR(r.approach_speed_mps, 0.8 * speed, 1e-12);
    EXPECT_NEAR(r.v_d_mps, -0.8 * speed, 1e-12);  // ‖f‖ = ‖F‖: v_d is the approach speed
    EXPECT_NEAR(r.force_R_N.norm(), p.gain_Ns_per_m * 0.8 * speed, 1e-9);
    EXPECT_NEAR(r.force_R_N.normalized().dot(-v.normalized()), 1.0, 1e-12);  // along −v̂ (eq. 23)
  }
  // With ‖f‖ = ‖F‖ the distance drops out: a 5× stronger F (5× nearer) gives the same force.
  const Eigen::Vector3d v = 0.1 * dir;
  EXPECT_NEAR(tti_force(v, 5 * kF_inv_m, p).force_R_N.norm(), tti_force(v, kF_inv_m, p).force_R_N.norm(), 1e-12);
}

TEST(TimeToImpact, ConstantReferenceGivesTheInverseTimeToImpact) {
  TtiParams p = hard();
  p.reference_force_inv_m = 20.0;  // ‖f‖ = 1/(5 cm)
  const Eigen::Vector3d v(0, 0, -0.1);
  // d = 5 cm: the same as the ‖F‖ reading; d = 1 cm (F = 100/m): 5× (the TTI is 5× shorter).
  EXPECT_NEAR(tti_force(v, kF_inv_m, p).force_R_N.norm(), 40.0 * 0.1, 1e-12);
  EXPECT_NEAR(tti_force(v, 5 * kF_inv_m, p).force_R_N.norm(), 5 * 40.0 * 0.1, 1e-12);
}

TEST(TimeToImpact, ClampedAtTheDeviceLimit) {
  const Eigen::Vector3d v(0, 0, -2.0);  // 40 N·s/m · 2 m/s = 80 N asked
  const TtiResult h = tti_force(v, kF_inv_m, hard(12.0));
  EXPECT_DOUBLE_EQ(h.force_R_N.norm(), 12.0);
  EXPECT_TRUE(h.clamped);
  TtiParams smooth;  // tanh, 12 N
  const TtiResult t = tti_force(v, kF_inv_m, smooth);
  EXPECT_LT(t.force_R_N.norm(), 12.0);
  EXPECT_GT(t.force_R_N.norm(), 11.99);
  EXPECT_TRUE(t.clamped);
  // Far below the limit the tanh shape is ≈ linear: 0.4 N asked, within 0.1 %.
  EXPECT_NEAR(tti_force(Eigen::Vector3d(0, 0, -0.01), kF_inv_m, smooth).force_R_N.norm(), 0.4, 0.4e-3);
  std::printf("  80 N asked: hard %.3f N, tanh %.4f N\n", h.force_R_N.norm(), t.force_R_N.norm());
  TtiParams bad;
  bad.force_limit_N = 0;
  EXPECT_THROW(tti_force(v, kF_inv_m, bad), Error);
}

TEST(TimeToImpact, RateLimitSpreadsAJumpOverTime) {
  TtiParams p;
  p.rate_limit_N_per_s = 200.0;
  TtiHaptics h(p);
  const Eigen::Vector3d v(0, 0, -0.25);  // 10 N asked (tanh: 8.3 N)
  TtiResult r = h.step(v, kF_inv_m, 0.001);
  EXPECT_NEAR(r.force_R_N.norm(), 0.2, 1e-12);
  EXPECT_TRUE(r.rate_limited);
  int steps = 1;
  while (r.rate_limited && steps < 1000) {
    r = h.step(v, kF_inv_m, 0.001);
    ++steps;
  }
  const double target = tti_force(v, kF_inv_m, p).force_R_N.norm();
  EXPECT_NEAR(r.force_R_N.norm(), target, 1e-9);
  EXPECT_EQ(steps, static_cast<int>(std::ceil(target / 0.2)));
  // Moving away: the force decays at the same rate, not at once.
  r = h.step(-v, kF_inv_m, 0.001);
  EXPECT_NEAR(r.force_R_N.norm(), target - 0.2, 1e-9);
}

TEST(HapticDevice, MappingRoundTripsAndRotatesForces) {
  DeviceMapping m;
  m.R_B_D = Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  m.scale = 3.0;
  m.p_B_origin_m = Eigen::Vector3d(0.4, 0.0, 0.3);
  const Eigen::Vector3d p_D(0.01, -0.02, 0.03);
  const Eigen::Vector3d p_B = m.position_B(p_D);
  EXPECT_LT((p_B - Eigen::Vector3d(0.4 - 0.03, 0.06, 0.39)).norm(), 1e-12);
  EXPECT_LT((m.position_D(p_B) - p_D).norm(), 1e-12);
  EXPECT_LT((m.velocity_B(Eigen::Vector3d(1, 0, 0)) - Eigen::Vector3d(-3, 0, 0)).norm(), 1e-12);
  EXPECT_LT((m.force_D(Eigen::Vector3d(0, 2, 0)) - Eigen::Vector3d(0, -2, 0)).norm(), 1e-12);  // newtons unscaled
  DeviceMapping bad = m;
  bad.scale = 0;
  EXPECT_THROW(validate(bad), Error);
}

TEST(HapticDevice, SimulatedDeviceClipsForceAndKeepsToItsWorkspace) {
  SimulatedHapticDevice d;
  d.set_force(Eigen::Vector3d(0, 0, 30));
  EXPECT_DOUBLE_EQ(d.commanded_force_D_N().norm(), 12.0);
  // 12 N on 0.6 kg for 0.1 s, light damping: about 2 m/s … until the wall at z = 0.055 m.
  for (int i = 0; i < 2000; ++i) d.step(Eigen::Vector3d::Zero(), 0.001);
  EXPECT_LT(d.state().p_D_m.z(), 0.055 + 12.0 / 2000.0 + 0.01);  // the wall (2000 N/m) holds it
  EXPECT_GT(d.state().p_D_m.z(), 0.05);
}

TEST(ScriptedOperator, WaitsWhileTheDeviceLags) {
  OperatorParams p;
  p.waypoints_B_m = {Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 0, 0)};
  p.speed_mps = 0.1;
  p.wait_lag_m = 0.02;
  ScriptedOperator op(p);
  // Device following: the script advances at the nominal speed.
  for (int i = 0; i < 1000; ++i) op.advance(op.target_B_m(), 0.001);
  EXPECT_NEAR(op.progress_m(), 0.1, 1e-9);
  // Device stuck at the start, 10 cm behind: the script stops.
  const double s = op.progress_m();
  op.advance(Eigen::Vector3d::Zero(), 0.001);
  EXPECT_EQ(op.progress_m(), s);
  // The hand pulls the device towards the target, saturated.
  DeviceMapping m;
  HapticState st;
  const Eigen::Vector3d f = op.hand_force_D_N(m, st);
  EXPECT_NEAR(f.norm(), p.hand_force_max_N, 1e-12);
  EXPECT_GT(f.x(), 0);
}

TEST(MinimumJerk, StartsAndEndsAtRest) {
  EXPECT_EQ(minimum_jerk(0, 2), 0.0);
  EXPECT_EQ(minimum_jerk(2, 2), 1.0);
  EXPECT_EQ(minimum_jerk(5, 2), 1.0);
  EXPECT_NEAR(minimum_jerk(1, 2), 0.5, 1e-15);
}

}  // namespace
}  // namespace forcefield::control
