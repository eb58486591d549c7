#include "service/service.h"

#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <functional>
#include <future>
#include <mutex>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <zmq.hpp>

#include "control/panda.h"
#include "dataset/joints.h"
#include "dataset/tum_dataset.h"
#include "dataset/volume_io.h"
#include "forcefield/depth_mask.h"
#include "forcefield/error.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "forcefield/validation.h"
#include "protocol/control_message.h"
#include "protocol/frame_message.h"
#include "service/frame_mailbox.h"
#include "service/latency_histogram.h"
#include "service/realtime_plane.h"
#include "util/output_dir.h"
#include "util/progress.h"

namespace forcefield::service {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

// Refusals the ingest plane counts besides the decoder's reasons.
enum class IngestRefusal : size_t { kTooLarge, kTooManyCameras, kIntegration, kJointStateMismatch, kCount };
const char* to_string(IngestRefusal r) {
  switch (r) {
    case IngestRefusal::kTooLarge: return "too_large_for_service";
    case IngestRefusal::kTooManyCameras: return "too_many_cameras";
    case IngestRefusal::kIntegration: return "integration_refused";
    case IngestRefusal::kJointStateMismatch: return "joint_state_mismatch";
    case IngestRefusal::kCount: break;
  }
  return "unknown";
}

// The service's name of a decoder reason: the doc's snake_case names.
std::string reason_name(protocol::RejectReason r) { return protocol::to_string(r); }

// Holds `path` locked (flock, exclusive) for the service's life: a second service with the same
// name finds it locked and stops with a clear error before touching the endpoints, which ZeroMQ
// would otherwise silently take over (its ipc:// bind unlinks an existing socket file).
class NameLock {
 public:
  explicit NameLock(const std::filesystem::path& path) {
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
    if (fd_ < 0) {
      throw Error(ErrorCode::kIo, "cannot open the service lock file " + path.string() + ": " + std::strerror(errno));
    }
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      char pid_text[32] = {};
      const ssize_t n = ::pread(fd_, pid_text, sizeof(pid_text) - 1, 0);
      ::close(fd_);
      fd_ = -1;
      throw Error(ErrorCode::kIo, "another forcefield service already runs under this name (lock " + path.string() +
                                      (n > 0 ? ", pid " + std::string(pid_text, static_cast<size_t>(n)) : "") +
                                      "); stop it first or choose another --name");
    }
    const std::string pid = std::to_string(::getpid());
    if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
      // The pid is informative only; the lock is what matters.
    }
  }
  ~NameLock() {
    if (fd_ >= 0) ::close(fd_);  // releases the lock; the file stays (removing it would race a newcomer)
  }
  NameLock(const NameLock&) = delete;
  NameLock& operator=(const NameLock&) = delete;

 private:
  int fd_ = -1;
};

void bind_or_throw(zmq::socket_t& socket, const std::string& endpoint, const char* plane) {
  try {
    socket.bind(endpoint);
  } catch (const zmq::error_t& e) {
    throw Error(ErrorCode::kIo, std::string("cannot bind the ") + plane + " plane to " + endpoint + ": " + e.what() +
                                    (e.num() == EADDRINUSE ? " (another process listens there)" : ""));
  }
}

json force_params_json(const ForceParams& p, double wrench_max) {
  return {{"n", p.n},
          {"step", p.step},
          {"sigma_samples", p.sigma_samples},
          {"min_observed_fraction", p.min_observed_fraction},
          {"f_max", p.f_max},
          {"clamp", p.clamp == ForceClamp::kHard ? "hard" : "tanh"},
          {"distance", p.distance == DistanceSampling::kNearest ? "nearest" : "trilinear"},
          {"fill", p.fill == FillRule::kNearestSource ? "nearest"
                   : p.fill == FillRule::kMinArrival  ? "arrival"
                                                      : "plane"},
          {"truncated_unobserved", p.truncated_as_unobserved},
          {"wrench_max", wrench_max}};
}

json volume_json(const VolumeConfig& c) {
  return {{"dims", {c.dims[0], c.dims[1], c.dims[2]}},
          {"voxel_size_m", c.voxel_size_m},
          {"min_corner_m", {c.min_corner_m.x(), c.min_corner_m.y(), c.min_corner_m.z()}},
          {"truncation_m", c.truncation_distance_m},
          {"merge", to_string(c.merge)},
          {"exp_n", c.exp_n},
          {"max_weight", c.max_weight},
          {"storage", to_string(c.storage)}};
}

// Integration times of the last frames, for status percentiles (integration thread writes, the
// control thread reads; a mutex, as neither is real-time).
class TimingWindow {
 public:
  void add(double ms) {
    std::lock_guard lock(mutex_);
    if (values_.size() < kWindow) {
      values_.push_back(ms);
    } else {
      values_[next_] = ms;
    }
    next_ = (next_ + 1) % kWindow;
    last_ = ms;
  }
  json summary() const {
    std::vector<double> v;
    double last = 0;
    {
      std::lock_guard lock(mutex_);
      v = values_;
      last = last_;
    }
    if (v.empty()) return {{"count", 0}};
    std::sort(v.begin(), v.end());
    auto at = [&](double q) { return v[static_cast<size_t>(q * double(v.size() - 1))]; };
    return {{"count", v.size()}, {"last", last}, {"p50", at(0.5)}, {"p99", at(0.99)}, {"max", v.back()}};
  }

