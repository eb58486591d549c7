#pragma once
// The client's real-time path (docs/client.md): write the pose of a registered control-point set
// and read the forces the service computed for it, through the shared-memory segment.
//
// Real-time guarantee, precisely. RealtimeSet's write_pose, read_latest and wait_result
//   - allocate nothing, take no lock, never wait for the service or another client (the seqlock's
//     readers never wait; the writer never waits for readers);
//   - make no system call, except: write_pose with Wake::kIfSleeping (the default) calls
//     futex(FUTEX_WAKE) — which never blocks — and only when the service announced that it sleeps
//     (service_sleeping = 1); Wake::kNever makes none, and the service then finds the pose within
//     its longest sleep (--rt-max-sleep-us, default 1000 µs);
//   - read the clock with clock_gettime(CLOCK_MONOTONIC), which Linux serves from the vDSO without
//     entering the kernel on x86-64 and AArch64 when the clock source supports it (tsc, arch_sys_counter;
//     a VM on a clock source without vDSO support, e.g. xen or hpet, turns it into a system call:
//     check /sys/devices/system/clocksource/clocksource0/current_clocksource);
//   - take no page fault once ClientSegment is constructed (MAP_POPULATE, and mlock where
//     RLIMIT_MEMLOCK allows: ClientSegment::memory_locked()).
// read_latest is bounded: at most kSeqlockMaxTries copies of 2672 bytes. write_pose is one copy of
// 72 bytes plus the doorbell. wait_result spins (with the CPU's pause instruction) for at most
// timeout_us.
//
// Safety: whenever the result is not usable — no result yet, a busy channel, a stale pose, a
// service that stopped or whose heartbeat is older than 1 s, a set that was unregistered or
// reassigned — every force and torque in the Result is zero and `status` says why.
#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <utility>

#include <Eigen/Core>

#include "client/client_error.h"
#include "client/realtime_layout.h"
#include "client/realtime_segment.h"

namespace forcefield::client {

/// Whether write_pose may wake a sleeping service (the one system call of the write path).
enum class Wake {
  kIfSleeping,  // FUTEX_WAKE (non-blocking) only when service_sleeping reads 1
  kNever,       // no system call; the service finds the pose within its longest sleep
};

/// How a read went. Anything but kOk means the forces in the Result are zero.
enum class ReadStatus : uint32_t {
  kOk,           // a result for this set's generation; pose not older than stale_after_ns
  kNoneYet,      // the service has not published a result for this registration yet
  kBusy,         // the service rewrote the result during kSeqlockMaxTries copies (retry)
  kStale,        // now − pose_stamp_ns > stale_after_ns: the record is kept, its forces zeroed
  kServiceGone,  // service_state is not serving, or the heartbeat is older than 1 s
  kSetGone,      // the slot was unregistered or reassigned (generation differs), or no set
};

constexpr const char* to_string(ReadStatus status) noexcept {
  switch (status) {
    case ReadStatus::kOk: return "ok";
    case ReadStatus::kNoneYet: return "none_yet";
    case ReadStatus::kBusy: return "busy";
    case ReadStatus::kStale: return "stale";
    case ReadStatus::kServiceGone: return "service_gone";
    case ReadStatus::kSetGone: return "set_gone";
  }
  return "unknown";
}

/// One control point's force (ResultPayload's per-point record). Thread safety: a plain value.
struct PointForce {
  Eigen::Vector3d force_W = Eigen::Vector3d::Zero();  // world axes, 1/m
  double distance_m = 0;                              // signed distance at the point
  uint32_t status = 0;                                // force_status bits (docs/forces.md)
  uint32_t observed_count = 0;                        // observed cells of the neighbourhood
};

/// The forces of one pose, as read. Fixed size (no allocation): points[0, point_count) are used.
/// Thread safety: a plain value; one thread writes it at a time.
struct Result {
  ReadStatus status = ReadStatus::kNoneYet;
  uint32_t flags = 0;         // result_flags from the service: kPoseInvalid, kMapChanged
  uint64_t pose_seq = 0;      // the pose this result was computed from (0: none)
  int64_t pose_stamp_ns = 0;  // that pose's stamp_ns
  int64_t computed_ns = 0;    // when the service wrote it
  int64_t read_ns = 0;        // when this read happened (CLOCK_MONOTONIC)
  uint64_t map_frames = 0;    // frames in the map the query read
  int64_t map_stamp_ns = std::numeric_limits<int64_t>::min();  // newest of them (INT64_MIN: none)
  uint32_t generation = 0;
  uint32_t point_count = 0;
  uint32_t n_cp = 0;                                   // control points in the wrench (eq. 16)
  Eigen::Vector3d force_R = Eigen::Vector3d::Zero();   // the wrench's force, R axes, 1/m
  Eigen::Vector3d torque_R = Eigen::Vector3d::Zero();  // its torque about R's origin, R axes, 1/m · m
  double wrench_scale = 1;                             // the clamping factor of eq. 18 (1 = none)
  std::array<PointForce, kMaxPointsPerSet> points{};

