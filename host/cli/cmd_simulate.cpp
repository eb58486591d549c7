// forcefield simulate: the closed-loop experiments of issue 6. Each scenario's analytic scene is
// rendered from a ring of views with D435-like noise and fused into a TSDF on the GPU; then the
// impedance-controlled Panda (host/control) runs the task twice, forces off and on, with the GPU
// force pass at the control points and the analytic scene as ground truth for the clearance.
// Writes per run a CSV of the time series, per scenario a PNG of clearance and force over time,
// and summary.csv; prints the table.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "cli/commands.h"
#include "cli/engine_options.h"
#include "control/scenarios.h"
#include "control/simulation.h"
#include "figures/plots.h"
#include "forcefield/error.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"
#include "util/output_dir.h"
#include "util/progress.h"

namespace forcefield::cli {

namespace {

using control::Scenario;
using control::SimResult;
using control::SimSummary;

void fuse(Engine& engine, TsdfVolume& volume, const Scenario& s, bool noise, uint64_t seed) {
  ProjectiveIntegrator integrator(engine, volume);
  D435NoiseParams np;
  np.seed = seed;
  Progress progress("simulate: fuse frame", s.camera_poses_W.size());
  for (size_t f = 0; f < s.camera_poses_W.size(); ++f) {
    const DepthImage clean = render_depth(s.scene, s.K, s.camera_poses_W[f], s.min_depth_m, s.max_depth_m);
    const DepthImage depth = noise ? apply_d435_noise(clean, s.K.fx, np, f) : clean;
    integrator.integrate(volume, depth, s.K, s.camera_poses_W[f], IntegrationParams{s.min_depth_m, s.max_depth_m});
    progress.update(f + 1);
  }
}

std::string summary_row(const SimSummary& r) {
  char line[1024];
  std::snprintf(
      line, sizeof line, "%s,%s,%d,%d,%.6f,%.3f,%d,%.6f,%.4f,%d,%.6f,%.4f,%.4f,%.3f,%.4f,%d,%d,%d,%d,%.4f,%d,%d",
      r.name.c_str(), r.robot_forces || r.haptics ? "on" : "off", int(r.robot_forces), int(r.haptics),
      r.min_clearance_m, r.min_clearance_t_s, r.penetrations, r.max_penetration_depth_m, r.penetration_time_s,
      int(r.goal_reached), r.final_goal_error_m, r.peak_ext_force_N, r.peak_ext_torque_Nm, r.peak_wrench_force_inv_m,
      r.peak_abs_tau_Nm.maxCoeff(), r.rate_limit_steps, r.torque_limit_steps, r.joint_position_limit_hits,
      r.joint_velocity_limit_steps, r.peak_haptic_force_N, r.haptic_rate_limited_steps, int(r.operator_finished));
  std::string s = line;
  for (int i = 0; i < control::kPandaJoints; ++i) {
    char v[32];
    std::snprintf(v, sizeof v, ",%.4f", r.peak_abs_tau_Nm[i]);
    s += v;
  }
  char tcp[96];
  std::snprintf(tcp, sizeof tcp, ",%.5f,%.5f,%.5f", r.final_tcp_W_m.x(), r.final_tcp_W_m.y(), r.final_tcp_W_m.z());
  return s + tcp;
}

const char* kSummaryHeader =
    "scenario,forces,robot_forces,haptics,min_clearance_m,min_clearance_t_s,penetrations,max_penetration_m,"
    "penetration_time_s,goal_reached,final_goal_error_m,peak_ext_force_N,peak_ext_torque_Nm,peak_wrench_inv_m,"
    "peak_tau_Nm,rate_limit_steps,torque_limit_steps,joint_position_limit_hits,joint_velocity_limit_steps,"
    "peak_haptic_force_N,haptic_rate_limited_steps,operator_finished,peak_tau1_Nm,peak_tau2_Nm,peak_tau3_Nm,"
    "peak_tau4_Nm,peak_tau5_Nm,peak_tau6_Nm,peak_tau7_Nm,final_tcp_x_m,final_tcp_y_m,final_tcp_z_m";

void print_summary(const SimSummary& r) {
  std::printf("%-8s %-4s %9.1f %5d %9.1f %6.2f %5s %8.1f %8.2f %8.2f %8.2f %6d %6d %8.2f\n", r.name.c_str(),
              r.robot_forces || r.haptics ? "on" : "off", 1e3 * r.min_clearance_m, r.penetrations,
              1e3 * r.max_penetration_depth_m, r.penetration_time_s, r.goal_reached ? "yes" : "no",
              1e3 * r.final_goal_error_m, r.peak_ext_force_N, r.peak_ext_torque_Nm, r.peak_abs_tau_Nm.maxCoeff(),
              r.rate_limit_steps, r.torque_limit_steps, r.peak_haptic_force_N);
}

void plot(const std::filesystem::path& png, const Scenario& s, const SimResult& off, const SimResult& on) {
  LineChart chart;
  chart.title = s.name + ": clearance to the analytic scene and force, forces off vs on";
  chart.x_label = "time [s]";
  chart.y_label = "clearance [m]";
  chart.y2_label = "force [N]";
  chart.markers = false;
  auto series = [](const std::string& name, const SimResult& r, auto get, bool right) {
    LineSeries l;
    l.name = name;
    l.right_axis = right;
    for (const auto& row : r.samples) {
      l.x.push_back(row.t_s);
      l.y.push_back(get(row));
    }
    return l;
  };
  chart.series.push_back(series(
      "clearance, forces off", off, [](const control::SimSample& r) { return r.clearance_m; }, false));
  chart.series.push_back(series(
      "clearance, forces on", on, [](const control::SimSample& r) { return r.clearance_m; }, false));
  if (on.summary.robot_forces) {
    chart.series.push_back(series(
        "|F_ext| robot, on [N]", on, [](const control::SimSample& r) { return r.ext_force_N; }, true));
  }
  if (on.summary.haptics) {
    chart.series.push_back(series(
        "|F_omega| haptic, on [N]", on, [](const control::SimSample& r) { return r.haptic_force_N; }, true));
  }
  chart.y2_min = 0.0;
  write_line_chart_png(png, chart);
}

}  // namespace

int cmd_simulate(const std::vector<std::string>& argv) {
  ArgParser args(
      "simulate",
      "Closed-loop simulation of the Panda under the Cartesian impedance controller of eq. 19-21 in a scene\n"
      "fused from rendered D435-like depth: (a) 'reach', a straight-line move whose path grazes a cylinder;\n"
      "(b) 'packing', a scripted operator on a simulated haptic device (TTI force, eq. 22-23) putting a cube\n"
      "into one of three openings of a box. Each runs with forces off and on. See docs/control.md.");
  args.option("out", "DIR", "output directory (default out/simulate)");
  args.option("scenarios", "LIST", "comma-separated: reach, packing (default both)");
  args.option("resolution", "N", "N^3 voxels over the 0.8 m volume (default 128)");
  args.option("frames", "N", "depth views on the ring around the scene (default 24)");
  args.option("robot-gain", "N_M", "gain from the force pass (1/m) to newtons on the robot, N*m (default 0.4)");
  args.option("tti-gain", "N_S_PER_M", "k_Omega of eq. 23 in N*s/m (default 40)");
  args.option("tti-reference", "INV_M", "||f|| of eq. 22: 0 = ||F|| (default), else this constant in 1/m");
  args.option("overlap-m", "M", "reach: how far the straight path's hand body cuts into the cylinder (default 0.015)");
  args.option("opening", "I", "packing: the target opening 0, 1 or 2 (default 2)");
  args.option("aim-error-m", "X,Y,Z",
              "packing: the operator's misjudgement of the opening's place (default 0.02,0.035,0)");
  args.option("force-rate-hz", "HZ", "how often the force pass runs; the 1 kHz loop holds its result (default 100)");
  args.option("inertia-scale", "S", "multiply the simulated joint inertias by S (default 1)");
  args.flag("no-noise", "fuse noise-free depth");
  args.flag("haptics-only", "packing: forces on turns on only the haptic force, not the robot's F_ext");
  add_engine_options(args);
  if (!args.parse(argv)) return 0;

  const std::filesystem::path out_dir = args.get("out", "out/simulate");
  control::ScenarioOptions base;
  base.resolution = args.get_int("resolution").value_or(128);
  base.frames = static_cast<int>(args.get_int("frames").value_or(24));
  base.robot_force_gain_Nm = args.get_double("robot-gain").value_or(base.robot_force_gain_Nm);
  base.tti_gain_Ns_per_m = args.get_double("tti-gain").value_or(base.tti_gain_Ns_per_m);
  base.tti_reference_inv_m = args.get_double("tti-reference").value_or(base.tti_reference_inv_m);
  base.overlap_m = args.get_double("overlap-m").value_or(base.overlap_m);
  base.opening = static_cast<int>(args.get_int("opening").value_or(base.opening));
  if (const auto a = args.get_triple("aim-error-m")) base.aim_error_W_m = Eigen::Vector3d((*a)[0], (*a)[1], (*a)[2]);
  base.haptics_with_forces = true;
  const bool haptics_only = args.has("haptics-only");
  const double force_rate_hz = args.get_double("force-rate-hz").value_or(100.0);
  if (!(force_rate_hz > 0) || force_rate_hz > 1000.0) {
    throw Error(ErrorCode::kInvalidArgument, "--force-rate-hz must be in (0, 1000]");
  }
  const double inertia_scale = args.get_double("inertia-scale").value_or(1.0);
  if (!(inertia_scale > 0) || !std::isfinite(inertia_scale))
    throw Error(ErrorCode::kInvalidArgument, "--inertia-scale must be > 0");
  if (base.frames < 1) throw Error(ErrorCode::kInvalidArgument, "--frames must be >= 1");
  std::vector<std::string> names;
  {
    std::stringstream ss(args.get("scenarios", "reach,packing"));
    std::string item;
    while (std::getline(ss, item, ',')) {
      if (item != "reach" && item != "packing")
        throw Error(ErrorCode::kInvalidArgument, "--scenarios: unknown '" + item + "'");
      names.push_back(item);
    }
  }

  // Every file goes into a new folder (stage) that replaces --out in one step at the end.
  OutputDir output(out_dir, "simulate");
  const std::filesystem::path stage = output.staging();
  Engine engine(engine_options_from(args));
  std::printf("simulate: device %s (%s)\n", engine.device().name.c_str(), to_string(engine.device().type));
  std::ofstream summary_csv(stage / "summary.csv");
  if (!summary_csv) throw Error(ErrorCode::kIo, "cannot write " + (out_dir / "summary.csv").string());
  summary_csv << kSummaryHeader << "\n";
  std::vector<SimSummary> all;

  for (const std::string& name : names) {
    auto make = [&](bool forces) {
      control::ScenarioOptions o = base;
      o.forces = forces;
      Scenario s = name == "reach" ? control::reach_scenario(o) : control::packing_scenario(o);
      if (name == "packing" && haptics_only) s.sim.robot_forces = false;
      s.sim.force_period_s = std::max(s.sim.dt_s, 1.0 / force_rate_hz);
      s.sim.plant.inertia_kgm2 *= inertia_scale;
      return s;
    };
    const Scenario off = make(false), on = make(true);
    std::printf("\nsimulate: %s — %s\n", name.c_str(), on.description.c_str());
    std::printf("simulate: fusing %zu views into %lld^3 voxels of %.2f mm (mu = %.0f mm, %s)\n",
                on.camera_poses_W.size(), static_cast<long long>(on.volume.dims[0]), 1e3 * on.volume.voxel_size_m,
                1e3 * on.volume.truncation_distance_m, args.has("no-noise") ? "noise-free" : "D435 noise");
    TsdfVolume volume(engine, on.volume);
    const double t0 = now_s();
    fuse(engine, volume, on, !args.has("no-noise"), 1);
    std::printf("simulate: fused in %.1f s\n", now_s() - t0);
    ForceQuery query(engine, volume);
    const control::ForceFieldFn field = [&](std::span<const Eigen::Vector3d> p_cp_W, const Eigen::Isometry3d& T_W_R) {
      ForceQueryResult r = query.query(p_cp_W, on.force_params, T_W_R.matrix(), on.wrench_f_max_inv_m);
      return control::FieldSample{std::move(r.points), r.wrench};
    };
    const control::DistanceFn distance = [&](const Eigen::Vector3d& p_W) { return on.scene.signed_distance(p_W); };

    std::vector<SimResult> results;
    for (const Scenario* s : {&off, &on}) {
      const bool forces = s == &on;
      Progress progress(forces ? "simulate: forces on,  t" : "simulate: forces off, t",
                        static_cast<size_t>(std::llround(s->sim.duration_s * 10)));
      size_t reported = 0;
      SimResult r = control::run_simulation(s->sim, field, distance, [&](double t) {
        const auto done = static_cast<size_t>(std::llround(t * 10));
        if (done > reported) progress.update(reported = done);
      });
      r.summary.name = name;
      control::write_samples_csv((stage / (name + (forces ? "_on.csv" : "_off.csv"))).string(), r);
      summary_csv << summary_row(r.summary) << "\n";
      std::printf("simulate: %s forces %s: %d force passes, %.2f ms each\n", name.c_str(), forces ? "on" : "off",
                  r.summary.force_queries, r.summary.force_pass_ms_mean);
      all.push_back(r.summary);
      results.push_back(std::move(r));
    }
    plot(stage / (name + ".png"), on, results[0], results[1]);
  }
  fail_on_validation_messages(engine);
  summary_csv.close();
  if (!summary_csv) throw Error(ErrorCode::kIo, "error writing " + (out_dir / "summary.csv").string());
  output.commit();

  std::printf("\n%-8s %-4s %9s %5s %9s %6s %5s %8s %8s %8s %8s %6s %6s %8s\n", "scenario", "F", "clear mm", "pen",
              "depth mm", "pen s", "goal", "err mm", "F_ext N", "M_ext Nm", "tau Nm", "rate", "tauLim", "F_hap N");
  for (const auto& r : all) print_summary(r);
  std::printf("\nsimulate: wrote %s/{summary.csv, <scenario>_{off,on}.csv, <scenario>.png}\n",
              out_dir.string().c_str());
  return 0;
}

}  // namespace forcefield::cli