 private:
  static constexpr size_t kWindow = 1024;
  mutable std::mutex mutex_;
  std::vector<double> values_;
  size_t next_ = 0;
  double last_ = 0;
};

uint64_t resident_bytes() {
  FILE* f = std::fopen("/proc/self/statm", "r");
  if (f == nullptr) return 0;
  unsigned long long pages_total = 0, pages_resident = 0;
  const int n = std::fscanf(f, "%llu %llu", &pages_total, &pages_resident);
  std::fclose(f);
  return n == 2 ? pages_resident * static_cast<uint64_t>(::sysconf(_SC_PAGESIZE)) : 0;
}

}  // namespace

// --rt-cpu: takes `cpu` out of the calling thread's affinity before any other thread exists, so
// that every thread created later (the driver's, ZeroMQ's, the service's) inherits the mask
// without it; the real-time thread then moves itself onto `cpu` alone. Throws Error unless `cpu`
// is one of the CPUs this process may use and at least one other remains.
class CpuReservation {
 public:
  explicit CpuReservation(int cpu) : cpu_(cpu) {
    if (cpu < 0) return;
    cpu_set_t allowed;
    CPU_ZERO(&allowed);
    if (sched_getaffinity(0, sizeof(allowed), &allowed) != 0) {
      throw Error(ErrorCode::kInvalidArgument, std::string("--rt-cpu: sched_getaffinity: ") + std::strerror(errno));
    }
    if (cpu >= CPU_SETSIZE || !CPU_ISSET(cpu, &allowed)) {
      throw Error(ErrorCode::kInvalidArgument, "--rt-cpu " + std::to_string(cpu) +
                                                   ": this process may not run on that CPU (it may use " +
                                                   describe(allowed) + ")");
    }
    if (CPU_COUNT(&allowed) < 2) {
      throw Error(ErrorCode::kInvalidArgument, "--rt-cpu " + std::to_string(cpu) +
                                                   ": it is the only CPU this process may use; the other threads "
                                                   "need one more");
    }
    CPU_CLR(cpu, &allowed);
    if (sched_setaffinity(0, sizeof(allowed), &allowed) != 0) {
      throw Error(ErrorCode::kInvalidArgument, std::string("--rt-cpu: sched_setaffinity: ") + std::strerror(errno));
    }
    others_ = describe(allowed);
  }
  int cpu() const noexcept { return cpu_; }
  const std::string& others() const noexcept { return others_; }

  /// Takes cpu() out of the affinity of every thread of the process except `keep` (the force
  /// thread's tid); returns how many threads it moved. Needed beyond the inherited mask because a
  /// driver may widen its own threads' masks: Mesa starts its shader disk-cache thread with
  /// UTIL_QUEUE_INIT_SET_FULL_THREAD_AFFINITY, i.e. on every CPU. The service sweeps once when
  /// every thread has started and then every second (a thread a driver starts later runs at most
  /// that long on the reserved CPU).
  int confine_others(pid_t keep) const {
    if (cpu_ < 0) return 0;
    int moved = 0;
    std::error_code ec;
    for (const auto& task : std::filesystem::directory_iterator("/proc/self/task", ec)) {
      const pid_t tid = static_cast<pid_t>(std::atoi(task.path().filename().c_str()));
      if (tid <= 0 || tid == keep) continue;
      cpu_set_t mask;
      CPU_ZERO(&mask);
      if (sched_getaffinity(tid, sizeof(mask), &mask) != 0 || !CPU_ISSET(cpu_, &mask)) continue;
      CPU_CLR(cpu_, &mask);
      if (CPU_COUNT(&mask) == 0) continue;  // cannot happen: every mask is within the process's CPUs
      if (sched_setaffinity(tid, sizeof(mask), &mask) == 0) ++moved;
    }
    return moved;
  }

  static std::string describe(const cpu_set_t& set) {
    std::string out;
    for (int c = 0; c < CPU_SETSIZE; ++c) {
      if (!CPU_ISSET(c, &set)) continue;
      if (!out.empty()) out += ',';
      out += std::to_string(c);
    }
    return out;
  }

 private:
  int cpu_ = -1;
  std::string others_;
};

struct Service::Impl {
  ServiceOptions options;
  std::atomic<bool>& stop_requested;
  const int64_t started_ns = monotonic_ns();
  NameLock name_lock;
  // Before the engine: the driver starts its threads when the device is created.
  CpuReservation cpu_reservation;
  std::atomic<pid_t> realtime_tid{0};  // the force thread's tid once it runs (for --rt-cpu's sweeps)

  // Owned by the integration thread once run() starts (constructed before any thread exists).
  Engine engine;
  std::unique_ptr<TsdfVolume> volume;
  std::unique_ptr<ProjectiveIntegrator> integrator;
  // The self-filter (--robot): the mask pass and the arm's kinematics, used by the integration
  // thread only; the replay's dataset and the joint state of each of its frames (constructor).
  std::unique_ptr<DepthMasker> masker;
  control::PandaKinematics kinematics;
  std::optional<TumDataset> replay_dataset;
  std::vector<std::vector<double>> replay_q_rad;  // per replay frame, with --robot
  // Frames the loaded volume held (--load): the engine counts frames since its last write/reset,
  // the service reports them on top. Written by the integration thread (reset), read by any.
  std::atomic<int64_t> frames_base{0};

