// Closed-loop simulation on a scene fused on the GPU (lavapipe in CI): with the force pass's
// wrench on the robot, the gripper never penetrates the obstacle and keeps a stated clearance;
// with forces off, the same motion collides. The crossing scenario's world changes during the run:
// a live camera fused with forgetting lets the arm move aside and come back once the box has gone;
// without forgetting the ghost of the box keeps it away.
#include <gtest/gtest.h>

#include <cstdio>

#include "control/scenarios.h"
#include "control/simulation.h"
#include "forcefield/error.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"
#include "simulate/live_world.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using control::Scenario;
using control::SimSummary;

// The clearance the forces must keep (analytic distance of the sampled gripper surface).
constexpr double kMinClearanceOn_m = 0.005;
// Without forces the straight motion must cut at least this deep into the obstacle.
constexpr double kMinPenetrationOff_m = 0.005;
// Crossing with forces on: the hand must move at least this far from its goal, out of the way.
constexpr double kMinAsideOn_m = 0.01;
// ... and with forgetting end at least this much nearer its goal than without.
constexpr double kMinReturnGain_m = 0.005;

class SimulateTest : public testing::VulkanTest {
 protected:
  // Fuses the scenario's views (D435 noise) and runs it with forces off and on.
  std::pair<SimSummary, SimSummary> run_off_on(Scenario (*make)(const control::ScenarioOptions&), int64_t resolution,
                                               int frames) {
    control::ScenarioOptions o;
    o.resolution = resolution;
    o.frames = frames;
    o.forces = false;
    const Scenario off = make(o);
    o.forces = true;
    const Scenario on = make(o);
    TsdfVolume volume(*engine, on.volume);
    ProjectiveIntegrator integrator(*engine, volume);
    D435NoiseParams noise;
    for (size_t f = 0; f < on.camera_poses_W.size(); ++f) {
      const DepthImage clean = render_depth(on.scene, on.K, on.camera_poses_W[f], on.min_depth_m, on.max_depth_m);
      integrator.integrate(volume, apply_d435_noise(clean, on.K.fx, noise, f), on.K, on.camera_poses_W[f],
                           IntegrationParams{on.min_depth_m, on.max_depth_m});
    }
    ForceQuery query(*engine, volume);
    const control::ForceFieldFn field = [&](std::span<const Eigen::Vector3d> p_cp_W, const Eigen::Isometry3d& T_W_R) {
      ForceQueryResult r = query.query(p_cp_W, on.force_params, T_W_R.matrix(), on.wrench_f_max_inv_m);
      return control::FieldSample{std::move(r.points), r.wrench};
    };
    const control::DistanceFn distance = [&](const Eigen::Vector3d& p) { return on.scene.signed_distance(p); };
    const SimSummary s_off = control::run_simulation(off.sim, field, distance).summary;
    const SimSummary s_on = control::run_simulation(on.sim, field, distance).summary;
    for (const SimSummary* s : {&s_off, &s_on}) {
      std::printf(
          "  %-8s forces %-3s: min clearance %6.1f mm at t = %.2f s, %d penetration(s), deepest %5.1f mm, "
          "goal %s (error %.1f mm), peak F_ext %.2f N, M_ext %.2f N*m, |tau| %.2f N*m, rate-limited steps %d, "
          "peak haptic %.2f N\n",
          on.name.c_str(), s == &s_on ? "on" : "off", 1e3 * s->min_clearance_m, s->min_clearance_t_s, s->penetrations,
          1e3 * s->max_penetration_depth_m, s->goal_reached ? "reached" : "missed", 1e3 * s->final_goal_error_m,
          s->peak_ext_force_N, s->peak_ext_torque_Nm, s->peak_abs_tau_Nm.maxCoeff(), s->rate_limit_steps,
          s->peak_haptic_force_N);
    }
    return {s_off, s_on};
  }
};

