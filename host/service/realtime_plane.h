#pragma once
// The service's side of the real-time plane (docs/protocol.md, "Real-time plane"): the shared-memory
// segment, the registered control-point sets, and the force thread's loop.
//
// Thread safety:
// - serve() runs on the one real-time thread until Context::stop is set; it reads slot state with
//   acquire loads and never takes a lock that another thread may hold for long (the registry mutex
//   is never touched by it; the force-parameter mutex only with try_lock).
// - register_set(), unregister_set(), free_sets_of_dead_clients(), sets_json() may be called from
//   any thread; they serialise on an internal registry mutex.
// - heartbeat(), wake(), set_serving(), set_stopped(), segment_json() from any thread (atomic stores).
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include <nlohmann/json.hpp>

#include "forcefield/force.h"
#include "forcefield/force_query.h"
#include "forcefield/tsdf_volume.h"
#include "protocol/control_message.h"
#include "service/latency_histogram.h"

namespace forcefield::service {

class RealtimePlane {
 public:
  /// Creates the segment (0600; a live service's segment of the same name is an Error naming it).
  RealtimePlane(const std::string& segment_name, int64_t stale_after_ns);
  ~RealtimePlane();
  RealtimePlane(const RealtimePlane&) = delete;
  RealtimePlane& operator=(const RealtimePlane&) = delete;

  struct Registered {
    uint32_t set = 0;
    uint32_t generation = 0;
  };
  /// Assigns a free slot (Error{kInvalidArgument} "all N sets are in use" when none is free).
  Registered register_set(const protocol::SetRegistration& registration);
  /// Frees the slot if its generation matches (Error{kInvalidArgument} otherwise, naming it).
  void unregister_set(uint32_t set, uint32_t generation);
  /// Frees the slots whose registering process (pid) no longer exists.
  void free_sets_of_dead_clients();

  /// What serve() needs from the service; every member outlives serve().
  struct Context {
    ForceQuery& query;                        // host path, owned by the real-time thread
    const TsdfVolume& volume;                 // map_state() only (any thread)
    const std::atomic<int64_t>& frames_base;  // frames a loaded volume held (0 after a reset)
    std::mutex& params_mutex;                 // try_lock only
    const ForceParams& params;                // under params_mutex
    const double& wrench_max;                 // under params_mutex
    const std::atomic<uint64_t>& params_version;
    LatencyHistogram& latency;  // pose seen → result published
    const std::atomic<bool>& stop;
    int64_t max_sleep_us;
  };
  /// The force thread: waits on the doorbell (at most max_sleep_us), computes every set whose pose
  /// is new and publishes its result; returns when `stop` is set (after wake()).
  void serve(Context& context);

  void heartbeat(int64_t now_ns);
  void wake();  // makes a sleeping serve() look at `stop` now
  void set_serving();
  void set_stopped();

  nlohmann::json segment_json() const;
  nlohmann::json sets_json() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace forcefield::service
