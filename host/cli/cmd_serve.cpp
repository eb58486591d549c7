// forcefield serve: the long-running service (host/service/service.h, docs/service.md).
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "cli/commands.h"
#include "cli/engine_options.h"
#include "cli/force_options.h"
#include "cli/json_config.h"
#include "cli/option_types.h"
#include "cli/robot_options.h"
#include "cli/volume_options.h"
#include "client/endpoints.h"
#include "forcefield/error.h"
#include "service/service.h"

namespace forcefield::cli {
namespace {

std::atomic<service::Service*> g_service{nullptr};

extern "C" void on_stop_signal(int) {
  service::Service* s = g_service.load();
  if (s != nullptr) s->request_stop();
}

// The force options a saved service.json recorded, for every force option not given on the
// command line (or in --config): `serve --load DIR` then serves what it served before saving.
void apply_saved_force_options(const CLI::App& app, const std::filesystem::path& dir, ForceOptionValues& v) {
  const std::filesystem::path file = dir / "service.json";
  if (!std::filesystem::exists(file)) return;
  std::ifstream in(file);
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("force") || !j["force"].is_object()) {
    throw Error(ErrorCode::kDataset, file.string() + ": not a service.json written by forcefield serve");
  }
  const nlohmann::json& f = j["force"];
  auto take = [&](const char* option, const char* key, auto& target) {
    if (given(app.get_option(option)) || !f.contains(key)) return;
    try {
      target = f[key].get<std::remove_reference_t<decltype(target)>>();
    } catch (const nlohmann::json::exception&) {
      throw Error(ErrorCode::kDataset, file.string() + ": force." + key + " has the wrong type");
    }
  };
  int64_t n = v.n, step = v.step;
  take("--n", "n", n);
  take("--step", "step", step);
  v.n = n;
  v.step = step;
  double sigma = v.sigma_samples.value_or(0.0);
  if (!given(app.get_option("--sigma")) && f.contains("sigma_samples")) {
    take("--sigma", "sigma_samples", sigma);
    v.sigma_samples = sigma;
  }
  take("--min-observed", "min_observed_fraction", v.params.min_observed_fraction);
  take("--f-max", "f_max", v.params.f_max);
  take("--clamp", "clamp", v.clamp);
  take("--distance", "distance", v.distance);
  take("--fill", "fill", v.fill);
  take("--truncated-unobserved", "truncated_unobserved", v.params.truncated_as_unobserved);
  take("--wrench-max", "wrench_max", v.wrench_max);
}

}  // namespace