TEST_F(SimulateTest, ReachPastACylinderCollidesWithoutForcesAndKeepsClearWithThem) {
  const auto [off, on] = run_off_on(&control::reach_scenario, 128, 16);
  EXPECT_GE(off.penetrations, 1);
  EXPECT_GE(off.max_penetration_depth_m, kMinPenetrationOff_m);
  EXPECT_EQ(on.penetrations, 0);
  EXPECT_GE(on.min_clearance_m, kMinClearanceOn_m);
  EXPECT_TRUE(on.goal_reached);
  EXPECT_TRUE(off.goal_reached);  // nothing stops the kinematic robot: it goes through
  EXPECT_EQ(on.torque_limit_steps, 0);
  EXPECT_GT(on.peak_ext_force_N, 0.0);
  EXPECT_EQ(off.peak_ext_force_N, 0.0);
}

TEST_F(SimulateTest, TeleoperatedPackingHitsTheLidWithoutForcesAndDeliversWithThem) {
  const auto [off, on] = run_off_on(&control::packing_scenario, 128, 16);
  EXPECT_GE(off.penetrations, 1);
  EXPECT_GE(off.max_penetration_depth_m, kMinPenetrationOff_m);
  EXPECT_FALSE(off.goal_reached);  // the operator's aim error puts the cube on the lid's edge
  EXPECT_EQ(on.penetrations, 0);
  EXPECT_GE(on.min_clearance_m, kMinClearanceOn_m);
  EXPECT_TRUE(on.goal_reached);
  EXPECT_GT(on.peak_haptic_force_N, 0.5);
  EXPECT_LE(on.peak_haptic_force_N, 12.0);
}

TEST(CrossingBox, SlidesInRestsAndLeavesOnItsTimedPath) {
  const control::CrossingBox box;
  EXPECT_FALSE(box.at(0.5 * box.enter_s).has_value());
  EXPECT_FALSE(box.at(box.gone_s + 0.1).has_value());
  const std::optional<Box> resting = box.at(0.5 * (box.arrive_s + box.leave_s));
  ASSERT_TRUE(resting.has_value());
  EXPECT_DOUBLE_EQ(resting->center_W.y(), box.y_in_m);
  EXPECT_DOUBLE_EQ(resting->center_W.z(), 0.5 * box.size_m.z());  // standing on the table
  const std::optional<Box> entering = box.at(0.5 * (box.enter_s + box.arrive_s));
  ASSERT_TRUE(entering.has_value());
  EXPECT_GT(entering->center_W.y(), box.y_out_m);
  EXPECT_LT(entering->center_W.y(), box.y_in_m);
  EXPECT_NEAR(box.at(box.gone_s)->center_W.y(), box.y_out_m, 1e-12);
  control::CrossingBox backwards = box;
  backwards.leave_s = backwards.arrive_s - 0.1;  // leaves before it has arrived
  EXPECT_THROW((void)backwards.at(1.0), Error);
  control::ScenarioOptions o;
  o.crossing_overlap_m = -0.01;
  EXPECT_THROW((void)control::crossing_scenario(o), Error);
  o.crossing_overlap_m = 0.03;
  o.live_rate_hz = 0.0;
  EXPECT_THROW((void)control::crossing_scenario(o), Error);
}

