#include "service/realtime_plane.h"

#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <optional>

#include <Eigen/Geometry>

#include "client/realtime_segment.h"
#include "forcefield/error.h"
#include "service/pi_mutex.h"

namespace forcefield::service {

using client::kMaxPointsPerSet;
using client::kMaxSets;

struct RealtimePlane::Impl {
  // Every ServiceSegment call is serialised by `registry` (its rule: one thread at a time). The
  // control and main threads hold it for a slot assignment, the dead-owner check or a copy of the
  // sets for status (microseconds); the real-time thread holds it for reading poses and
  // publishing a result. Priority inheritance (pi_mutex.h): a holder of normal priority runs at
  // the force thread's priority while the force thread waits.
  mutable PriorityInheritanceMutex registry;
  client::ServiceSegment segment;
  // Per set, written by the real-time thread, read by status: poses seen and results published.
  std::array<std::atomic<uint64_t>, kMaxSets> poses{};
  std::array<std::atomic<uint64_t>, kMaxSets> results{};

  Impl(const std::string& name, int64_t stale_after_ns) : segment(name, stale_after_ns) {
    if (!segment.takeover_notice().empty()) std::fprintf(stderr, "serve: %s\n", segment.takeover_notice().c_str());
  }
};

RealtimePlane::RealtimePlane(const std::string& segment_name, int64_t stale_after_ns)
    : impl_(std::make_unique<Impl>(segment_name, stale_after_ns)) {}

RealtimePlane::~RealtimePlane() = default;

RealtimePlane::Registered RealtimePlane::register_set(const protocol::SetRegistration& r) {
  client::SetRegistration reg;
  reg.name = r.name;
  reg.points_L.reserve(r.points_L.size());
  for (const auto& p : r.points_L) reg.points_L.emplace_back(p[0], p[1], p[2]);
  reg.t_L_R_m = Eigen::Vector3d(r.t_L_R[0], r.t_L_R[1], r.t_L_R[2]);
  reg.q_L_R_xyzw = Eigen::Vector4d(r.q_L_R[0], r.q_L_R[1], r.q_L_R[2], r.q_L_R[3]);
  reg.owner_pid = r.pid;
  std::optional<client::AssignedSet> assigned;
  {
    std::lock_guard lock(impl_->registry);
    assigned = impl_->segment.assign_set(reg);
  }
  if (!assigned) {
    throw Error(ErrorCode::kInvalidArgument,
                "all " + std::to_string(kMaxSets) + " control-point sets are in use; unregister one first");
  }
  impl_->poses[assigned->set].store(0, std::memory_order_relaxed);
  impl_->results[assigned->set].store(0, std::memory_order_relaxed);
  std::printf("serve: set %u (generation %u) registered: '%s', %zu points, pid %u\n", assigned->set,
              assigned->generation, r.name.c_str(), r.points_L.size(), r.pid);
  std::fflush(stdout);
  return {assigned->set, assigned->generation};
}

void RealtimePlane::unregister_set(uint32_t set, uint32_t generation) {
  if (set >= kMaxSets) {
    throw Error(ErrorCode::kInvalidArgument,
                "set = " + std::to_string(set) + " is outside [0, " + std::to_string(kMaxSets - 1) + "]");
  }
  bool freed = false;
  {
    std::lock_guard lock(impl_->registry);
    freed = impl_->segment.free_set(set, generation);
  }
  if (!freed) {
    throw Error(ErrorCode::kInvalidArgument, "set " + std::to_string(set) + " is not active with generation " +
                                                 std::to_string(generation) + " (already freed or reassigned)");
  }
}

void RealtimePlane::free_sets_of_dead_clients() {
  client::SetMask freed = 0;
  {
    std::lock_guard lock(impl_->registry);
    freed = impl_->segment.free_sets_of_dead_owners();
  }
  for (uint32_t s = 0; s < kMaxSets; ++s) {
    if (freed & (1u << s)) std::printf("serve: set %u freed: its client process has exited\n", s);
  }
  if (freed) std::fflush(stdout);
}

namespace {

// What the real-time thread keeps of one registered set (refreshed when its generation changes).
struct CachedSet {
  uint32_t generation = 0;
  uint32_t count = 0;
  std::array<Eigen::Vector3d, kMaxPointsPerSet> p_L;
  Eigen::Isometry3d T_L_R = Eigen::Isometry3d::Identity();
};

}  // namespace

void RealtimePlane::serve(Context& ctx) {
  Impl& impl = *impl_;
  ForceParams params;
  double wrench_max = 0;
  uint64_t params_seen = 0;
  {
    std::lock_guard lock(ctx.params_mutex);
    params = ctx.params;
    wrench_max = ctx.wrench_max;
    params_seen = ctx.params_version.load(std::memory_order_acquire);
  }
  std::array<client::PosePayload, kMaxSets> poses{};
  std::array<CachedSet, kMaxSets> cache{};
  std::array<Eigen::Vector3d, kMaxPointsPerSet> p_W;
  std::array<ForceResult, kMaxPointsPerSet> forces;
  client::ResultPayload result{};
  // A first query outside any lock sizes the host path's workspace for (n, σ): later queries with
  // the same parameters allocate nothing.
  {
    const Eigen::Vector3d p(0, 0, 0);
    ctx.query.compute(std::span(&p, 1), params, std::span(forces.data(), 1));
  }

  while (!ctx.stop.load(std::memory_order_relaxed)) {
    // New force parameters: copied only if the lock is free at once (the control thread holds it
    // for a copy); otherwise at the next pose.
    if (ctx.params_version.load(std::memory_order_acquire) != params_seen && ctx.params_mutex.try_lock()) {
      params = ctx.params;
      wrench_max = ctx.wrench_max;
      params_seen = ctx.params_version.load(std::memory_order_acquire);
      ctx.params_mutex.unlock();
    }
    client::SetMask fresh = 0;
    {
      std::lock_guard lock(impl.registry);
      fresh = impl.segment.read_new_poses(poses);
    }
    if (fresh == 0) {
      impl.segment.wait_for_pose(ctx.max_sleep_us);
      continue;
    }
    for (uint32_t s = 0; s < kMaxSets; ++s) {
      if ((fresh & (1u << s)) == 0) continue;
      const int64_t seen_ns = client::monotonic_now_ns();
      impl.poses[s].fetch_add(1, std::memory_order_relaxed);
      CachedSet& set = cache[s];
      {
        std::lock_guard lock(impl.registry);
        if (!impl.segment.set_active(s)) continue;
        const uint32_t generation = impl.segment.set_generation(s);
        if (generation != set.generation) {
          // A new registration: copied once (from the service's own record, not the slot).
          const client::SetRegistration& reg = impl.segment.registration(s);
          set.generation = generation;
          set.count = static_cast<uint32_t>(reg.points_L.size());
          for (uint32_t i = 0; i < set.count; ++i) set.p_L[i] = reg.points_L[i];
          set.T_L_R = Eigen::Isometry3d::Identity();
          set.T_L_R.linear() =
              Eigen::Quaterniond(reg.q_L_R_xyzw[3], reg.q_L_R_xyzw[0], reg.q_L_R_xyzw[1], reg.q_L_R_xyzw[2])
                  .normalized()
                  .toRotationMatrix();
          set.T_L_R.translation() = reg.t_L_R_m;
        }
      }
      const client::PosePayload& pose = poses[s];
      result = client::ResultPayload{};
      result.pose_seq = pose.pose_seq;
      result.pose_stamp_ns = pose.stamp_ns;
      result.generation = set.generation;
      result.point_count = set.count;
      result.wrench_scale = 1.0;
      const int64_t base = ctx.frames_base.load(std::memory_order_acquire);
      auto set_map = [&](const MapState& m) {
        result.map_frames = static_cast<uint64_t>(base + m.frames);
        result.map_stamp_ns = m.frames > 0 ? m.newest.stamp_ns : std::numeric_limits<int64_t>::min();
      };
      const std::optional<Eigen::Isometry3d> T_W_L = client::checked_pose(pose);
      if (!T_W_L) {
        result.flags |= client::result_flags::kPoseInvalid;
        set_map(ctx.volume.map_state());
      } else {
        for (uint32_t i = 0; i < set.count; ++i) p_W[i] = *T_W_L * set.p_L[i];
        const std::span<const Eigen::Vector3d> points(p_W.data(), set.count);
        const std::span<ForceResult> out(forces.data(), set.count);
        bool computed = true;
        try {
          // The map state read before the first voxel, and whether a reset or write overlapped.
          const QueriedMap seen = ctx.query.compute(points, params, out);
          set_map(seen.state);
          if (!seen.consistent) {
            result.flags |= client::result_flags::kMapChanged;
            computed = false;
          }
        } catch (const Error&) {
          computed = false;  // cannot happen for finite points and validated params; flagged if it does
          result.flags |= client::result_flags::kPoseInvalid;
          set_map(ctx.volume.map_state());
        }
        if (computed) {
          const Eigen::Isometry3d T_W_R = *T_W_L * set.T_L_R;
          const Wrench w = combine_wrench(out, points, T_W_R.matrix(), wrench_max, params.wrench_mean);
          for (int a = 0; a < 3; ++a) {
            result.force_R[a] = w.force_R[a];
            result.torque_R[a] = w.torque_R[a];
          }
          result.n_cp = w.n_cp;
          result.wrench_scale = w.scale;
          for (uint32_t i = 0; i < set.count; ++i) {
            client::PointPayload& pt = result.points[i];
            for (int a = 0; a < 3; ++a) pt.force_W[a] = out[i].force_W[a];
            pt.distance_m = out[i].distance_m;
            pt.status = out[i].status;
            pt.observed_count = out[i].observed_count;
          }
        }
      }
      result.computed_ns = client::monotonic_now_ns();
      bool published = false;
      {
        std::lock_guard lock(impl.registry);
        published = impl.segment.publish_result(s, result);
      }
      if (published) {
        impl.results[s].fetch_add(1, std::memory_order_relaxed);
        ctx.latency.record(client::monotonic_now_ns() - seen_ns);
      }
    }
  }
}

void RealtimePlane::heartbeat(int64_t now_ns) { impl_->segment.heartbeat(now_ns); }

void RealtimePlane::wake() {
  // Ring the doorbell as a client would, so a sleeping serve() returns and sees `stop`.
  uint32_t& doorbell = impl_->segment.segment().header.doorbell;
  std::atomic_ref<uint32_t>(doorbell).fetch_add(1, std::memory_order_seq_cst);
  syscall(SYS_futex, &doorbell, FUTEX_WAKE, 1, nullptr, nullptr, 0);
}

void RealtimePlane::set_serving() { impl_->segment.set_state(client::ServiceState::kServing); }
void RealtimePlane::set_stopped() { impl_->segment.set_state(client::ServiceState::kStopped); }

nlohmann::json RealtimePlane::segment_json() const {
  return {{"name", impl_->segment.name()},
          {"bytes", client::kSegmentBytes},
          {"max_sets", kMaxSets},
          {"max_points", kMaxPointsPerSet}};
}

nlohmann::json RealtimePlane::sets_json() const {
  // Copied under the lock, the JSON built after it (the force thread may be waiting).
  struct Row {
    uint32_t set = 0, generation = 0, pid = 0;
    size_t points = 0;
    std::array<char, client::kSetNameBytes + 1> name{};
  };
  std::array<Row, kMaxSets> rows{};
  size_t count = 0;
  {
    std::lock_guard lock(impl_->registry);
    for (uint32_t s = 0; s < kMaxSets; ++s) {
      if (!impl_->segment.set_active(s)) continue;
      const client::SetRegistration& reg = impl_->segment.registration(s);
      Row& row = rows[count++];
      row.set = s;
      row.generation = impl_->segment.set_generation(s);
      row.pid = reg.owner_pid;
      row.points = reg.points_L.size();
      std::memcpy(row.name.data(), reg.name.data(), std::min(reg.name.size(), client::kSetNameBytes));
    }
  }
  nlohmann::json sets = nlohmann::json::array();
  for (size_t i = 0; i < count; ++i) {
    const Row& row = rows[i];
    sets.push_back({{"set", row.set},
                    {"generation", row.generation},
                    {"name", std::string(row.name.data())},
                    {"points", row.points},
                    {"pid", row.pid},
                    {"poses", impl_->poses[row.set].load(std::memory_order_relaxed)},
                    {"results", impl_->results[row.set].load(std::memory_order_relaxed)}});
  }
  return sets;
}

}  // namespace forcefield::service