  bool ok() const noexcept { return status == ReadStatus::kOk; }
  bool stale() const noexcept { return status == ReadStatus::kStale; }
  bool pose_invalid() const noexcept { return (flags & result_flags::kPoseInvalid) != 0; }
  bool map_changed() const noexcept { return (flags & result_flags::kMapChanged) != 0; }
  /// Zero force, wrench and per-point forces (the record's other fields are kept).
  void zero_forces() noexcept {
    force_R.setZero();
    torque_R.setZero();
    for (PointForce& p : points) p.force_W.setZero();
  }
};

/// The CPU's spin-wait hint (x86 pause, AArch64 yield); a no-op elsewhere.
inline void cpu_relax() noexcept {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield" ::: "memory");
#endif
}

/// A view of one registered control-point set: the slot index and the generation it was assigned
/// with, and a share of the mapping (so the segment stays mapped while any view exists). Cheap to
/// copy. ServiceClient::register_set returns one; tests build one on a ClientSegment directly.
///
/// Thread safety: write_pose from one thread at a time, in all processes together — the pose
/// channel has exactly one writer (two concurrent writers corrupt it, and so does writing after
/// unregister_set, when the slot may belong to another client). read_latest and wait_result may
/// run on any number of threads, concurrently with write_pose and with the service.
class RealtimeSet {
 public:
  RealtimeSet() = default;
  /// Throws ClientError{kInvalidArgument} for set ≥ kMaxSets, generation 0 or no segment.
  RealtimeSet(std::shared_ptr<ClientSegment> segment, uint32_t set, uint32_t generation)
      : segment_(std::move(segment)), set_(set), generation_(generation) {
    if (!segment_ || set >= kMaxSets || generation == 0) {
      throw ClientError(ClientFailure::kInvalidArgument, "RealtimeSet needs a segment, a set below " +
                                                             std::to_string(kMaxSets) +
                                                             " and a generation >= 1 (got set " + std::to_string(set) +
                                                             ", generation " + std::to_string(generation) + ")");
    }
    slot_ = &segment_->segment().sets[set];
    header_ = &segment_->segment().header;
  }

  bool valid() const noexcept { return slot_ != nullptr; }
  uint32_t set() const noexcept { return set_; }
  uint32_t generation() const noexcept { return generation_; }
  const std::shared_ptr<ClientSegment>& segment() const noexcept { return segment_; }

  /// Whether the slot is still active with this view's generation (two atomic loads).
  bool registered() const noexcept {
    return slot_ != nullptr && load_atomic(slot_->state) == static_cast<uint32_t>(SetState::kActive) &&
           load_atomic(slot_->generation) == generation_;
  }

  /// Publishes the pose T_W_L (t_W_L_m metres, q_W_L_xyzw a unit quaternion x, y, z, w) measured
  /// at stamp_ns (CLOCK_MONOTONIC, e.g. monotonic_now_ns()), then rings the doorbell. Returns the
  /// pose_seq written (≥ 1, increasing), or 0 when nothing was written because the set is no
  /// longer registered. A non-finite or non-unit pose is written as given; the service answers it
  /// with result_flags::kPoseInvalid and zero forces.
  uint64_t write_pose(const Eigen::Vector3d& t_W_L_m, const Eigen::Vector4d& q_W_L_xyzw, int64_t stamp_ns,
                      Wake wake = Wake::kIfSleeping) const noexcept {
    if (!registered()) return 0;
    PosePayload pose;
    pose.pose_seq = seqlock_published(slot_->pose) + 1;  // the record this write becomes
    pose.stamp_ns = stamp_ns;
    for (int i = 0; i < 3; ++i) pose.t_W_L[i] = t_W_L_m[i];
    for (int i = 0; i < 4; ++i) pose.q_W_L[i] = q_W_L_xyzw[i];
    seqlock_publish(slot_->pose, pose);
    // Doorbell (docs/protocol.md, "Wake-up"): add 1, then wake only a service that sleeps.
    std::atomic_ref<uint32_t>(header_->doorbell).fetch_add(1, std::memory_order_seq_cst);
    if (wake == Wake::kIfSleeping && load_atomic(header_->service_sleeping, std::memory_order_seq_cst) == 1) {
      ::syscall(SYS_futex, &header_->doorbell, FUTEX_WAKE, 1, nullptr, nullptr, 0);
    }
    return pose.pose_seq;
  }

  /// Whether the service serves (state serving, heartbeat younger than 1 s at now_ns) and the set
  /// is still this registration: kOk, kServiceGone or kSetGone.
  ReadStatus health(int64_t now_ns) const noexcept {
    if (slot_ == nullptr) return ReadStatus::kSetGone;
    if (load_atomic(header_->service_state) != static_cast<uint32_t>(ServiceState::kServing) ||
        elapsed_ns(now_ns, load_atomic(header_->heartbeat_ns)) > kServiceGoneAfterNs) {
      return ReadStatus::kServiceGone;
    }
    return registered() ? ReadStatus::kOk : ReadStatus::kSetGone;
  }