// The crossing scenario at a reduced live camera (320 x 240 at 15 Hz: the test's time; the CLI
// runs 640 x 480 at 30 Hz) with the self-filter and D435 noise.
TEST_F(SimulateTest, CrossingBoxPushesTheHandAsideFromTheLiveFrames) {
  control::ScenarioOptions o;
  o.resolution = 128;
  o.frames = 8;
  o.live_rate_hz = 15.0;
  auto make = [&](bool forces) {
    o.forces = forces;
    control::Scenario s = control::crossing_scenario(o);
    s.K = pinhole(192.5, 192.5, 159.5, 119.5, 320, 240);
    return s;
  };
  const Scenario off = make(false), on = make(true);
  ASSERT_TRUE(on.changing());
  ASSERT_GT(on.forget_rate, 0.0);
  auto run = [&](const Scenario& s, double forget_rate) {
    std::optional<TsdfVolume> volume;
    if (s.sim.robot_forces) volume.emplace(*engine, s.volume);
    simulate::LiveWorld live(*engine, volume ? &*volume : nullptr, s, forget_rate, true);
    live.prefuse(s.sim.q_start_rad);
    std::optional<ForceQuery> query;
    control::ForceFieldFn field;
    if (volume) {
      query.emplace(*engine, *volume);
      field = [&](std::span<const Eigen::Vector3d> p_cp_W, const Eigen::Isometry3d& T_W_R) {
        ForceQueryResult r = query->query(p_cp_W, s.force_params, T_W_R.matrix(), s.wrench_f_max_inv_m);
        return control::FieldSample{std::move(r.points), r.wrench};
      };
    }
    const control::DistanceFn distance = [&](const Eigen::Vector3d& p) { return live.scene().signed_distance(p); };
    const control::SimResult r = control::run_simulation(
        s.sim, field, distance, {}, [&](double t_s, const control::JointVector& q) { live.step(t_s, q); });
    const SimSummary& m = r.summary;
    // Where the TCP was while the box rested (its largest distance from the goal).
    double max_away_m = 0;
    for (const auto& row : r.samples) max_away_m = std::max(max_away_m, (row.tcp_W_m - s.sim.goal_W_m).norm());
    std::printf(
        "  crossing forces %-3s forgetting %.2f: %d live frames, %llu arm pixels masked, min clearance %6.1f "
        "mm, %d penetration(s), deepest %5.1f mm, farthest from the goal %5.1f mm, final error %5.1f mm\n",
        s.sim.robot_forces ? "on" : "off", forget_rate, live.live_frames(),
        static_cast<unsigned long long>(live.masked_pixels()), 1e3 * m.min_clearance_m, m.penetrations,
        1e3 * m.max_penetration_depth_m, 1e3 * max_away_m, 1e3 * m.final_goal_error_m);
    if (volume) {
      EXPECT_GT(live.live_frames(), 0);
      EXPECT_GT(live.masked_pixels(), 0u);  // the arm is in view and filtered out
    }
    return std::make_pair(m, max_away_m);
  };
  const auto [m_off, away_off] = run(off, on.forget_rate);
  const auto [m_on, away_on] = run(on, on.forget_rate);
  const auto [m_ghost, away_ghost] = run(on, 0.0);
  // Forces off: the box cuts into the hand, which never moves.
  EXPECT_GE(m_off.penetrations, 1);
  EXPECT_GE(m_off.max_penetration_depth_m, kMinPenetrationOff_m);
  EXPECT_TRUE(m_off.goal_reached);
  EXPECT_LT(away_off, 1e-3);
  // Forces on: the live frames bring the box into the volume in time for the hand to move aside:
  // it ends up at most half as deep in the box as without forces.
  EXPECT_GT(away_on, kMinAsideOn_m);
  EXPECT_LT(m_on.max_penetration_depth_m, 0.5 * m_off.max_penetration_depth_m);
  EXPECT_GT(away_ghost, kMinAsideOn_m);
  // Once the box has gone, the hand comes back towards its goal with forgetting (the two live
  // cameras, the arm's pixels free to the range as forgetting's evidence) — here, at half the CLI's
  // frame rate and a quarter of its pixels, at least half the way by the end of the run (the CLI's
  // run reaches the goal: docs/dynamic.md) — and stays away without it: the remnant is real, and
  // forgetting is what removes it.
  EXPECT_LT(m_on.final_goal_error_m, 0.5 * away_on);
  EXPECT_GT(m_ghost.final_goal_error_m, m_on.final_goal_error_m + kMinReturnGain_m);
}

}  // namespace
}  // namespace forcefield
