// Closed-loop simulation on a scene fused on the GPU (lavapipe in CI): with the force pass's
// wrench on the robot, the gripper never penetrates the obstacle and keeps a stated clearance;
// with forces off, the same motion collides.
#include <gtest/gtest.h>

#include <cstdio>

#include "control/scenarios.h"
#include "control/simulation.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using control::Scenario;
using control::SimSummary;

// The clearance the forces must keep (analytic distance of the sampled gripper surface).
constexpr double kMinClearanceOn_m = 0.005;
// Without forces the straight motion must cut at least this deep into the obstacle.
constexpr double kMinPenetrationOff_m = 0.005;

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

}  // namespace
}  // namespace forcefield
