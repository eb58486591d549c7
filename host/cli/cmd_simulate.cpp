// forcefield simulate: the closed-loop experiments of issue 6. Each scenario's analytic scene is
// rendered from a ring of views with D435-like noise and fused into a TSDF on the GPU; then the
// impedance-controlled Panda (host/control) runs the task twice, forces off and on, with the GPU
// force pass at the control points and the analytic scene as ground truth for the clearance.
// The crossing scenario's world changes during the run: a fixed camera streams depth (the arm in
// view and masked out), fused with forgetting while the arm moves; it runs a third time with
// forces on and forgetting off, to show what the forgetting is for (docs/dynamic.md).
// Writes per run a CSV of the time series, per scenario a PNG of clearance and force over time,
// and summary.csv; prints the table.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>

#include "cli/commands.h"
#include "cli/engine_options.h"
#include "cli/option_types.h"
#include "control/scenarios.h"
#include "control/simulation.h"
#include "figures/plots.h"
#include "forcefield/error.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"
#include "simulate/live_world.h"
#include "util/output_dir.h"
#include "util/progress.h"

namespace forcefield::cli {

namespace {

using control::Scenario;
using control::SimResult;
using control::SimSummary;
using simulate::LiveWorld;

// The most depth views --frames accepts: each is rendered and fused, so more only costs time.
constexpr int64_t kMaxSimulateFrames = 100000;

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

// One run of a scenario: what it was called in the files and the figure, and its result.
struct RunResult {
  std::string label;  // "off", "on", "on_noforget"
  std::string legend;
  SimResult result;
};

void plot(const std::filesystem::path& png, const Scenario& s, const std::vector<RunResult>& runs) {
  LineChart chart;
  chart.title = s.changing() ? s.name + ": clearance to the moving box, distance to the goal and force"
                             : s.name + ": clearance to the analytic scene and force, forces off vs on";
  chart.x_label = "time [s]";
  chart.y_label = s.changing() ? "clearance, distance to goal [m]" : "clearance [m]";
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
  for (const RunResult& run : runs) {
    chart.series.push_back(series(
        "clearance, " + run.legend, run.result, [](const control::SimSample& r) { return r.clearance_m; }, false));
  }
  if (s.changing()) {
    const Eigen::Vector3d goal_W = s.sim.goal_W_m;
    for (const RunResult& run : runs) {
      if (!run.result.summary.robot_forces) continue;
      chart.series.push_back(series(
          "|TCP - goal|, " + run.legend, run.result,
          [goal_W](const control::SimSample& r) { return (r.tcp_W_m - goal_W).norm(); }, false));
    }
  }
  for (const RunResult& run : runs) {
    if (run.result.summary.robot_forces) {
      chart.series.push_back(series(
          "|F_ext| robot, " + run.legend + " [N]", run.result,
          [](const control::SimSample& r) { return r.ext_force_N; }, true));
    }
    if (run.result.summary.haptics) {
      chart.series.push_back(series(
          "|F_omega| haptic, " + run.legend + " [N]", run.result,
          [](const control::SimSample& r) { return r.haptic_force_N; }, true));
    }
  }
  chart.y2_min = 0.0;
  write_line_chart_png(png, chart);
}

}  // namespace

int cmd_simulate(const std::vector<std::string>& argv) {
  auto app = make_command_app(
      "simulate",
      "Closed-loop simulation of the Panda under the Cartesian impedance controller of eq. 19-21 in a scene\n"
      "fused from rendered D435-like depth: (a) 'reach', a straight-line move whose path grazes a cylinder;\n"
      "(b) 'packing', a scripted operator on a simulated haptic device (TTI force, eq. 22-23) putting a cube\n"
      "into one of three openings of a box; (c) 'crossing', a box that slides into the held hand and away again,\n"
      "seen by a live camera fused with forgetting during the run. Each runs with forces off and on (crossing\n"
      "also with forces on and forgetting off). See docs/control.md and docs/dynamic.md.");
  std::filesystem::path out_dir = "out/simulate";
  add_path(*app, "--out", out_dir, "DIR", "output directory");
  std::string scenarios = "reach,packing,crossing";
  add_text(*app, "--scenarios", scenarios, "LIST", "comma-separated, each once: reach, packing, crossing");
  control::ScenarioOptions base;
  add_int(*app, "--resolution", base.resolution, IntRange{1, kMaxVoxelsPerAxis}, "N",
          "N^3 voxels over the 0.8 m volume");
  int64_t frames = base.frames;
  add_int(*app, "--frames", frames, IntRange{1, kMaxSimulateFrames}, "N", "depth views on the ring around the scene");
  add_real(*app, "--robot-gain", base.robot_force_gain_Nm, RealRange::non_negative(), "N_M",
           "gain from the force pass (1/m) to newtons on the robot, N*m");
  CLI::Option* tti_gain = add_real(*app, "--tti-gain", base.tti_gain_Ns_per_m, RealRange::non_negative(), "N_S_PER_M",
                                   "packing: k_Omega of eq. 23 in N*s/m");
  CLI::Option* tti_reference = add_real(*app, "--tti-reference", base.tti_reference_inv_m, RealRange::non_negative(),
                                        "INV_M", "packing: ||f|| of eq. 22: 0 = ||F||, else this constant in 1/m");
  CLI::Option* overlap = add_real(*app, "--overlap-m", base.overlap_m, RealRange::finite(), "M",
                                  "reach: how far the straight path's hand body cuts into the cylinder, metres");
  int64_t opening = base.opening;
  CLI::Option* opening_option =
      add_int(*app, "--opening", opening, IntRange{0, 2}, "I", "packing: the target opening 0, 1 or 2");
  std::vector<double> aim_error_m{base.aim_error_W_m.x(), base.aim_error_W_m.y(), base.aim_error_W_m.z()};
  CLI::Option* aim_error = add_real_list(*app, "--aim-error-m", aim_error_m, RealRange::finite(), "X,Y,Z",
                                         "packing: the operator's misjudgement of the opening's place, metres");
  CLI::Option* crossing_overlap =
      add_real(*app, "--crossing-overlap-m", base.crossing_overlap_m, RealRange::between(0.0, 0.15), "M",
               "crossing: how far the resting box would cut into the held hand's body, metres");
  CLI::Option* forget_rate =
      add_real(*app, "--forget-rate", base.forget_rate, RealRange{0.0, 1.0, false, true}, "LAMBDA",
               "crossing: IntegrationParams::forget_rate of the live frames (docs/merging.md)");
  CLI::Option* forget_threshold =
      add_real(*app, "--forget-threshold-mu", base.forget_threshold_mu, RealRange{0.0, 2.0, false, true}, "FRACTION",
               "crossing: the evidence radius delta as a fraction of mu (IntegrationParams::forget_threshold_mu)");
  std::string forget_came = "seen-through";
  CLI::Option* forget_came_option =
      add_choice(*app, "--forget-came", forget_came, {"seen-through", "always"}, "'came' rule",
                 "crossing: IntegrationParams::forget_came of the live frames (docs/merging.md)");
  CLI::Option* live_rate = add_real(*app, "--live-rate-hz", base.live_rate_hz, RealRange::between(0.0, 1000.0, true),
                                    "HZ", "crossing: the live camera's frame rate");
  bool no_self_filter = false;
  CLI::Option* no_self_filter_option =
      add_flag(*app, "--no-self-filter", no_self_filter,
               "crossing: fuse the live frames with the arm in them (no mask; the arm then pushes itself away)");
  CLI::Option* robot_blocks_option =
      add_flag(*app, "--robot-blocks-forgetting", base.robot_blocks_forgetting,
               "crossing: forgetting reads a masked arm pixel as free only up to the arm (default: free to the range)");
  CLI::Option* hidden_decay_option =
      add_real(*app, "--robot-hidden-decay", base.robot_hidden_decay_rate, RealRange{0.0, 1.0, false, true}, "LAMBDA_H",
               "crossing: the fraction of its weight a surface voxel behind the masked arm loses per frame\n"
               "(IntegrationParams::robot_hidden_decay_rate; 0: off; docs/merging.md)");
  CLI::Option* margin_option =
      add_real(*app, "--robot-margin-m", base.robot_margin_m, RealRange::non_negative(), "METRES",
               "crossing: live pixels within this distance of the arm's capsules are masked too");
  bool one_camera = false;
  CLI::Option* one_camera_option =
      add_flag(*app, "--one-live-camera", one_camera,
               "crossing: only the front live camera, without the one above the table (docs/dynamic.md)");
  double force_rate_hz = 100.0;
  add_real(*app, "--force-rate-hz", force_rate_hz, RealRange::between(0.0, 1000.0, true), "HZ",
           "how often the force pass runs; the 1 kHz loop holds its result");
  double inertia_scale = 1.0;
  add_real(*app, "--inertia-scale", inertia_scale, RealRange::positive(), "S",
           "multiply the simulated joint inertias by S");
  std::string wrench_mean = "contributing";
  CLI::Option* wrench_mean_option =
      add_choice(*app, "--wrench-mean", wrench_mean, {"contributing", "all"}, "wrench mean",
                 "eq. 16 averages over the control points with a force, or over all of them (all = paper)");
  bool no_noise = false, haptics_only = false, paper_literal = false;
  add_flag(*app, "--no-noise", no_noise, "fuse noise-free depth");
  add_flag(*app, "--paper-literal", paper_literal,
           "every documented reading of the paper taken literally (docs/paper_literal.md): the volume's eq. 3 and "
           "eq. 5, the force pass's paper_literal() preset, and eq. 22 with ||f|| a constant, F_max (unless "
           "--tti-reference is given)");
  CLI::Option* haptics_only_option = add_flag(
      *app, "--haptics-only", haptics_only, "packing: forces on turns on only the haptic force, not the robot's F_ext");
  EngineOptionValues engine_options;
  add_engine_options(*app, engine_options);
  if (!parse_command_line(*app, argv)) return 0;

  const std::vector<std::string> names = parse_choice_list(
      "--scenarios", scenarios, std::vector<std::string_view>{"reach", "packing", "crossing"}, "scenario");
  const auto selected = [&](const std::string& name) {
    return std::find(names.begin(), names.end(), name) != names.end();
  };
  if (!selected("reach") && given(overlap)) warn_ignored(*app, "--overlap-m", "applies only to the reach scenario");
  if (!selected("packing")) {
    for (const CLI::Option* o : {tti_gain, tti_reference, opening_option, aim_error, haptics_only_option}) {
      if (given(o)) warn_ignored(*app, o->get_name(), "applies only to the packing scenario");
    }
  }
  if (!selected("crossing")) {
    for (const CLI::Option* o :
         {crossing_overlap, forget_rate, forget_threshold, forget_came_option, live_rate, no_self_filter_option,
          robot_blocks_option, one_camera_option, hidden_decay_option, margin_option}) {
      if (given(o)) warn_ignored(*app, o->get_name(), "applies only to the crossing scenario");
    }
  }
  base.self_filter = !no_self_filter;
  base.forget_came = parse_forget_came(forget_came);
  base.overhead_camera = !one_camera;
  base.frames = static_cast<int>(frames);
  base.opening = static_cast<int>(opening);
  base.aim_error_W_m = Eigen::Vector3d(aim_error_m[0], aim_error_m[1], aim_error_m[2]);
  base.haptics_with_forces = true;
  if (paper_literal && !given(tti_reference)) {
    // eq. 22 as written: ||f|| a fixed norm, not the current force's (docs/paper_literal.md).
    base.tti_reference_inv_m = ForceParams{}.f_max;
  }

  // Every file goes into a new folder (stage) that replaces --out in one step at the end.
  OutputDir output(out_dir, "simulate");
  const std::filesystem::path stage = output.staging();
  Engine engine(engine_options_from(engine_options));
  std::printf("simulate: device %s (%s)\n", engine.device().name.c_str(), to_string(engine.device().type));
  std::ofstream summary_csv(stage / "summary.csv");
  if (!summary_csv) throw Error(ErrorCode::kIo, "cannot write " + (out_dir / "summary.csv").string());
  summary_csv << kSummaryHeader << "\n";
  std::vector<SimSummary> all;

  for (const std::string& name : names) {
    auto make = [&](bool forces) {
      control::ScenarioOptions o = base;
      o.forces = forces;
      Scenario s = name == "reach"     ? control::reach_scenario(o)
                   : name == "packing" ? control::packing_scenario(o)
                                       : control::crossing_scenario(o);
      if (name == "packing" && haptics_only) s.sim.robot_forces = false;
      s.sim.force_period_s = std::max(s.sim.dt_s, 1.0 / force_rate_hz);
      s.sim.plant.inertia_kgm2 *= inertia_scale;
      if (paper_literal) {
        s.force_params = forcefield::paper_literal(s.force_params);
        s.volume = forcefield::paper_literal(s.volume);
      }
      if (given(wrench_mean_option) || !paper_literal) s.force_params.wrench_mean = parse_wrench_mean(wrench_mean);
      return s;
    };
    const Scenario off = make(false), on = make(true);
    std::printf("\nsimulate: %s — %s\n", name.c_str(), on.description.c_str());
    std::printf("simulate: fusing %zu views into %lld^3 voxels of %.2f mm (mu = %.0f mm, %s)\n",
                on.camera_poses_W.size(), static_cast<long long>(on.volume.dims[0]), 1e3 * on.volume.voxel_size_m,
                1e3 * on.volume.truncation_distance_m, no_noise ? "noise-free" : "D435 noise");
    if (on.changing()) {
      std::printf(
          "simulate: %zu live camera%s at %.0f Hz during the run, the arm in view and %s, forgetting rate %s "
          "(delta = %s mu, came %s; masked arm pixels %s; hidden decay %s)\n",
          on.live_cameras_T_W_C.size(), on.live_cameras_T_W_C.size() == 1 ? "" : "s", on.live_rate_hz,
          on.self_filter ? "masked out" : "NOT masked out", format_real(on.forget_rate).c_str(),
          format_real(on.forget_threshold_mu).c_str(), to_string(on.forget_came),
          on.robot_blocks_forgetting ? "block forgetting's evidence" : "are free to the range",
          on.robot_hidden_decay_rate > 0 ? format_real(on.robot_hidden_decay_rate).c_str() : "off");
    }
    // A static scene is fused once and serves every run; a changing one gets a fresh volume per
    // run with forces, fused from the same views before the run and then live during it.
    std::optional<TsdfVolume> static_volume;
    if (!on.changing()) {
      static_volume.emplace(engine, on.volume);
      const double t0 = now_s();
      fuse(engine, *static_volume, on, !no_noise, 1);
      std::printf("simulate: fused in %.1f s\n", now_s() - t0);
    }
    struct RunSpec {
      const Scenario* s;
      std::string label, legend;
      double forget_rate;
    };
    std::vector<RunSpec> specs = {{&off, "off", "forces off", on.forget_rate},
                                  {&on, "on", on.changing() ? "forces on, forgetting" : "forces on", on.forget_rate}};
    if (on.changing() && on.forget_rate > 0) specs.push_back({&on, "on_noforget", "forces on, no forgetting", 0.0});

    std::vector<RunResult> results;
    for (const RunSpec& spec : specs) {
      const Scenario& s = *spec.s;
      const bool forces = spec.s == &on;
      std::optional<TsdfVolume> own_volume;
      TsdfVolume* volume = static_volume ? &*static_volume : nullptr;
      std::optional<LiveWorld> live;
      if (s.changing()) {
        if (forces) volume = &own_volume.emplace(engine, s.volume);
        live.emplace(engine, forces ? volume : nullptr, s, spec.forget_rate, !no_noise);
        if (forces) {
          const double t0 = now_s();
          live->prefuse(s.sim.q_start_rad);
          std::printf("simulate: fused the first views in %.1f s\n", now_s() - t0);
        }
      }
      std::optional<ForceQuery> query;
      if (forces) query.emplace(engine, *volume);
      control::ForceFieldFn field;
      if (query) {
        field = [&](std::span<const Eigen::Vector3d> p_cp_W, const Eigen::Isometry3d& T_W_R) {
          ForceQueryResult r = query->query(p_cp_W, s.force_params, T_W_R.matrix(), s.wrench_f_max_inv_m);
          return control::FieldSample{std::move(r.points), r.wrench};
        };
      }
      const control::DistanceFn distance = [&](const Eigen::Vector3d& p_W) {
        return live ? live->scene().signed_distance(p_W) : s.scene.signed_distance(p_W);
      };
      control::WorldStepFn world;
      if (live) world = [&](double t_s, const control::JointVector& q_rad) { live->step(t_s, q_rad); };

      Progress progress("simulate: " + spec.legend + ", t", static_cast<size_t>(std::llround(s.sim.duration_s * 10)));
      size_t reported = 0;
      SimResult r = control::run_simulation(
          s.sim, field, distance,
          [&](double t) {
            const auto done = static_cast<size_t>(std::llround(t * 10));
            if (done > reported) progress.update(reported = done);
          },
          world);
      r.summary.name = spec.label == "on_noforget" ? name + "_noforget" : name;
      control::write_samples_csv((stage / (name + "_" + spec.label + ".csv")).string(), r);
      summary_csv << summary_row(r.summary) << "\n";
      std::printf("simulate: %s %s: %d force passes, %.2f ms each\n", name.c_str(), spec.legend.c_str(),
                  r.summary.force_queries, r.summary.force_pass_ms_mean);
      if (live && forces) {
        std::printf(
            "simulate: %s %s: %d live frames fused, %.1f ms each (render, noise, mask, integrate), %llu "
            "arm pixels masked\n",
            name.c_str(), spec.legend.c_str(), live->live_frames(), live->fuse_ms_per_frame(),
            static_cast<unsigned long long>(live->masked_pixels()));
      }
      all.push_back(r.summary);
      results.push_back({spec.label, spec.legend, std::move(r)});
    }
    plot(stage / (name + ".png"), on, results);
  }
  fail_on_validation_messages(engine);
  summary_csv.close();
  if (!summary_csv) throw Error(ErrorCode::kIo, "error writing " + (out_dir / "summary.csv").string());
  output.commit();

  std::printf("\n%-8s %-4s %9s %5s %9s %6s %5s %8s %8s %8s %8s %6s %6s %8s\n", "scenario", "F", "clear mm", "pen",
              "depth mm", "pen s", "goal", "err mm", "F_ext N", "M_ext Nm", "tau Nm", "rate", "tauLim", "F_hap N");
  for (const auto& r : all) print_summary(r);
  std::printf(
      "\nsimulate: wrote %s/{summary.csv, <scenario>_{off,on}.csv, <scenario>.png} (crossing: also "
      "crossing_on_noforget.csv)\n",
      out_dir.string().c_str());
  return 0;
}

}  // namespace forcefield::cli