  zmq::context_t zmq_context{1};
  zmq::socket_t ingest{zmq_context, zmq::socket_type::pull};  // ingest thread
  zmq::socket_t control{zmq_context, zmq::socket_type::rep};  // control thread
  FrameMailbox mailbox;

  // Volume tasks the control thread hands to the integration thread (reset, save).
  std::mutex task_mutex;
  std::deque<std::packaged_task<json()>> tasks;
  std::atomic<bool> integration_exited{false};
  std::atomic<int64_t> map_updated_ns{0};  // integration thread: when the newest frame completed

  // Force parameters: the control thread writes under params_mutex and bumps params_version; the
  // real-time thread try_locks to copy them when the version changed (it never waits on the lock).
  std::mutex params_mutex;
  ForceParams force_params;
  double wrench_max = 100.0;
  std::atomic<uint64_t> params_version{0};

  // Statistics: relaxed atomics, one writer each (named), read by the control thread.
  std::atomic<uint64_t> frames_received{0};    // ingest + replay
  std::atomic<uint64_t> frames_integrated{0};  // integration
  std::atomic<uint64_t> frames_dropped{0};     // ingest + replay (newest wins)
  std::atomic<uint64_t> frames_masked{0};      // integration: frames the self-filter masked
  std::atomic<uint64_t> masked_pixels{0};      // integration: pixels on or near the robot, in all
  std::array<std::atomic<uint64_t>, static_cast<size_t>(protocol::RejectReason::kCount)> rejected{};
  std::array<std::atomic<uint64_t>, static_cast<size_t>(IngestRefusal::kCount)> refused{};
  std::atomic<uint64_t> control_requests{0}, control_rejected{0};
  TimingWindow integration_ms;
  LatencyHistogram query_latency;  // real-time thread: pose seen → result published

  std::unique_ptr<RealtimePlane> realtime;

  Impl(ServiceOptions o, std::atomic<bool>& stop)
      : options(std::move(o)),
        stop_requested(stop),
        name_lock(options.lock_file),
        cpu_reservation(options.rt_cpu),
        engine(options.engine) {
    force_params = options.force;
    wrench_max = options.wrench_max;
    validate(force_params);
    IntegrationParams forgetting;
    forgetting.forget_rate = options.forget_rate;
    forgetting.forget_threshold_mu = options.forget_threshold_mu;
    forgetting.forget_came = options.forget_came;
    validate(forgetting);  // throws Error{kInvalidArgument} naming forget_rate before anything starts
    int64_t frames = 0;
    if (options.load_dir) {
      VolumeFile file = read_volume_dir(*options.load_dir);
      options.volume = file.config;
      volume = std::make_unique<TsdfVolume>(engine, file.config);
      volume->write(file.data);
      frames = file.frames;
      std::printf("serve: loaded %s (%lld frames)\n", options.load_dir->string().c_str(), (long long)file.frames);
    } else {
      volume = std::make_unique<TsdfVolume>(engine, options.volume);
    }
    // A ring of 2 frame slots: the upload of frame k + 1 overlaps the device's work on frame k.
    integrator = std::make_unique<ProjectiveIntegrator>(engine, *volume);
    if (options.robot) {
      if (!(std::isfinite(options.robot->margin_m) && options.robot->margin_m >= 0.0)) {
        throw Error(ErrorCode::kInvalidArgument, "--robot-margin-m must be finite and >= 0 metres");
      }
      // Poses the body once: a body that names no Panda link, or a bad radius, fails here.
      (void)control::posed_body_W(options.robot->body, kinematics, control::panda_ready_q(), options.robot->T_W_B);
      masker = std::make_unique<DepthMasker>(engine);
    }
    if (options.replay) load_replay();
    frames_base.store(frames);
    frames_integrated.store(static_cast<uint64_t>(frames));

    // Bounded before anything is buffered: a message over the largest frame this service takes
    // is dropped by ZeroMQ itself; at most kIngestHwm messages wait per sender.
    const auto max_frame_bytes = static_cast<int64_t>(protocol::kFrameHeaderBytes + 8 * protocol::kMaxFrameJoints +
                                                      options.max_frame_pixels * 4);
    ingest.set(zmq::sockopt::maxmsgsize, max_frame_bytes);
    ingest.set(zmq::sockopt::rcvhwm, kIngestHwm);
    ingest.set(zmq::sockopt::linger, 0);
    control.set(zmq::sockopt::maxmsgsize, static_cast<int64_t>(protocol::kMaxControlRequestBytes));
    control.set(zmq::sockopt::linger, 0);
    bind_or_throw(ingest, options.ingest_endpoint, "ingest");
    bind_or_throw(control, options.control_endpoint, "control");
    realtime = std::make_unique<RealtimePlane>(options.segment_name, options.stale_after_ns);
  }

  static constexpr int kIngestHwm = 2;

  // ---- ingest thread ------------------------------------------------------------------------

