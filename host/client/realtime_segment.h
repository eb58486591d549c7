#pragma once
// The real-time segment in POSIX shared memory (docs/protocol.md, "Real-time plane"), from each
// side: ServiceSegment creates and owns it in the service (header, set slots, reading poses,
// publishing results, heartbeat, the doorbell wait); ClientSegment attaches to it in a client and
// refuses a segment it cannot trust (another owner, permissions, magic, version, layout). The
// client's per-set real-time calls are RealtimeSet (realtime_client.h).
#include <sys/types.h>

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "client/realtime_layout.h"

namespace forcefield::client {

/// Bit s set ⇔ set slot s (kMaxSets = 16 fit).
using SetMask = uint32_t;

/// What register_set asks for (docs/protocol.md, "Register and unregister a control-point set").
/// Thread safety: a plain value (as are AssignedSet and SetMask).
struct SetRegistration {
  std::string name;                                          // 1 … 31 bytes of [A-Za-z0-9_.-]
  std::vector<Eigen::Vector3d> points_L;                     // 1 … 64 points in L, metres
  Eigen::Vector3d t_L_R_m = Eigen::Vector3d::Zero();         // origin of R in L
  Eigen::Vector4d q_L_R_xyzw = Eigen::Vector4d(0, 0, 0, 1);  // rotation of R in L (normalised when stored)
  uint32_t owner_pid = 0;                                    // the client's process id, 0 if not given
};

/// register_set's bounds (docs/protocol.md): ‖p_L‖ ≤ 10 m, ‖t_L_R‖ ≤ 10 m, | ‖q_L_R‖ − 1 | ≤ 1e-3.
inline constexpr double kMaxSetPointNormM = 10.0;
inline constexpr double kMaxSetTranslationM = 10.0;
inline constexpr double kSetQuaternionNormTolerance = 1e-3;

/// Throws ClientError{kInvalidArgument}, naming the field, unless `registration` is within the
/// bounds above (name, 1 … kMaxPointsPerSet finite points, finite T_L_R).
void validate_registration(const SetRegistration& registration);

struct AssignedSet {
  uint32_t set = 0;         // slot index
  uint32_t generation = 0;  // ≥ 1
};

/// The service's side of the segment: creates it, fills the header, assigns and frees set slots,
/// reads the clients' poses, publishes results, keeps the heartbeat and waits on the doorbell.
/// Destruction marks the service stopped, unmaps the segment and unlinks its name (only if the
/// name still refers to this segment).
///
/// Thread safety: one thread at a time (the service's real-time loop, or callers serialising
/// with a mutex) for every member except heartbeat() and set_state(), which are single atomic
/// stores and may run on any thread at any time. Not copyable or movable (it owns a mapping and a
/// name); hold it in a std::optional or std::unique_ptr.
class ServiceSegment {
 public:
  /// Creates `shm_name` ("/forcefield-<uid>-<name>") with shm_open(O_CREAT | O_EXCL, 0600),
  /// fchmod 0600, ftruncate to kSegmentBytes, and maps it; state starting, heartbeat now, every
  /// slot free. If the name exists: a segment whose service_pid is alive and whose state is not
  /// stopped is refused with ClientError{kSegmentInUse}; a dead service's segment is unlinked and
  /// created anew, and takeover_notice() says so. A segment of another user, or one that is not a
  /// version-1 forcefield segment, is refused (kUnsafePath, kSegmentMismatch) naming the file to
  /// remove. stale_after_ns > 0 goes into the header.
  explicit ServiceSegment(std::string shm_name, int64_t stale_after_ns = kDefaultStaleAfterNs);
  ~ServiceSegment();
  ServiceSegment(const ServiceSegment&) = delete;
  ServiceSegment& operator=(const ServiceSegment&) = delete;

  const std::string& name() const noexcept { return name_; }
  /// Empty, or the sentence to log when a dead service's segment was replaced.
  const std::string& takeover_notice() const noexcept { return takeover_notice_; }
  /// The mapped segment (for tests and diagnostics; write only what the protocol lets the service write).
  Segment& segment() noexcept { return *segment_; }

  /// service_state = `state` (release); kServing also refreshes the heartbeat first.
  void set_state(ServiceState state) noexcept;
  /// heartbeat_ns = now_ns (release). Call at least every kHeartbeatPeriodNs while serving.
  void heartbeat(int64_t now_ns = monotonic_now_ns()) noexcept;

  /// Claims a free slot: generation + 1 (never 0), the registration written, both channels
  /// emptied, then state = active (release) — in that order, so a client that sees the slot
  /// active and its generation sees the registration. std::nullopt when all kMaxSets are active.
  /// Throws ClientError{kInvalidArgument} for a registration the protocol does not allow.
  std::optional<AssignedSet> assign_set(const SetRegistration& registration);
  /// Frees `set` if it is active with `generation`; returns whether it did.
  bool free_set(uint32_t set, uint32_t generation) noexcept;
  /// Frees every active set whose owner_pid names a process that no longer exists (kill(pid, 0)
  /// fails with ESRCH); returns the sets freed.
  SetMask free_sets_of_dead_owners() noexcept;

