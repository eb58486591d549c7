// bench_service: the service's real-time latency (docs/bench_service.md). Starts `forcefield serve`
// as a separate process, streams depth frames into it at a camera rate, and runs a 1 kHz client
// loop that, every millisecond, reads the newest result (never waiting) and writes the next link
// pose. The latency of a pose is the time from its write until its result was readable (the
// result's computed_ns on the same CLOCK_MONOTONIC). Reports p50 / p99 / p99.9 / max, the poses
// whose result was not readable within the 1 ms tick (later, or superseded by the next pose
// before the service read it), and the longest single read and write of the client (a call that
// blocked would show there). Measures; asserts nothing.
//
//   bench_service [--resolution 512] [--seconds 60] [--frame-rates 30,300] [--points 16] [--n 15]
//                 [--step 2] [--rt-priority 0] [--rt-cpu -1] [--client-cpu -1] [--out DIR]
#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "client/realtime_client.h"
#include "client/service_client.h"
#include "dataset/tum_dataset.h"
#include "protocol/frame_message.h"

namespace fs = std::filesystem;
using namespace forcefield;

namespace {

pid_t spawn(const std::vector<std::string>& argv, const std::string& runtime, const fs::path& log) {
  std::vector<std::string> env;
  for (char** e = environ; *e != nullptr; ++e) {
    if (std::strncmp(*e, "XDG_RUNTIME_DIR=", 16) != 0) env.emplace_back(*e);
  }
  env.push_back("XDG_RUNTIME_DIR=" + runtime);
  std::vector<char*> envp, args;
  for (std::string& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  std::vector<std::string> a = argv;
  for (std::string& s : a) args.push_back(s.data());
  args.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  pid_t pid = 0;
  if (posix_spawn(&pid, args[0], &actions, nullptr, args.data(), envp.data()) != 0) {
    throw std::runtime_error("cannot start " + argv[0]);
  }
  posix_spawn_file_actions_destroy(&actions);
  return pid;
}

int run_and_wait(const std::vector<std::string>& argv, const std::string& runtime, const fs::path& log) {
  const pid_t pid = spawn(argv, runtime, log);
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128;
}

struct Frame {
  protocol::FrameHeader header;
  std::vector<std::byte> pixels;
};

std::vector<Frame> load_frames(const fs::path& dir) {
  const TumDataset d = load_tum_dataset(dir);
  std::vector<Frame> frames;
  for (size_t f = 0; f < d.frames.size(); ++f) {
    Frame w;
    protocol::FrameHeader& h = w.header;
    h.encoding = protocol::DepthEncoding::k16UC1;
    h.depth_scale = d.camera.depth_scale;
    h.width_px = static_cast<uint32_t>(d.camera.K.width);
    h.height_px = static_cast<uint32_t>(d.camera.K.height);
    h.fx_px = d.camera.K.fx;
    h.fy_px = d.camera.K.fy;
    h.cx_px = d.camera.K.cx;
    h.cy_px = d.camera.K.cy;
    h.min_depth_m = d.camera.min_depth_m.value_or(0.0);
    h.max_depth_m = d.camera.max_depth_m.value_or(10.0);
    h.t_W_C_m = d.frames[f].T_W_C.topRightCorner<3, 1>();
    const Eigen::Quaterniond q(Eigen::Matrix3d(d.frames[f].T_W_C.topLeftCorner<3, 3>()));
    h.q_W_C_xyzw = Eigen::Vector4d(q.x(), q.y(), q.z(), q.w());
    const cv::Mat raw = cv::imread(d.frames[f].depth_path.string(), cv::IMREAD_ANYDEPTH);
    w.pixels.resize(raw.total() * 2);
    std::memcpy(w.pixels.data(), raw.data, w.pixels.size());
    frames.push_back(std::move(w));
  }
  return frames;
}

struct Run {
  double frame_rate_hz = 0;
  uint64_t poses = 0;
  uint64_t answered = 0;          // poses whose own result was read
  uint64_t not_answered = 0;      // poses superseded by the next before the service read them
  uint64_t missed_deadlines = 0;  // not_answered + answered later than 1 ms after the write
  double p50_us = 0, p99_us = 0, p999_us = 0, max_us = 0;
  double longest_read_us = 0;  // the longest single read_latest() call
  double longest_write_us = 0;
  nlohmann::json service_status;
};

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(q * double(v.size() - 1))];
}