  void ingest_loop() {
    zmq::pollitem_t item{static_cast<void*>(ingest), 0, ZMQ_POLLIN, 0};
    while (!stop_requested.load(std::memory_order_relaxed)) {
      if (zmq::poll(&item, 1, std::chrono::milliseconds(100)) <= 0) continue;
      zmq::message_t message;
      if (!ingest.recv(message, zmq::recv_flags::dontwait)) continue;
      frames_received.fetch_add(1, std::memory_order_relaxed);
      const protocol::DecodeFrameResult r =
          protocol::decode_frame(std::span(static_cast<const std::byte*>(message.data()), message.size()));
      if (!r.ok()) {
        rejected[static_cast<size_t>(r.reason)].fetch_add(1, std::memory_order_relaxed);
        log_rejection(reason_name(r.reason), r.detail);
        continue;
      }
      const protocol::FrameHeader& h = r.frame.header;
      if (uint64_t{h.width_px} * h.height_px > options.max_frame_pixels) {
        refused[static_cast<size_t>(IngestRefusal::kTooLarge)].fetch_add(1, std::memory_order_relaxed);
        log_rejection(to_string(IngestRefusal::kTooLarge),
                      std::to_string(h.width_px) + "x" + std::to_string(h.height_px) + " pixels > --max-frame-pixels " +
                          std::to_string(options.max_frame_pixels));
        continue;
      }
      if (options.robot && h.joint_count != static_cast<uint32_t>(control::kPandaJoints)) {
        // Fused without its joint state the frame would put the arm into the map as an obstacle.
        refused[static_cast<size_t>(IngestRefusal::kJointStateMismatch)].fetch_add(1, std::memory_order_relaxed);
        log_rejection(to_string(IngestRefusal::kJointStateMismatch),
                      "serve --robot filters a " + std::to_string(control::kPandaJoints) +
                          "-joint Panda; this frame carries " + std::to_string(h.joint_count) +
                          " joint positions (send the joint state with each frame: docs/protocol.md, version 2)");
        continue;
      }
      DepthFrame& frame = mailbox.spare();
      frame.camera_id = h.camera_id;
      frame.frame_seq = h.frame_seq;
      frame.stamp_ns = h.stamp_ns;
      protocol::decode_joints(r.frame, frame.q_rad);
      protocol::decode_depth_m(r.frame, frame.depth);
      frame.K = protocol::intrinsics_of(h);
      frame.T_W_C = protocol::pose_of(h);
      frame.params.min_depth_m = h.min_depth_m;
      frame.params.max_depth_m = h.max_depth_m;
      frame.params.forget_rate = options.forget_rate;
      frame.params.forget_threshold_mu = options.forget_threshold_mu;
      frame.params.forget_came = options.forget_came;
      frame.params.robot_blocks_forgetting = options.robot && options.robot->blocks_forgetting;
      frame.params.robot_hidden_decay_rate = options.robot ? options.robot->hidden_decay_rate : 0.0;
      hand_over();
    }
  }

  void hand_over() {
    switch (mailbox.publish()) {
      case FrameMailbox::Publish::kQueued: break;
      case FrameMailbox::Publish::kReplacedOlder: frames_dropped.fetch_add(1, std::memory_order_relaxed); break;
      case FrameMailbox::Publish::kTooManyCameras:
        refused[static_cast<size_t>(IngestRefusal::kTooManyCameras)].fetch_add(1, std::memory_order_relaxed);
        log_rejection(to_string(IngestRefusal::kTooManyCameras),
                      "more than " + std::to_string(kMaxCameras) + " camera ids");
        break;
    }
  }

