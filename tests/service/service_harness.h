#pragma once
// Test harness of the service tests: `forcefield serve` started as a separate process in a private
// runtime folder, a small rendered dataset, and helpers to stream it and read the results.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "client/realtime_client.h"
#include "client/service_client.h"
#include "dataset/tum_dataset.h"
#include "protocol/frame_message.h"

namespace forcefield::service_test {

namespace fs = std::filesystem;

/// How long a test waits for the service to do something it must do (start, integrate a frame,
/// answer): generous, as the sanitizer builds run several times slower.
inline constexpr auto kServiceWait = std::chrono::seconds(60);

/// A fresh folder under the build's temporary directory, removed at destruction.
class TempDir {
 public:
  explicit TempDir(const std::string& tag) {
    std::string pattern = (fs::temp_directory_path() / ("ff-" + tag + "-XXXXXX")).string();
    if (::mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
    ::chmod(path_.c_str(), 0700);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

/// Runs `argv` (argv[0] the program) with extra environment entries, output to `log`; returns the pid.
inline pid_t spawn(const std::vector<std::string>& argv, const std::vector<std::string>& extra_env,
                   const fs::path& log) {
  std::vector<std::string> env_strings;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry(*e);
    bool overridden = false;  // an extra entry replaces the inherited one of the same name
    for (const std::string& x : extra_env)
      overridden = overridden || entry.substr(0, entry.find('=')) == x.substr(0, x.find('='));
    if (!overridden) env_strings.push_back(entry);
  }
  for (const std::string& e : extra_env) env_strings.push_back(e);
  std::vector<char*> envp, args;
  for (std::string& e : env_strings) envp.push_back(e.data());
  envp.push_back(nullptr);
  std::vector<std::string> argv_copy = argv;
  for (std::string& a : argv_copy) args.push_back(a.data());
  args.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, args[0], &actions, nullptr, args.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw std::runtime_error("posix_spawn " + argv[0] + " failed");
  return pid;
}

/// Waits for `pid` at most `timeout`; the exit status (or 128 + signal), nullopt on timeout.
inline std::optional<int> wait_exit(pid_t pid, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    int status = 0;
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    if (r == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    if (std::chrono::steady_clock::now() > deadline) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

inline std::string read_file(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// The forcefield program (CMake passes its path).
inline std::string forcefield_binary() { return FORCEFIELD_BINARY; }

/// Runs forcefield with `args`; returns the exit status, output in `log`.
inline int run_forcefield(const std::vector<std::string>& args, const fs::path& runtime, const fs::path& log) {
  std::vector<std::string> argv{forcefield_binary()};
  argv.insert(argv.end(), args.begin(), args.end());
  const pid_t pid = spawn(argv, {"XDG_RUNTIME_DIR=" + runtime.string()}, log);
  const std::optional<int> rc = wait_exit(pid, std::chrono::minutes(5));
  if (!rc) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, nullptr, 0);
    return -1;
  }
  return *rc;
}

/// `forcefield serve` as a child process, in its own runtime folder (XDG_RUNTIME_DIR).
class ServiceProcess {
 public:
  ServiceProcess(const fs::path& runtime, const std::string& name, std::vector<std::string> extra_args,
                 const fs::path& log, std::vector<std::string> extra_env = {})
      : runtime_(runtime), name_(name), log_(log) {
    for (size_t i = 0; i + 1 < extra_args.size(); ++i) {
      if (extra_args[i] == "--control") control_ = extra_args[i + 1];
    }
    std::vector<std::string> argv{forcefield_binary(), "serve", "--name", name, "--quiet"};
    argv.insert(argv.end(), extra_args.begin(), extra_args.end());
    // The Khronos validation layer on: the service fails its exit (status 1) on any message.
    extra_env.push_back("XDG_RUNTIME_DIR=" + runtime.string());
    extra_env.push_back("FORCEFIELD_VALIDATION=1");
    pid_ = spawn(argv, extra_env, log);
  }
  /// Stops the service if it still runs (SIGTERM, then SIGKILL after the wait) and removes its
  /// segment should a killed service have left it behind.
  ~ServiceProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGTERM);
      if (!wait_exit(pid_, std::chrono::seconds(30))) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, nullptr, 0);
      }
    }
    ::shm_unlink(("/forcefield-" + std::to_string(::getuid()) + "-" + name_).c_str());
  }
  pid_t pid() const { return pid_; }
  const fs::path& log() const { return log_; }

  /// A client of this service (its runtime folder set for the client library too).
  client::ServiceClient client(int reply_timeout_ms = 5000) const {
    ::setenv("XDG_RUNTIME_DIR", runtime_.c_str(), 1);
    client::ServiceClientOptions o;
    o.name = name_;
    o.control_endpoint = control_;
    o.reply_timeout_ms = reply_timeout_ms;
    o.ingest_queue_frames = 1000;
    return client::ServiceClient(o);
  }

  /// Waits until the service answers status (it prints where it listens only once it can).
  void wait_ready() {
    const auto deadline = std::chrono::steady_clock::now() + kServiceWait;
    while (std::chrono::steady_clock::now() < deadline) {
      if (exited()) FAIL() << "the service exited during start-up:\n" << read_file(log_);
      try {
        client(500).status();
        return;
      } catch (const Error&) {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
    }
    FAIL() << "the service did not answer within the wait:\n" << read_file(log_);
  }

  bool exited() {
    if (pid_ <= 0) return true;
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      pid_ = -1;
      return true;
    }
    return false;
  }
  /// Waits for the exit (after a `stop` request); the exit status, nullopt on timeout.
  std::optional<int> wait_for_exit(std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
    if (pid_ <= 0) return exit_status_;
    const std::optional<int> rc = wait_exit(pid_, timeout);
    if (rc) {
      pid_ = -1;
      exit_status_ = *rc;
    }
    return rc;
  }
  /// Sends `signal` and waits for the exit; the exit status.
  std::optional<int> stop_with(int signal, std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
    if (pid_ <= 0) return exit_status_;
    ::kill(pid_, signal);
    const std::optional<int> rc = wait_exit(pid_, timeout);
    if (rc) {
      pid_ = -1;
      exit_status_ = *rc;
    }
    return rc;
  }

 private:
  fs::path runtime_;
  std::string name_;
  fs::path log_;
  std::optional<std::string> control_;  // --control when given
  pid_t pid_ = -1;
  std::optional<int> exit_status_;
};