int64_t now_ns() { return client::monotonic_now_ns(); }

// The CPUs the frame sender may use: the process's CPUs without the client loop's (--client-cpu),
// so that the sender and its ZeroMQ I/O thread, whose socket writes copy 0.6 MB frames in the
// kernel, never share the client's CPU. Empty: no restriction.
std::optional<cpu_set_t> g_sender_cpus;

Run measure(client::ServiceClient& c, const client::RealtimeSet& set, const std::vector<Frame>& frames,
            double frame_rate_hz, double seconds) {
  Run run;
  run.frame_rate_hz = frame_rate_hz;
  std::atomic<bool> done{false};
  std::thread sender([&] {
    if (g_sender_cpus) pthread_setaffinity_np(pthread_self(), sizeof(cpu_set_t), &*g_sender_cpus);
    // Its own client: a ServiceClient is one thread's (ZeroMQ sockets are).
    client::ServiceClientOptions o;
    o.control_endpoint = c.control_endpoint();
    o.ingest_endpoint = c.ingest_endpoint();
    o.ingest_queue_frames = 2;
    client::ServiceClient feeder(o);
    const auto period = std::chrono::nanoseconds(static_cast<int64_t>(1e9 / frame_rate_hz));
    auto next = std::chrono::steady_clock::now();
    uint64_t k = 0;
    while (!done.load()) {
      Frame f = frames[k % frames.size()];
      f.header.frame_seq = ++k;
      f.header.stamp_ns = now_ns();
      feeder.send_frame(f.header, f.pixels);
      next += period;
      std::this_thread::sleep_until(next);
    }
  });
  // Latency of pose k = the service's computed_ns of k's result − the time k was written (one
  // CLOCK_MONOTONIC for both processes): the moment that pose's result became readable, measured
  // without a spinning reader (which would take a core from the service on a small machine). The
  // loop is a controller's: at each 1 kHz tick read the newest result (never waits), then write
  // the next pose, then sleep to the next tick.
  constexpr size_t kRing = 1 << 16;
  std::vector<int64_t> written_ns(kRing, 0);
  std::vector<double> latency_us;
  latency_us.reserve(static_cast<size_t>(seconds * 1000) + 16);
  timespec next{};
  clock_gettime(CLOCK_MONOTONIC, &next);
  const int64_t end_ns = now_ns() + static_cast<int64_t>(seconds * 1e9);
  uint64_t tick = 0, last_seen = 0, first_seq = 0;
  client::Result r;
  while (now_ns() < end_ns) {
    const int64_t r0 = now_ns();
    set.read_latest(r);
    const int64_t r1 = now_ns();
    run.longest_read_us = std::max(run.longest_read_us, double(r1 - r0) * 1e-3);
    if (r.ok() && first_seq != 0 && r.pose_seq > last_seen && r.pose_seq >= first_seq) {
      const double us = double(r.computed_ns - written_ns[r.pose_seq % kRing]) * 1e-3;
      latency_us.push_back(us);
      ++run.answered;
      if (us > 1000.0) ++run.missed_deadlines;                             // readable only after the next tick's write
      if (last_seen != 0) run.not_answered += r.pose_seq - last_seen - 1;  // superseded, never computed
      last_seen = r.pose_seq;
    }
    const double phase = 2 * M_PI * double(tick++) / 2000.0;  // a 2 s circle of 2 cm radius
    const Eigen::Vector3d t(0.02 * std::cos(phase), 0.02 * std::sin(phase), 0.12);
    const int64_t t0 = now_ns();
    const uint64_t seq = set.write_pose(t, Eigen::Vector4d(0, 0, 0, 1), t0);
    const int64_t t1 = now_ns();
    written_ns[seq % kRing] = t0;
    if (first_seq == 0) first_seq = seq;
    run.longest_write_us = std::max(run.longest_write_us, double(t1 - t0) * 1e-3);
    ++run.poses;
    next.tv_nsec += 1'000'000;
    if (next.tv_nsec >= 1'000'000'000) {
      next.tv_nsec -= 1'000'000'000;
      ++next.tv_sec;
    }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
  }
  done.store(true);
  sender.join();
  run.missed_deadlines += run.not_answered;  // a superseded pose never had a result in time
  run.p50_us = percentile(latency_us, 0.5);
  run.p99_us = percentile(latency_us, 0.99);
  run.p999_us = percentile(latency_us, 0.999);
  run.max_us = latency_us.empty() ? 0 : *std::max_element(latency_us.begin(), latency_us.end());
  run.service_status = c.status();
  return run;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app("bench_service: 1 kHz pose → result latency of forcefield serve while frames arrive");
  std::string binary = FORCEFIELD_BINARY;
  int resolution = 512, points = 16, n = 15, step = 2, rt_priority = 0;
  double seconds = 60;
  std::vector<double> rates{30, 300};
  std::string out_dir = "bench_service_out";
  std::string scene = std::string(FORCEFIELD_SOURCE_DIR) + "/host/scenes/paper_cylinder.json";
  app.add_option("--forcefield", binary, "the forcefield program");
  app.add_option("--resolution", resolution, "volume N³ voxels over 1.2 m");
  app.add_option("--seconds", seconds, "seconds per frame rate");
  app.add_option("--frame-rates", rates, "frame rates to measure, Hz")->delimiter(',');
  app.add_option("--points", points, "control points (≤ 64)");
  app.add_option("--n", n, "neighbourhood size n");
  app.add_option("--step", step, "step s");
  app.add_option("--rt-priority", rt_priority, "the service's --rt-priority (0: normal scheduling)");
  int rt_cpu = -1, client_cpu = -1;
  app.add_option("--rt-cpu", rt_cpu, "the service's --rt-cpu (-1: none)");
  app.add_option("--client-cpu", client_cpu, "CPU the 1 kHz client loop is pinned to (-1: not pinned)");
  app.add_option("--scene", scene, "scene file rendered into the frames streamed");
  app.add_option("--out", out_dir, "folder for results.json and the service's log");
  CLI11_PARSE(app, argc, argv);

  fs::create_directories(out_dir);
  const std::string runtime = (fs::absolute(out_dir) / "runtime").string();
  fs::create_directories(runtime);
  fs::permissions(runtime, fs::perms::owner_all, fs::perm_options::replace);
  const fs::path dataset = fs::absolute(out_dir) / "dataset";
  std::printf("bench_service: rendering %s ...\n", scene.c_str());
  if (!fs::exists(dataset / "depth.txt") &&
      run_and_wait({binary, "render", "--scene", scene, "--out", dataset.string()}, runtime,
                   fs::path(out_dir) / "render.log") != 0) {
    std::fprintf(stderr, "bench_service: render failed, see %s/render.log\n", out_dir.c_str());
    return 1;
  }
  const std::vector<Frame> frames = load_frames(dataset);
  const std::string name = "bench-" + std::to_string(getpid());
  std::vector<std::string> serve{binary,
                                 "serve",
                                 "--name",
                                 name,
                                 "--quiet",
                                 "--resolution",
                                 std::to_string(resolution),
                                 "--size-m",
                                 "1.2",
                                 "--min-corner-m",
                                 "-0.6,-0.6,-0.2",
                                 "--n",
                                 std::to_string(n),
                                 "--step",
                                 std::to_string(step),
                                 "--rt-priority",
                                 std::to_string(rt_priority),
                                 "--rt-cpu",
                                 std::to_string(rt_cpu)};
  std::printf("bench_service: starting the service (%d³ voxels) ...\n", resolution);
  const pid_t service = spawn(serve, runtime, fs::path(out_dir) / "serve.log");
  setenv("XDG_RUNTIME_DIR", runtime.c_str(), 1);
  client::ServiceClientOptions o;
  o.name = name;
  o.reply_timeout_ms = 120'000;
  o.ingest_queue_frames = 2;
  std::optional<client::ServiceClient> c;
  for (int attempt = 0; attempt < 600 && !c; ++attempt) {
    try {
      client::ServiceClient probe(o);
      probe.status();
      c.emplace(o);
    } catch (const Error&) {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  }
  if (!c) {
    std::fprintf(stderr, "bench_service: the service did not start, see %s/serve.log\n", out_dir.c_str());
    kill(service, SIGKILL);
    return 1;
  }
  std::vector<Eigen::Vector3d> p_L;
  for (int i = 0; i < points; ++i) {  // a ring of points 3 cm around the link origin
    const double a = 2 * M_PI * i / points;
    p_L.emplace_back(0.03 * std::cos(a), 0.03 * std::sin(a), 0.01 * (i % 3));
  }
  const client::RealtimeSet set = c->register_set("bench", p_L);
  if (rt_priority > 0) {
    // The 1 kHz loop as a real-time controller runs it: SCHED_FIFO, one below the service's thread.
    sched_param param{};
    param.sched_priority = std::max(1, rt_priority - 1);
    if (pthread_setschedparam(pthread_self(), SCHED_FIFO, &param) != 0) {
      std::fprintf(stderr, "bench_service: warning: cannot make the client loop SCHED_FIFO; it runs normally\n");
    }
  }
  if (client_cpu >= 0) {
    cpu_set_t others;
    CPU_ZERO(&others);
    sched_getaffinity(0, sizeof(others), &others);
    CPU_CLR(client_cpu, &others);
    if (CPU_COUNT(&others) > 0) g_sender_cpus = others;
    cpu_set_t only;
    CPU_ZERO(&only);
    CPU_SET(client_cpu, &only);
    if (pthread_setaffinity_np(pthread_self(), sizeof(only), &only) != 0) {
      std::fprintf(stderr, "bench_service: warning: cannot pin the client loop to CPU %d\n", client_cpu);
    }
  }
  // Warm the map: a few frames integrated before measuring.
  for (size_t f = 0; f < std::min<size_t>(5, frames.size()); ++f) {
    c->send_frame(frames[f].header, frames[f].pixels);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
  }
  nlohmann::json results = nlohmann::json::array();
  for (const double rate : rates) {
    std::printf("bench_service: %.0f s at %.0f frames/s, %d points, n = %d, s = %d ...\n", seconds, rate, points, n,
                step);
    std::fflush(stdout);
    const Run r = measure(*c, set, frames, rate, seconds);
    std::printf(
        "  poses %llu, answered %llu, superseded %llu, later than 1 ms (or superseded) %llu; latency p50 %.1f, "
        "p99 %.1f, p99.9 %.1f, max %.1f us; longest read %.2f us, longest write %.2f us; frames integrated %s, "
        "dropped %s\n",
        (unsigned long long)r.poses, (unsigned long long)r.answered, (unsigned long long)r.not_answered,
        (unsigned long long)r.missed_deadlines, r.p50_us, r.p99_us, r.p999_us, r.max_us, r.longest_read_us,
        r.longest_write_us, r.service_status["frames"]["integrated"].dump().c_str(),
        r.service_status["frames"]["dropped"].dump().c_str());
    std::fflush(stdout);
    results.push_back({{"frame_rate_hz", rate},
                       {"seconds", seconds},
                       {"poses", r.poses},
                       {"answered", r.answered},
                       {"superseded", r.not_answered},
                       {"missed_deadlines", r.missed_deadlines},
                       {"latency_us", {{"p50", r.p50_us}, {"p99", r.p99_us}, {"p999", r.p999_us}, {"max", r.max_us}}},
                       {"longest_read_us", r.longest_read_us},
                       {"longest_write_us", r.longest_write_us},
                       {"service", r.service_status}});
  }
  c->stop();
  int status = 0;
  waitpid(service, &status, 0);
  const nlohmann::json report{{"resolution", resolution},
                              {"points", points},
                              {"n", n},
                              {"step", step},
                              {"rt_priority", rt_priority},
                              {"rt_cpu", rt_cpu},
                              {"client_cpu", client_cpu},
                              {"runs", results}};
  std::ofstream(fs::path(out_dir) / "results.json") << report.dump(2) << '\n';
  std::printf("bench_service: wrote %s/results.json\n", out_dir.c_str());
  return 0;
}