  /// Copies the newest result into `out` without waiting and returns out.status. Not kOk → the
  /// forces in `out` are zero: kStale keeps the record (pose_seq, stamps, distances) with its
  /// forces zeroed; the other statuses reset `out` to an empty Result.
  ReadStatus read_latest(Result& out) const noexcept {
    const int64_t now_ns = monotonic_now_ns();
    const ReadStatus alive = health(now_ns);
    if (alive != ReadStatus::kOk) return empty(out, alive, now_ns);
    ResultPayload payload;
    switch (seqlock_read(slot_->result, payload)) {
      case SeqlockRead::kOk: break;
      case SeqlockRead::kEmpty: return empty(out, ReadStatus::kNoneYet, now_ns);
      case SeqlockRead::kBusy: return empty(out, ReadStatus::kBusy, now_ns);
    }
    // A record of the slot's previous registration (the service empties the channel when it
    // assigns a slot, so this is only a reader that raced that) is not ours.
    if (payload.generation != generation_) return empty(out, ReadStatus::kNoneYet, now_ns);
    out.status = ReadStatus::kOk;
    out.flags = payload.flags;
    out.pose_seq = payload.pose_seq;
    out.pose_stamp_ns = payload.pose_stamp_ns;
    out.computed_ns = payload.computed_ns;
    out.read_ns = now_ns;
    out.map_frames = payload.map_frames;
    out.map_stamp_ns = payload.map_stamp_ns;
    out.generation = payload.generation;
    out.point_count = payload.point_count < kMaxPointsPerSet ? payload.point_count : kMaxPointsPerSet;
    out.n_cp = payload.n_cp;
    out.force_R = Eigen::Vector3d(payload.force_R[0], payload.force_R[1], payload.force_R[2]);
    out.torque_R = Eigen::Vector3d(payload.torque_R[0], payload.torque_R[1], payload.torque_R[2]);
    out.wrench_scale = payload.wrench_scale;
    for (size_t i = 0; i < kMaxPointsPerSet; ++i) {
      const PointPayload& p = payload.points[i];
      PointForce& q = out.points[i];
      q.force_W = Eigen::Vector3d(p.force_W[0], p.force_W[1], p.force_W[2]);
      q.distance_m = p.distance_m;
      q.status = p.status;
      q.observed_count = p.observed_count;
    }
    if (elapsed_ns(now_ns, payload.pose_stamp_ns) > load_atomic(header_->stale_after_ns, std::memory_order_relaxed)) {
      out.status = ReadStatus::kStale;
      out.zero_forces();
    }
    return out.status;
  }

  /// Spins (cpu_relax between checks, no system call) until the result of pose `pose_seq` or of
  /// a newer pose is read, the service or the set is gone, or timeout_us passes (≤ 0: one read;
  /// at most kMaxWaitUs).
  /// Returns true when `out` holds the result of pose_seq or newer (out.status is then kOk or
  /// kStale); false otherwise, with `out` holding the newest read and its status — which can be
  /// kOk for an older pose: compare out.pose_seq before using it.
  bool wait_result(uint64_t pose_seq, int64_t timeout_us, Result& out) const noexcept {
    const int64_t deadline_ns = monotonic_now_ns() + std::clamp(timeout_us, int64_t{0}, kMaxWaitUs) * 1000;
    uint64_t seen_published = std::numeric_limits<uint64_t>::max();
    for (;;) {
      // Copy the result only when the service has published since the last copy.
      const uint64_t published = slot_ != nullptr ? seqlock_published(slot_->result) : 0;
      if (published != seen_published) {
        const ReadStatus s = read_latest(out);
        if ((s == ReadStatus::kOk || s == ReadStatus::kStale) && out.pose_seq >= pose_seq) return true;
        if (s == ReadStatus::kServiceGone || s == ReadStatus::kSetGone) return false;
        if (s != ReadStatus::kBusy) seen_published = published;
      } else {
        const ReadStatus alive = health(monotonic_now_ns());
        if (alive != ReadStatus::kOk) {
          empty(out, alive, monotonic_now_ns());
          return false;
        }
      }
      if (monotonic_now_ns() >= deadline_ns) {
        read_latest(out);
        return (out.status == ReadStatus::kOk || out.status == ReadStatus::kStale) && out.pose_seq >= pose_seq;
      }
      cpu_relax();
    }
  }

 private:
  static ReadStatus empty(Result& out, ReadStatus status, int64_t now_ns) noexcept {
    out = Result{};
    out.status = status;
    out.read_ns = now_ns;
    return status;
  }

  std::shared_ptr<ClientSegment> segment_;
  SetSlot* slot_ = nullptr;
  SegmentHeader* header_ = nullptr;
  uint32_t set_ = 0;
  uint32_t generation_ = 0;
};

}  // namespace forcefield::client