int cmd_serve(const std::vector<std::string>& argv) {
  auto app = make_command_app(
      "serve",
      "The long-running service: depth frames in (ZeroMQ), forces out (shared memory), control plane (ZeroMQ).\n"
      "Takes the volume options of `fuse` and the force options of `query`; docs/service.md and docs/protocol.md.");
  add_json_config(*app);
  std::string name = "default";
  add_text(*app, "--name", name, "NAME",
           "service name: the default endpoints and shared-memory segment derive from it (docs/protocol.md)");
  std::optional<std::string> ingest, control;
  add_text(*app, "--ingest", ingest, "ENDPOINT",
           "ingest plane (ZeroMQ PULL) endpoint (default ipc://<runtime>/<name>.ingest)");
  add_text(*app, "--control", control, "ENDPOINT",
           "control plane (ZeroMQ REP) endpoint (default ipc://<runtime>/<name>.control)");
  bool allow_remote = false;
  add_flag(*app, "--allow-remote", allow_remote,
           "allow endpoints other than ipc:// and loopback TCP (prints a warning: anyone who reaches them can "
           "send frames and control the service)");
  VolumeOptionValues volume_options;
  volume_options.forget_rate = kDefaultForgetRate;  // a live camera among things that move
  add_volume_options(*app, volume_options, 256);
  ForceOptionValues force_options;
  add_force_options(*app, force_options);
  EngineOptionValues engine_options;
  add_engine_options(*app, engine_options);
  std::optional<std::filesystem::path> load_dir, save_on_exit, replay;
  add_path(*app, "--load", load_dir, "DIR",
           "start from a saved volume (the `fuse` output format; its volume options replace these), and the force "
           "options of its service.json for those not given");
  add_path(*app, "--save-on-exit", save_on_exit, "DIR", "save the volume here (atomically) when stopping");
  add_path(*app, "--replay", replay, "DATASET", "feed a TUM-layout dataset in place of a camera");
  double rate_hz = 30.0;
  CLI::Option* rate_option = add_real(*app, "--rate", rate_hz, RealRange::between(0.0, 10'000.0, true), "HZ",
                                      "replay rate, frames per second");
  bool loop = false;
  CLI::Option* loop_option = add_flag(*app, "--loop", loop, "replay: start again after the last frame");
  bool no_drop = false;
  CLI::Option* no_drop_option =
      add_flag(*app, "--no-drop", no_drop,
               "replay: wait for the integrator to take each frame before the next (none is dropped; --rate is then "
               "an upper bound)");
  int64_t max_frame_pixels = 1920 * 1200;
  add_int(*app, "--max-frame-pixels", max_frame_pixels, IntRange{1, 4096 * 4096}, "N",
          "largest depth frame accepted, pixels (bounds the memory of the frame buffers)");
  double stale_after_ms = 20.0;
  add_real(*app, "--stale-after-ms", stale_after_ms, RealRange::between(0.0, 60'000.0, true), "MS",
           "a result whose pose is older than this is stale (the client returns zero force)");
  int64_t rt_max_sleep_us = 1000;
  add_int(*app, "--rt-max-sleep-us", rt_max_sleep_us, IntRange{10, 1'000'000}, "US",
          "longest sleep of the force thread without a doorbell (bounds the latency of clients that never wake it)");
  int64_t rt_priority = 0;
  add_int(*app, "--rt-priority", rt_priority, IntRange{0, 99}, "P",
          "SCHED_FIFO priority of the force thread (0: normal scheduling; needs CAP_SYS_NICE or an rtprio limit)");
  int64_t rt_cpu = -1;
  add_int(*app, "--rt-cpu", rt_cpu, IntRange{-1, 1023}, "CPU",
          "run the force thread alone on this CPU and every other thread of the service on the others (-1: no "
          "reservation)");
  RobotOptionValues robot_options;
  add_robot_options(*app, robot_options,
                    "every frame must then carry the joint state q1..q7 (docs/protocol.md, version 2), and a\n"
                    "--replay dataset a joints.txt");
  bool quiet = false;
  add_flag(*app, "--quiet", quiet, "no progress line every 5 s");
  if (!parse_command_line(*app, argv)) return 0;
  if (!replay) {
    if (given(rate_option)) warn_ignored(*app, "--rate", "does nothing without --replay");
    if (given(loop_option)) warn_ignored(*app, "--loop", "does nothing without --replay");
    if (given(no_drop_option)) warn_ignored(*app, "--no-drop", "does nothing without --replay");
  }

  warn_unused_robot_options(*app, robot_options);

  client::validate_service_name(name);
  const client::ServiceEndpoints defaults = client::default_endpoints(name);
  service::ServiceOptions options;
  options.name = name;
  options.ingest_endpoint = ingest.value_or(defaults.ingest);
  options.control_endpoint = control.value_or(defaults.control);
  for (const auto& [option, endpoint] :
       {std::pair{"--ingest", options.ingest_endpoint}, std::pair{"--control", options.control_endpoint}}) {
    try {
      const std::optional<std::string> warning = client::check_bind_address(endpoint, allow_remote);
      if (warning) std::fprintf(stderr, "forcefield serve: warning: %s: %s\n", option, warning->c_str());
    } catch (const Error& e) {
      throw Error(e.code(), std::string(option) + ": " + e.what());
    }
  }
  options.segment_name = defaults.segment;
  options.lock_file = client::runtime_dir() / (name + ".lock");
  options.engine = engine_options_from(engine_options);
  if (load_dir) {
    for (const char* o : {"--resolution", "--dims", "--size-m", "--min-corner-m", "--truncation-m", "--merge",
                          "--exp-n", "--max-weight", "--storage"}) {
      if (given(app->get_option(o)))
        warn_ignored(*app, o, "does nothing with --load (the saved volume's config is used)");
    }
    apply_saved_force_options(*app, *load_dir, force_options);
  } else {
    options.volume = volume_config_from(*app, volume_options, Eigen::Vector3d::Zero());
  }
  options.load_dir = load_dir;
  options.force = force_params_from(force_options);
  options.wrench_max = force_options.wrench_max;
  options.forget_rate = volume_options.forget_rate;
  options.forget_threshold_mu = volume_options.forget_threshold_mu;
  options.forget_came = parse_forget_came(volume_options.forget_came);
  options.max_frame_pixels = static_cast<uint64_t>(max_frame_pixels);
  options.save_on_exit = save_on_exit;
  if (replay) options.replay = service::ReplayOptions{*replay, rate_hz, loop, no_drop};
  if (robot_options.robot) {
    options.robot = service::RobotFilterOptions{robot_body_from(robot_options), robot_base_from(robot_options),
                                                robot_options.margin_m, robot_options.blocks_forgetting,
                                                robot_options.hidden_decay_rate};
  }
  options.stale_after_ns = static_cast<int64_t>(stale_after_ms * 1e6);
  options.rt_max_sleep_us = rt_max_sleep_us;
  options.rt_priority = static_cast<int>(rt_priority);
  options.rt_cpu = static_cast<int>(rt_cpu);
  options.quiet = quiet;

  service::Service service(std::move(options));
  g_service.store(&service);
  struct sigaction action {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  try {
    service.run();
  } catch (...) {
    g_service.store(nullptr);
    throw;
  }
  g_service.store(nullptr);
  fail_on_validation_messages(service.engine());
  return 0;
}

}  // namespace forcefield::cli