/// The service tests' scene: a box and a sphere on a plane, 30 poses on an arc, 160×120 pixels,
/// noise-free (written as a scene file and rendered by `forcefield render`).
inline std::string test_scene_json(int frames = 30) {
  return R"({
  "solids": [
    {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]},
    {"type": "box", "center": [0.05, 0.0, 0.04], "size": [0.08, 0.06, 0.08]},
    {"type": "sphere", "center": [-0.06, 0.03, 0.03], "radius": 0.03}
  ],
  "camera": {"width": 160, "height": 120, "fx": 150, "fy": 150, "cx": 79.5, "cy": 59.5,
             "min_depth_m": 0.1, "max_depth_m": 3.0},
  "trajectory": {"type": "orbit", "center": [0, 0, 0.04], "radius_m": 0.45, "height_m": 0.30,
                 "start_deg": -150, "end_deg": -30, "frames": )" +
         std::to_string(frames) + R"(},
  "noise": {"model": "none"}
})";
}

/// The volume options both `serve` and `fuse` get in the tests (a 64³ volume around the scene), with
/// serve's default forgetting given to both (fuse does not forget by default): the service's volume
/// then equals `fuse` of the same frames with forgetting on.
inline std::vector<std::string> test_volume_args() {
  return {"--resolution",   "64",   "--size-m",      "0.32", "--min-corner-m",        "-0.16,-0.16,-0.04",
          "--truncation-m", "0.03", "--forget-rate", "0.5",  "--forget-threshold-mu", "0.5"};
}

/// Renders the test scene into `dir` with `forcefield render`.
inline void render_dataset(const fs::path& dir, const fs::path& runtime, int frames = 30) {
  const fs::path scene = dir.parent_path() / (dir.filename().string() + "-scene.json");
  std::ofstream(scene) << test_scene_json(frames);
  const int rc = run_forcefield({"render", "--scene", scene.string(), "--out", dir.string()}, runtime,
                                dir.parent_path() / "render.log");
  ASSERT_EQ(rc, 0) << read_file(dir.parent_path() / "render.log");
}

/// One dataset frame as a wire message: 16UC1 raw millimetres (as the PNG holds them) when
/// `as_u16`, else 32FC1 metres exactly as `fuse` converts the PNG.
struct WireFrame {
  protocol::FrameHeader header;
  std::vector<std::byte> pixels;
};