  /// Whether the service assigned `set` and has not freed it, and its generation. These, the
  /// registration and every decision below come from the service's own record, never from the
  /// slot's bytes: a client can write all of its slot (state, generation, registration), and
  /// what it scribbles there changes nothing the service computes.
  bool set_active(uint32_t set) const noexcept;
  uint32_t set_generation(uint32_t set) const noexcept;
  /// The registration of an active set, as assign_set received it (the quaternion normalised).
  /// Throws ClientError{kInvalidArgument} for a set that is not active.
  const SetRegistration& registration(uint32_t set) const;

  /// Reads the newest pose of every active set; bit s of the result is set, and poses[s] holds
  /// it, when set s has a pose_seq newer than the last one this call returned for it. A channel
  /// the writer keeps busy is skipped and read at the next call. No allocation, no system call.
  SetMask read_new_poses(std::array<PosePayload, kMaxSets>& poses) noexcept;
  /// Publishes `result` on set's result channel if the slot is active with result.generation;
  /// returns whether it did. No allocation, no system call.
  bool publish_result(uint32_t set, const ResultPayload& result) noexcept;

  /// Sleeps until a client rings the doorbell (a pose was written) or `timeout_us` passes,
  /// with the protocol's futex handshake: service_sleeping = 1, re-read doorbell, FUTEX_WAIT only
  /// if unchanged, service_sleeping = 0. Returns true when the doorbell changed since the last
  /// call returned (at once if it already has), false after the timeout. timeout_us ≤ 0 only
  /// checks; above kMaxWaitUs it waits kMaxWaitUs. Spurious wake-ups and signals do not end the wait
  /// early.
  bool wait_for_pose(int64_t timeout_us) noexcept;

 private:
  std::string name_;
  std::string takeover_notice_;
  Segment* segment_ = nullptr;
  dev_t device_ = 0;  // identity of the file, so the destructor unlinks only its own segment
  ino_t inode_ = 0;
  uint32_t seen_doorbell_ = 0;
  std::array<uint64_t, kMaxSets> last_pose_seq_{};
  struct OwnedSet {
    bool active = false;
    uint32_t generation = 0;
    SetRegistration registration;
  };
  std::array<OwnedSet, kMaxSets> owned_{};
};

/// The service's check of a pose a client wrote (docs/protocol.md, "Pose record"), the same as the
/// ingest plane's for camera poses: t_W_L and q_W_L finite, ‖t_W_L‖ ≤ kMaxPoseTranslationM,
/// | ‖q_W_L‖ − 1 | ≤ kPoseQuaternionNormTolerance. Returns T_W_L (the quaternion normalised), or
/// std::nullopt for a pose outside those bounds. No allocation.
inline constexpr double kMaxPoseTranslationM = 1000.0;
inline constexpr double kPoseQuaternionNormTolerance = 1e-3;
std::optional<Eigen::Isometry3d> checked_pose(const PosePayload& pose) noexcept;

/// A client's mapping of a service's segment. The constructor opens `shm_name` O_RDWR and
/// refuses it (ClientError) unless it is owned by this user with mode 0600 (kUnsafePath: a
/// segment another user can write could feed the robot false forces), is exactly
/// kSegmentBytes long and its header has this library's magic, version, header_bytes, set_bytes,
/// sets_offset, max_sets, max_points and segment_bytes (kSegmentMismatch, naming the field and both
/// values). The pages are prefaulted (MAP_POPULATE) and, where RLIMIT_MEMLOCK allows, locked, so
/// the real-time calls take no page faults.
///
/// Thread safety: immutable after construction; segment() may be used from any thread under the
/// rules of each field (realtime_client.h). Not copyable or movable; share it by std::shared_ptr.
class ClientSegment {
 public:
  explicit ClientSegment(std::string shm_name);
  ~ClientSegment();
  ClientSegment(const ClientSegment&) = delete;
  ClientSegment& operator=(const ClientSegment&) = delete;

  const std::string& name() const noexcept { return name_; }
  Segment& segment() const noexcept { return *segment_; }
  /// Whether mlock succeeded (false: the pages are mapped but may be paged out under pressure).
  bool memory_locked() const noexcept { return locked_; }

 private:
  std::string name_;
  Segment* segment_ = nullptr;
  bool locked_ = false;
};

/// Throws ClientError{kInvalidArgument} unless `shm_name` is a POSIX shared-memory name: '/'
/// followed by 1 … 254 bytes with no other '/' and no NUL.
void validate_segment_name(const std::string& shm_name);

}  // namespace forcefield::client
