#pragma once
// `forcefield serve`: the long-running service (docs/service.md, docs/protocol.md). Four threads
// over one engine, one volume:
//
//   ingest       ZeroMQ PULL: decodes and checks each depth frame (host/protocol), converts it into
//                the camera's mailbox slot (frame_mailbox.h: newest wins, bounded memory);
//   integration  the only thread that touches the volume and its integrator: integrates the newest
//                frame of each camera, runs the control plane's volume tasks (reset, save, load)
//                between frames, and publishes the map state (frames complete, newest stamp,
//                generation) after each;
//   realtime     the force thread: sleeps on the shared-memory doorbell, computes each new link
//                pose's forces on the host path (ForceQuery kHost) reading the live volume, and
//                publishes the result into the set's slot (never waits for integration);
//   control      ZeroMQ REP: status, statistics, force parameters, set registration, reset, save,
//                stop.
//
// plus an optional replay thread (--replay) that feeds a TUM dataset in place of a camera. With a
// robot (--robot) the integration thread masks the robot's body out of each frame first (a GPU
// pass, DepthMasker), posed by the joint state the frame carries.
//
// Thread safety: a Service is created, run() and destroyed by one thread; request_stop() may be
// called from any thread (it only sets an atomic flag). Inside, each piece of state has one
// writer thread, named where it is declared (service.cpp).
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include <Eigen/Geometry>

#include "control/robot_body.h"
#include "forcefield/engine.h"
#include "forcefield/force.h"
#include "forcefield/volume_config.h"

namespace forcefield::service {

struct ReplayOptions {
  std::filesystem::path dataset;  // TUM layout, as `fuse` reads
  double rate_hz = 30.0;          // frames per second fed
  bool loop = false;              // start again after the last frame
  // Wait for the integrator to take each frame before feeding the next: none is dropped, and
  // rate_hz is an upper bound (an offline replay equals `fuse` of the same frames on any machine).
  bool no_drop = false;
};

/// The self-filter (docs/self_filter.md): the robot's body is masked out of every frame before it
/// is fused, posed by the joint state each frame carries (protocol version 2; the replay reads the
/// dataset's joints.txt). A frame without a 7-joint state is then refused (joint_state_mismatch).
struct RobotFilterOptions {
  control::RobotBody body;                                  // capsules on the Panda's links
  Eigen::Isometry3d T_W_B = Eigen::Isometry3d::Identity();  // the robot base in the world
  double margin_m = 0.04;                                   // pixels this near the body are masked too
  bool blocks_forgetting = false;                           // IntegrationParams::robot_blocks_forgetting
  double hidden_decay_rate = 0.0;                           // IntegrationParams::robot_hidden_decay_rate
};

struct ServiceOptions {
  std::string name = "default";     // service name: default endpoints and segment (docs/protocol.md)
  std::string ingest_endpoint;      // ZeroMQ endpoint the ingest plane binds
  std::string control_endpoint;     // ZeroMQ endpoint the control plane binds
  std::string segment_name;         // POSIX shared-memory name of the real-time plane
  std::filesystem::path lock_file;  // held (flock) while serving: one service per name
  EngineOptions engine;
  VolumeConfig volume;                                // ignored with load_dir (the saved volume's config is used)
  std::optional<std::filesystem::path> load_dir;      // start from a saved volume (fuse format)
  ForceParams force;                                  // the force options (as `query`)
  double wrench_max = 100.0;                          // f_max of eq. 18, 1/m
  double forget_rate = 0.0;                           // IntegrationParams::forget_rate of every frame
  double forget_threshold_mu = 0.5;                   // IntegrationParams::forget_threshold_mu
  ForgetCame forget_came = ForgetCame::kSeenThrough;  // IntegrationParams::forget_came
  uint64_t max_frame_pixels = 1920ull * 1200ull;      // a larger frame is refused (bad_dimensions)
  std::optional<ReplayOptions> replay;
  std::optional<RobotFilterOptions> robot;  // the self-filter; none: frames are fused as they come
  std::optional<std::filesystem::path> save_on_exit;
  int64_t stale_after_ns = 20'000'000;  // results older than this are stale (client side)
  int64_t rt_max_sleep_us = 1000;       // the real-time thread's longest sleep without a doorbell
  int rt_priority = 0;                  // > 0: SCHED_FIFO priority of the real-time thread
  // ≥ 0: a CPU for the real-time thread alone: it runs only there, and every other thread of the
  // service (integration, Vulkan's own, ingest, control, ZeroMQ's) runs only on the others.
  int rt_cpu = -1;
  bool quiet = false;  // no per-second progress lines
};

class Service {
 public:
  /// Creates the engine and the volume (or loads --load), binds both sockets and creates the
  /// shared-memory segment. Throws forcefield::Error naming what failed: another service holding
  /// the name (its lock file) or an endpoint, a volume that does not fit, a bad saved volume.
  explicit Service(ServiceOptions options);
  ~Service();
  Service(const Service&) = delete;
  Service& operator=(const Service&) = delete;

  /// Serves until request_stop() or a control-plane `stop`; then stops every thread, saves to
  /// save_on_exit if given, marks the segment stopped and returns. Throws only for a failed save
  /// on exit (after everything else has stopped).
  void run();
  /// The engine (for its validation messages once run() has returned).
  const Engine& engine() const;
  /// Async-signal-safe (one atomic store).
  void request_stop() noexcept { stop_requested_.store(true, std::memory_order_relaxed); }

  struct Impl;

 private:
  std::atomic<bool> stop_requested_{false};
  std::unique_ptr<Impl> impl_;
};

}  // namespace forcefield::service