inline WireFrame wire_frame(const TumDataset& dataset, size_t f, bool as_u16) {
  const DatasetFrame& frame = dataset.frames[f];
  const CameraInfo& cam = dataset.camera;
  WireFrame w;
  protocol::FrameHeader& h = w.header;
  h.camera_id = 0;
  h.frame_seq = f + 1;
  h.stamp_ns = static_cast<int64_t>(std::llround(frame.timestamp_s * 1e9));
  h.width_px = static_cast<uint32_t>(cam.K.width);
  h.height_px = static_cast<uint32_t>(cam.K.height);
  h.fx_px = cam.K.fx;
  h.fy_px = cam.K.fy;
  h.cx_px = cam.K.cx;
  h.cy_px = cam.K.cy;
  h.min_depth_m = cam.min_depth_m.value_or(0.0);
  h.max_depth_m = cam.max_depth_m.value_or(10.0);
  h.t_W_C_m = frame.T_W_C.topRightCorner<3, 1>();
  const Eigen::Quaterniond q(Eigen::Matrix3d(frame.T_W_C.topLeftCorner<3, 3>()));
  h.q_W_C_xyzw = Eigen::Vector4d(q.x(), q.y(), q.z(), q.w());
  if (as_u16) {
    const cv::Mat raw = cv::imread(frame.depth_path.string(), cv::IMREAD_ANYDEPTH);
    h.encoding = protocol::DepthEncoding::k16UC1;
    h.depth_scale = cam.depth_scale;
    w.pixels.resize(raw.total() * 2);
    std::memcpy(w.pixels.data(), raw.data, w.pixels.size());
  } else {
    const DepthImage depth = load_depth_png(frame.depth_path, cam.depth_scale, &cam.K);
    h.encoding = protocol::DepthEncoding::k32FC1;
    h.depth_scale = 0;
    w.pixels.resize(depth.depth_m.size() * 4);
    std::memcpy(w.pixels.data(), depth.depth_m.data(), w.pixels.size());
  }
  return w;
}

/// Polls status until frames.integrated reaches `frames` (or the wait ends); returns the status.
inline nlohmann::json wait_integrated(client::ServiceClient& c, uint64_t frames) {
  const auto deadline = std::chrono::steady_clock::now() + kServiceWait;
  nlohmann::json s;
  while (std::chrono::steady_clock::now() < deadline) {
    s = c.status();
    if (s["frames"]["integrated"].get<uint64_t>() >= frames) return s;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ADD_FAILURE() << "frames integrated stayed at " << s["frames"]["integrated"] << " < " << frames;
  return s;
}

/// Streams every frame of `dataset`, one at a time (each integrated before the next is sent, so
/// none is dropped and the volume equals `fuse` of the same frames); alternates 16UC1 and 32FC1.
inline void stream_all(client::ServiceClient& c, const TumDataset& dataset) {
  for (size_t f = 0; f < dataset.frames.size(); ++f) {
    const WireFrame w = wire_frame(dataset, f, f % 2 == 0);
    const auto before = c.status()["frames"]["integrated"].get<uint64_t>();
    const auto deadline = std::chrono::steady_clock::now() + kServiceWait;
    while (!c.send_frame(w.header, w.pixels)) {
      ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "the ingest plane never took frame " << f;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    wait_integrated(c, before + 1);
  }
}

/// Writes a pose and waits for its result (Wake::kIfSleeping), at most `timeout`.
inline client::Result pose_result(const client::RealtimeSet& set, const Eigen::Isometry3d& T_W_L,
                                  std::chrono::milliseconds timeout = std::chrono::seconds(10)) {
  const Eigen::Quaterniond q(T_W_L.linear());
  const uint64_t seq =
      set.write_pose(T_W_L.translation(), Eigen::Vector4d(q.x(), q.y(), q.z(), q.w()), client::monotonic_now_ns());
  client::Result r;
  EXPECT_GT(seq, 0u) << "the set is not registered";
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (set.wait_result(seq, 100'000, r) && r.pose_seq >= seq) return r;
  }
  ADD_FAILURE() << "no result for pose " << seq << " within the wait (last status " << client::to_string(r.status)
                << ")";
  return r;
}

}  // namespace forcefield::service_test