  // At most one line per reason per second on stderr, so a flood of bad messages cannot flood the log.
  std::mutex log_mutex;
  std::vector<std::pair<std::string, int64_t>> last_logged;
  void log_rejection(const std::string& reason, const std::string& detail) {
    std::lock_guard lock(log_mutex);
    const int64_t now = monotonic_ns();
    for (auto& [r, t] : last_logged) {
      if (r == reason) {
        if (now - t < 1'000'000'000) return;
        t = now;
        std::fprintf(stderr, "serve: refused a frame (%s): %s\n", reason.c_str(), detail.c_str());
        return;
      }
    }
    last_logged.emplace_back(reason, now);
    std::fprintf(stderr, "serve: refused a frame (%s): %s\n", reason.c_str(), detail.c_str());
  }

  // ---- replay thread ------------------------------------------------------------------------

  // The replay's dataset, read before any thread starts, and with --robot the joint state of every
  // frame (its joints.txt, associated by timestamp as `fuse --robot` does): a frame without one
  // would fuse the arm, so the service does not start.
  void load_replay() {
    const ReplayOptions& replay = *options.replay;
    replay_dataset = load_tum_dataset(replay.dataset);
    if (!options.robot) return;
    const std::optional<JointStates> states = load_optional_joint_states(replay.dataset);
    if (!states) {
      throw Error(ErrorCode::kDataset, "--robot: " + (replay.dataset / "joints.txt").string() +
                                           " does not exist (the joint state of every replayed frame is needed)");
    }
    std::vector<double> stamps;
    for (const DatasetFrame& f : replay_dataset->frames) stamps.push_back(f.timestamp_s);
    const std::vector<std::optional<size_t>> of_frame = associate_joint_states(stamps, *states);
    for (size_t f = 0; f < of_frame.size(); ++f) {
      if (!of_frame[f]) {
        throw Error(ErrorCode::kDataset, "--robot: no joint state within 20 ms of the depth frame at " +
                                             std::to_string(stamps[f]) + " s in " + states->file.string());
      }
      const Eigen::VectorXd& q = states->q_rad[*of_frame[f]];
      replay_q_rad.emplace_back(q.data(), q.data() + q.size());
    }
  }

  void replay_loop() {
    const ReplayOptions& replay = *options.replay;
    const TumDataset& dataset = *replay_dataset;
    const CameraInfo& camera = dataset.camera;
    const auto period = std::chrono::nanoseconds(static_cast<int64_t>(1e9 / replay.rate_hz));
    auto next = Clock::now();
    uint64_t seq = 0;
    do {
      for (size_t index = 0; index < dataset.frames.size(); ++index) {
        const DatasetFrame& f = dataset.frames[index];
        if (stop_requested.load(std::memory_order_relaxed)) return;
        DepthFrame& frame = mailbox.spare();
        if (options.robot) {
          frame.q_rad = replay_q_rad[index];
        } else {
          frame.q_rad.clear();
        }
        frame.depth = load_depth_png(f.depth_path, camera.depth_scale, &camera.K);
        frame.camera_id = 0;
        frame.frame_seq = ++seq;
        frame.stamp_ns = static_cast<int64_t>(std::llround(f.timestamp_s * 1e9));
        frame.K = camera.K;
        frame.T_W_C = f.T_W_C;
        frame.params.min_depth_m = camera.min_depth_m.value_or(0.0);
        frame.params.max_depth_m = camera.max_depth_m.value_or(10.0);
        frame.params.forget_rate = options.forget_rate;
        frame.params.forget_threshold_mu = options.forget_threshold_mu;
        frame.params.forget_came = options.forget_came;
        frame.params.robot_blocks_forgetting = options.robot && options.robot->blocks_forgetting;
        frame.params.robot_hidden_decay_rate = options.robot ? options.robot->hidden_decay_rate : 0.0;
        frames_received.fetch_add(1, std::memory_order_relaxed);
        hand_over();
        if (replay.no_drop) {  // `frame` belongs to the mailbox now: the replay's camera id is 0
          while (!mailbox.wait_taken(0, std::chrono::milliseconds(50))) {
            if (stop_requested.load(std::memory_order_relaxed)) return;
          }
        }
        next += period;
        std::this_thread::sleep_until(next);
      }
    } while (replay.loop);
    std::printf("serve: replay of %s finished (%zu frames)\n", replay.dataset.string().c_str(), dataset.frames.size());
  }

  // ---- integration thread -------------------------------------------------------------------

  void integration_loop() {
    DepthFrame* working = mailbox.initial_working();
    std::deque<double> submitted_s;  // submit times of the frames in flight, oldest first
    while (!stop_requested.load(std::memory_order_relaxed)) {
      run_tasks();
      // With frames in flight, look again soon: their completion is published by poll().
      const auto wait =
          integrator->frames_in_flight() > 0 ? std::chrono::milliseconds(1) : std::chrono::milliseconds(100);
      if (mailbox.take(working, wait)) {
        const DepthFrame& f = *working;
        const size_t before = submitted_s.size();
        try {
          // Returns once the frame is uploaded into a ring slot and submitted; waits only when
          // every slot is in flight (and then retires the oldest, counted below).
          const int in_flight_before = integrator->frames_in_flight();
          std::optional<DepthMaskResult> masked;
          if (masker) masked = mask_robot(f);
          integrator->submit(
              *volume, masked ? masked->depth : f.depth, f.K, f.T_W_C, f.params,
              FrameStamp{static_cast<int64_t>(f.frame_seq), f.stamp_ns, static_cast<int64_t>(f.camera_id)});
          if (masked) {
            frames_masked.fetch_add(1, std::memory_order_relaxed);
            masked_pixels.fetch_add(masked->masked_pixels, std::memory_order_relaxed);
          }
          // submit() retires the oldest frame itself when the ring was full.
          const int retired = in_flight_before + 1 - integrator->frames_in_flight();
          retire(submitted_s, retired);
          submitted_s.push_back(now_s());
        } catch (const Error& e) {
          // validate_frame refused it (the decoder's checks passed): counted, the volume unchanged.
          refused[static_cast<size_t>(IngestRefusal::kIntegration)].fetch_add(1, std::memory_order_relaxed);
          log_rejection(to_string(IngestRefusal::kIntegration), e.what());
          (void)before;
        }
      }
      retire(submitted_s, integrator->poll());
    }
    integrator->wait_idle();
    retire(submitted_s, static_cast<int>(submitted_s.size()));
    run_tasks();  // a save queued just before stop still gets its reply
    integration_exited.store(true, std::memory_order_release);
    run_tasks();
  }

  // The self-filter of one frame: the body posed by the frame's joint state, in its camera's frame,
  // masked on the device (DepthMasker: its pixels become −d, which the integrator skips and
  // forgetting reads as free to the range, or up to d with --robot-blocks-forgetting). Throws Error
  // (counted as integration_refused) on bad input.
  DepthMaskResult mask_robot(const DepthFrame& f) {
    const RobotFilterOptions& robot = *options.robot;
    const Eigen::Map<const Eigen::VectorXd> q_rad(f.q_rad.data(), static_cast<Eigen::Index>(f.q_rad.size()));
    const std::vector<MaskCapsule> capsules_C =
        control::body_mask_capsules_C(control::posed_body_W(robot.body, kinematics, q_rad, robot.T_W_B), f.T_W_C);
    return masker->mask(f.depth, f.K, capsules_C, robot.margin_m);
  }

  // `count` frames completed (oldest first): their time from submit to completion, the counters.
  void retire(std::deque<double>& submitted_s, int count) {
    if (count <= 0) return;
    const double t = now_s();
    for (int i = 0; i < count && !submitted_s.empty(); ++i) {
      integration_ms.add((t - submitted_s.front()) * 1e3);
      submitted_s.pop_front();
    }
    const auto frames = static_cast<uint64_t>(frames_base.load() + volume->frames_integrated());
    frames_integrated.store(frames, std::memory_order_relaxed);
    map_updated_ns.store(monotonic_ns(), std::memory_order_relaxed);
  }

  void run_tasks() {
    for (;;) {
      std::packaged_task<json()> task;
      {
        std::lock_guard lock(task_mutex);
        if (tasks.empty()) return;
        task = std::move(tasks.front());
        tasks.pop_front();
      }
      task();
    }
  }

  /// Runs `work` on the integration thread and waits for its reply (the control thread's side).
  json on_integration_thread(std::function<json()> work) {
    std::packaged_task<json()> task(std::move(work));
    std::future<json> done = task.get_future();
    {
      std::lock_guard lock(task_mutex);
      tasks.push_back(std::move(task));
    }
    mailbox.wake_consumer();
    // The integration thread runs queued tasks until it exits; one queued after that never runs.
    while (done.wait_for(std::chrono::milliseconds(100)) != std::future_status::ready) {
      if (integration_exited.load(std::memory_order_acquire)) {
        throw Error(ErrorCode::kIo, "the service is stopping; the request was not carried out");
      }
    }
    return done.get();  // rethrows the task's Error
  }

  json save_volume(const std::filesystem::path& dir) {
    const VolumeData data = volume->read_all();  // waits for the frames in flight first
    const int64_t frames = frames_base.load() + volume->frames_integrated();
    ForceParams p;
    double f_max = 0;
    {
      std::lock_guard lock(params_mutex);
      p = force_params;
      f_max = wrench_max;
    }
    write_output_dir(dir, "serve", [&](const std::filesystem::path& staging) {
      write_volume_dir(staging, options.volume, data, frames);
      // The force options served, so that `serve --load DIR` serves the same forces.
      const std::string text = json{{"format", "forcefield-service"}, {"force", force_params_json(p, f_max)}}.dump(2);
      FILE* out = std::fopen((staging / "service.json").c_str(), "w");
      if (out == nullptr || std::fputs(text.c_str(), out) < 0 || std::fclose(out) != 0) {
        throw Error(ErrorCode::kIo, "cannot write " + (staging / "service.json").string());
      }
    });
    return {{"dir", dir.string()}, {"frames", frames}};
  }

  json reset_volume() {
    volume->reset();  // waits for the frames in flight; the generation tells concurrent queries
    frames_base.store(0);
    frames_integrated.store(0, std::memory_order_relaxed);
    return json::object();
  }

  // ---- control thread -----------------------------------------------------------------------

  void control_loop() {
    zmq::pollitem_t item{static_cast<void*>(control), 0, ZMQ_POLLIN, 0};
    while (!stop_requested.load(std::memory_order_relaxed)) {
      if (zmq::poll(&item, 1, std::chrono::milliseconds(100)) <= 0) continue;
      zmq::message_t request;
      if (!control.recv(request, zmq::recv_flags::dontwait)) continue;
      control_requests.fetch_add(1, std::memory_order_relaxed);
      json reply;
      bool stop_after = false;
      const protocol::DecodeControlResult r =
          protocol::decode_control_request(std::span(static_cast<const std::byte*>(request.data()), request.size()));
      if (!r.ok()) {
        control_rejected.fetch_add(1, std::memory_order_relaxed);
        reply = {{"v", 1}, {"ok", false}, {"error", r.error}};
      } else {
        try {
          reply = handle(*r.request, stop_after);
          reply["v"] = 1;
          reply["ok"] = true;
        } catch (const Error& e) {
          control_rejected.fetch_add(1, std::memory_order_relaxed);
          reply = {{"v", 1}, {"ok", false}, {"error", e.what()}};
        }
      }
      const std::string text = reply.dump();
      control.send(zmq::buffer(text), zmq::send_flags::none);
      if (stop_after) {
        std::printf("serve: stop requested by a client\n");
        stop_requested.store(true, std::memory_order_relaxed);
      }
    }
  }

  json handle(const protocol::ControlRequest& q, bool& stop_after) {
    switch (q.op) {
      case protocol::ControlOp::kStatus: return status();
      case protocol::ControlOp::kStop: stop_after = true; return json::object();
      case protocol::ControlOp::kReset: return on_integration_thread([this] { return reset_volume(); });
      case protocol::ControlOp::kSave: {
        const std::filesystem::path dir = q.save_dir;
        return on_integration_thread([this, dir] { return save_volume(dir); });
      }
      case protocol::ControlOp::kSetForceParams: {
        std::lock_guard lock(params_mutex);
        ForceParams p = force_params;
        const protocol::ForceParamsUpdate& u = q.params;
        if (u.n) {
          p.n = *u.n;
          if (!u.sigma_samples) p.sigma_samples = default_sigma_samples(p.n);  // as `query`'s default
        }
        if (u.step) p.step = *u.step;
        if (u.sigma_samples) p.sigma_samples = *u.sigma_samples;
        if (u.min_observed_fraction) p.min_observed_fraction = *u.min_observed_fraction;
        if (u.f_max) p.f_max = *u.f_max;
        validate(p);  // throws Error naming the field; nothing changed then
        force_params = p;
        params_version.fetch_add(1, std::memory_order_release);
        return {{"force_params", force_params_json(p, wrench_max)}};
      }
      case protocol::ControlOp::kRegisterSet: {
        const RealtimePlane::Registered reg = realtime->register_set(q.registration);
        return {{"set", reg.set}, {"generation", reg.generation}, {"segment", options.segment_name}};
      }
      case protocol::ControlOp::kUnregisterSet: realtime->unregister_set(q.set, q.generation); return json::object();
    }
    throw Error(ErrorCode::kInvalidArgument, "unknown operation");
  }

  json status() {
    json rejected_by_reason = json::object();
    for (size_t i = 1; i < rejected.size(); ++i) {
      const uint64_t n = rejected[i].load(std::memory_order_relaxed);
      if (n > 0) rejected_by_reason[reason_name(static_cast<protocol::RejectReason>(i))] = n;
    }
    for (size_t i = 0; i < refused.size(); ++i) {
      const uint64_t n = refused[i].load(std::memory_order_relaxed);
      if (n > 0) rejected_by_reason[to_string(static_cast<IngestRefusal>(i))] = n;
    }
    const MapState m = volume->map_state();
    const int64_t now = monotonic_ns();
    ForceParams p;
    double f_max = 0;
    {
      std::lock_guard lock(params_mutex);
      p = force_params;
      f_max = wrench_max;
    }
    return {
        {"service",
         {{"pid", ::getpid()},
          {"name", options.name},
          {"uptime_s", double(now - started_ns) * 1e-9},
          {"device", engine.device().name},
          {"resident_bytes", resident_bytes()}}},
        {"endpoints", {{"ingest", options.ingest_endpoint}, {"control", options.control_endpoint}}},
        {"segment", realtime->segment_json()},
        {"frames",
         {{"received", frames_received.load()},
          {"integrated", frames_integrated.load()},
          {"dropped", frames_dropped.load()},
          {"rejected", rejected_by_reason}}},
        {"integration_ms", integration_ms.summary()},
        {"query_us",
         {{"count", query_latency.count()},
          {"p50", query_latency.percentile_us(0.5)},
          {"p99", query_latency.percentile_us(0.99)},
          {"p999", query_latency.percentile_us(0.999)},
          {"max", query_latency.max_us()}}},
        {"map",
         {{"frames", frames_base.load() + m.frames},
          {"newest_stamp_ns", m.frames > 0 ? json(m.newest.stamp_ns) : json(nullptr)},
          {"newest_camera_id", m.frames > 0 ? json(m.newest.camera_id) : json(nullptr)},
          {"age_s", map_updated_ns.load() == 0 ? json(nullptr) : json(double(now - map_updated_ns.load()) * 1e-9)}}},
        {"volume", volume_json(options.volume)},
        {"integration",
         {{"forget_rate", options.forget_rate},
          {"forget_threshold_mu", options.forget_threshold_mu},
          {"forget_came", to_string(options.forget_came)}}},
        {"self_filter", options.robot ? json{{"capsules", options.robot->body.capsules.size()},
                                             {"margin_m", options.robot->margin_m},
                                             {"blocks_forgetting", options.robot->blocks_forgetting},
                                             {"hidden_decay_rate", options.robot->hidden_decay_rate},
                                             {"frames_masked", frames_masked.load()},
                                             {"masked_pixels", masked_pixels.load()}}
                                      : json(nullptr)},
        {"force_params", force_params_json(p, f_max)},
        {"sets", realtime->sets_json()},
        {"control", {{"requests", control_requests.load()}, {"rejected", control_rejected.load()}}},
    };
  }

  // ---- real-time thread ---------------------------------------------------------------------

  void realtime_loop() {
    if (options.rt_priority > 0) {
      sched_param param{};
      param.sched_priority = options.rt_priority;
      const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
      if (rc != 0) {
        std::fprintf(stderr,
                     "serve: warning: --rt-priority %d: cannot make the force thread SCHED_FIFO (%s); it runs "
                     "at normal priority\n",
                     options.rt_priority, std::strerror(rc));
      } else {
        std::printf("serve: force thread SCHED_FIFO priority %d\n", options.rt_priority);
      }
    }
    realtime_tid.store(static_cast<pid_t>(::syscall(SYS_gettid)), std::memory_order_release);
    if (cpu_reservation.cpu() >= 0) {
      cpu_set_t only;
      CPU_ZERO(&only);
      CPU_SET(cpu_reservation.cpu(), &only);
      const int rc = pthread_setaffinity_np(pthread_self(), sizeof(only), &only);
      if (rc != 0) {
        std::fprintf(stderr, "serve: warning: --rt-cpu %d: cannot move the force thread there (%s)\n",
                     cpu_reservation.cpu(), std::strerror(rc));
      } else {
        std::printf("serve: force thread on CPU %d alone; the other threads on CPUs %s\n", cpu_reservation.cpu(),
                    cpu_reservation.others().c_str());
      }
    }
    std::fflush(stdout);
    ForceQueryOptions query_options;
    query_options.backend = ForceBackend::kHost;
    ForceQuery query(engine, *volume, query_options);
    RealtimePlane::Context context{query,      *volume,        frames_base,   params_mutex,   force_params,
                                   wrench_max, params_version, query_latency, stop_requested, options.rt_max_sleep_us};
    realtime->serve(context);
  }
};

Service::Service(ServiceOptions options) : impl_(std::make_unique<Impl>(std::move(options), stop_requested_)) {}

Service::~Service() = default;

const Engine& Service::engine() const { return impl_->engine; }

void Service::run() {
  Impl& s = *impl_;
  std::printf("serve: volume %lldx%lldx%lld, voxel %.4f m, merge %s, on %s\n", (long long)s.options.volume.dims[0],
              (long long)s.options.volume.dims[1], (long long)s.options.volume.dims[2], s.options.volume.voxel_size_m,
              to_string(s.options.volume.merge), s.engine.device().name.c_str());
  if (s.options.robot) {
    std::printf(
        "serve: the robot's body (%zu capsules, margin %.3f m) is masked out of every frame; frames without "
        "a %d-joint state are refused\n",
        s.options.robot->body.capsules.size(), s.options.robot->margin_m, control::kPandaJoints);
  }
  std::printf("serve: ingest %s\nserve: control %s\nserve: segment %s\n", s.options.ingest_endpoint.c_str(),
              s.options.control_endpoint.c_str(), s.options.segment_name.c_str());
  std::fflush(stdout);
  // Serving before any thread answers: a client that registers a set reads the segment at once, and
  // treats a starting service as gone.
  s.realtime->set_serving();
  std::exception_ptr replay_error;
  std::vector<std::thread> threads;
  threads.emplace_back([&] { s.integration_loop(); });
  threads.emplace_back([&] { s.ingest_loop(); });
  threads.emplace_back([&] { s.control_loop(); });
  threads.emplace_back([&] { s.realtime_loop(); });
  if (s.options.replay) {
    threads.emplace_back([&] {
      try {
        s.replay_loop();
      } catch (...) {
        replay_error = std::current_exception();
        request_stop();
      }
    });
  }
  std::printf("serve: serving (stop with Ctrl-C, SIGTERM or `forcefield client stop`)\n");
  std::fflush(stdout);
  uint64_t last_integrated = 0;
  auto last_print = Clock::now();
  auto last_sweep = Clock::now();
  bool swept = false;
  while (!stop_requested_.load(std::memory_order_relaxed)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    const pid_t rt_tid = s.realtime_tid.load(std::memory_order_acquire);
    if (s.cpu_reservation.cpu() >= 0 && rt_tid != 0 &&
        (!swept || Clock::now() - last_sweep > std::chrono::seconds(1))) {
      const int moved = s.cpu_reservation.confine_others(rt_tid);
      if (!swept || moved > 0) {
        std::printf("serve: CPU %d reserved for the force thread: %d thread(s) moved off it%s\n",
                    s.cpu_reservation.cpu(), moved, swept ? " (started since the last check)" : "");
        std::fflush(stdout);
      }
      swept = true;
      last_sweep = Clock::now();
    }
    s.realtime->heartbeat(monotonic_ns());
    s.realtime->free_sets_of_dead_clients();
    if (!s.options.quiet && Clock::now() - last_print > std::chrono::seconds(5)) {
      last_print = Clock::now();
      const uint64_t integrated = s.frames_integrated.load();
      std::printf("serve: %llu frames received, %llu integrated (+%llu), %llu dropped; %llu queries, p99 %.0f us\n",
                  (unsigned long long)s.frames_received.load(), (unsigned long long)integrated,
                  (unsigned long long)(integrated - last_integrated), (unsigned long long)s.frames_dropped.load(),
                  (unsigned long long)s.query_latency.count(), s.query_latency.percentile_us(0.99));
      std::fflush(stdout);
      last_integrated = integrated;
    }
  }
  s.realtime->wake();
  s.mailbox.wake_consumer();
  for (std::thread& t : threads) t.join();
  s.realtime->set_stopped();
  std::printf("serve: stopped after %llu frames integrated\n", (unsigned long long)s.frames_integrated.load());
  if (s.options.save_on_exit) {
    const json saved = s.save_volume(*s.options.save_on_exit);
    std::printf("serve: saved the volume to %s\n", s.options.save_on_exit->string().c_str());
  }
  std::fflush(stdout);
  if (replay_error) std::rethrow_exception(replay_error);
}

}  // namespace forcefield::service
