#pragma once
// The real-time plane's shared-memory segment, version 1, exactly as docs/protocol.md ("Real-time
// plane") specifies it: the 256-byte header, 16 set slots of 8192 bytes, and in each slot the
// registration, the pose channel (client → service) and the result channel (service → client),
// both double-buffered seqlocks (seqlock.h). Every offset and size of the document's tables is a
// static_assert below, so a change to a struct that moves a field does not compile.
//
// The structs are plain data; fields marked *atomic* in the document are accessed only through
// load_atomic / store_atomic (std::atomic_ref) — never as plain reads or writes — because another
// process may change them at any time. The registration fields of a set slot are plain: the
// service writes them while the slot is free, before it stores state = active (release), and
// never while the slot is active.
//
// Thread safety: the structs are memory layouts, not objects with rules of their own; the rules of
// each field are those of docs/protocol.md (see realtime_segment.h and realtime_client.h).
#include <array>
#include <atomic>
#include <bit>
#include <climits>
#include <cstddef>
#include <cstdint>
#include <ctime>
#include <limits>
#include <type_traits>

#include "client/seqlock.h"

namespace forcefield::client {

static_assert(std::endian::native == std::endian::little, "the segment is little-endian; so must the host be");

// ---- Constants of version 1.
inline constexpr std::array<uint8_t, 4> kSegmentMagic{'F', 'F', 'R', 'T'};  // "forcefield real time"
inline constexpr uint16_t kSegmentVersion = 1;
inline constexpr uint16_t kSegmentHeaderBytes = 256;
inline constexpr uint32_t kMaxSets = 16;
inline constexpr uint32_t kMaxPointsPerSet = 64;
inline constexpr uint64_t kSetBytes = 8192;
inline constexpr uint64_t kSetsOffset = 256;
inline constexpr uint64_t kSegmentBytes = kSetsOffset + kMaxSets * kSetBytes;  // 131 328
inline constexpr size_t kSetNameBytes = 32;                                    // 31 bytes + NUL
inline constexpr size_t kPoseChannelOffset = 1664;                             // in a set slot
inline constexpr size_t kResultChannelOffset = 1856;                           // in a set slot
inline constexpr size_t kPosePayloadBytes = 72;
inline constexpr size_t kResultPayloadBytes = 2672;
/// Default of the header's stale_after_ns (the service's --stale-after-ms): 20 ms.
inline constexpr int64_t kDefaultStaleAfterNs = 20'000'000;
/// A service whose heartbeat is older than this is gone (1 s).
inline constexpr int64_t kServiceGoneAfterNs = 1'000'000'000;
/// How often a serving service updates heartbeat_ns at least (100 ms).
inline constexpr int64_t kHeartbeatPeriodNs = 100'000'000;

/// The longest wait the segment's calls take (a day, µs): longer timeouts are cut to it, so that
/// timeout_us · 1000 cannot overflow.
inline constexpr int64_t kMaxWaitUs = int64_t{86'400} * 1'000'000;

/// now_ns − then_ns without overflow: the stamps come from shared memory that another process
/// may fill with any value, so the difference saturates at the int64 limits instead of being
/// undefined behaviour.
constexpr int64_t elapsed_ns(int64_t now_ns, int64_t then_ns) noexcept {
  int64_t d = 0;
  if (__builtin_sub_overflow(now_ns, then_ns, &d)) {
    return then_ns < 0 ? std::numeric_limits<int64_t>::max() : std::numeric_limits<int64_t>::min();
  }
  return d;
}

enum class ServiceState : uint32_t { kStarting = 0, kServing = 1, kStopped = 2 };
enum class SetState : uint32_t { kFree = 0, kActive = 1 };

/// Bits of ResultPayload::flags.
namespace result_flags {
inline constexpr uint32_t kPoseInvalid = 1u << 0;  // non-finite or non-unit quaternion: no forces
inline constexpr uint32_t kMapChanged = 1u << 1;   // the volume changed during the query: forces zero
}  // namespace result_flags

/// CLOCK_MONOTONIC in nanoseconds: the segment's one clock (stamps, heartbeat, staleness). A
/// vDSO call on Linux x86-64 and AArch64 (no system call) where the clock source allows it.
inline int64_t monotonic_now_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// ---- Atomic access to a field of the segment (the fields the document marks atomic).
template <class T>
inline T load_atomic(T& field, std::memory_order order = std::memory_order_acquire) noexcept {
  return std::atomic_ref<T>(field).load(order);
}
template <class T>
inline void store_atomic(T& field, T value, std::memory_order order = std::memory_order_release) noexcept {
  std::atomic_ref<T>(field).store(value, order);
}

// ---- Payloads (plain values; they cross the channel as 8-byte words).

/// Pose channel payload: the pose T_W_L of the set's link frame L at stamp_ns.
struct PosePayload {
  uint64_t pose_seq;            // the client's counter, ≥ 1, increasing (the channel's record number)
  int64_t stamp_ns;             // when the pose was measured, CLOCK_MONOTONIC
  std::array<double, 3> t_W_L;  // origin of L in W, metres
  std::array<double, 4> q_W_L;  // rotation of L in W, quaternion x, y, z, w
};

/// One control point's force in a result.
struct PointPayload {
  std::array<double, 3> force_W;  // world axes, 1/m
  double distance_m;              // signed distance at the point, metres
  uint32_t status;                // force_status bits (docs/forces.md)
  uint32_t observed_count;        // observed cells of the neighbourhood
};

/// Result channel payload: the forces of one pose.
struct ResultPayload {
  uint64_t pose_seq;               // the pose this result was computed from
  int64_t pose_stamp_ns;           // that pose's stamp_ns
  int64_t computed_ns;             // when the service wrote the result
  uint64_t map_frames;             // frames complete in the map the query read
  int64_t map_stamp_ns;            // sensor stamp of the newest of them (INT64_MIN when none)
  uint32_t generation;             // the slot's generation when computed
  uint32_t point_count;            // points of the set
  uint32_t flags;                  // result_flags
  uint32_t n_cp;                   // control points in the wrench (eq. 16)
  std::array<double, 3> force_R;   // the wrench's force, R axes, 1/m
  std::array<double, 3> torque_R;  // its torque about R's origin, R axes, 1/m · m
  double wrench_scale;             // the clamping factor of eq. 18 (1 = none)
  std::array<PointPayload, kMaxPointsPerSet> points;
};

using PoseChannel = SeqlockChannel<sizeof(PosePayload)>;
using ResultChannel = SeqlockChannel<sizeof(ResultPayload)>;

// ---- The segment.

/// Segment header (offset 0, 256 bytes, written by the service).
struct SegmentHeader {
  std::array<uint8_t, 4> magic;       // "FFRT"
  uint16_t version;                   // 1
  uint16_t header_bytes;              // 256
  uint32_t max_sets;                  // 16
  uint32_t max_points;                // 64 (points per set)
  uint64_t segment_bytes;             // 131 328
  uint64_t set_bytes;                 // 8192
  uint64_t sets_offset;               // 256
  uint32_t service_pid;               // the service's process id
  uint32_t service_state;             // atomic: ServiceState
  int64_t heartbeat_ns;               // atomic: the service's clock at its last sign of life
  uint32_t doorbell;                  // atomic, a futex word: clients add 1 after every pose
  uint32_t service_sleeping;          // atomic: 1 while the service waits on doorbell
  int64_t stale_after_ns;             // results whose pose is older than this are stale
  std::array<uint8_t, 184> reserved;  // 0
};

/// Set slot s, at sets_offset + s · set_bytes.
struct SetSlot {
  uint32_t state;                                           // atomic: SetState
  uint32_t point_count;                                     // 1 … max_points
  uint32_t generation;                                      // atomic: +1 at every assignment
  uint32_t owner_pid;                                       // from register_set, 0 if not given
  std::array<char, kSetNameBytes> name;                     // UTF-8, NUL-padded
  std::array<uint8_t, 16> reserved0;                        // 0
  std::array<double, 3> t_L_R;                              // origin of R in L, metres
  std::array<double, 4> q_L_R;                              // rotation of R in L, x, y, z, w
  std::array<uint8_t, 8> reserved1;                         // 0
  std::array<std::array<double, 3>, kMaxPointsPerSet> p_L;  // control points in L, metres
  PoseChannel pose;                                         // client → service
  std::array<uint8_t, 16> reserved2;                        // 0
  ResultChannel result;                                     // service → client
  std::array<uint8_t, 960> reserved3;                       // 7232 … 8192
};

struct Segment {
  SegmentHeader header;
  std::array<SetSlot, kMaxSets> sets;
};

// ---- The document's tables, checked. (offsetof on these standard-layout structs is exact.)
static_assert(std::is_standard_layout_v<Segment> && std::is_trivially_copyable_v<Segment>);
static_assert(std::is_standard_layout_v<ResultPayload> && std::is_standard_layout_v<PosePayload>);

static_assert(offsetof(SegmentHeader, magic) == 0);
static_assert(offsetof(SegmentHeader, version) == 4);
static_assert(offsetof(SegmentHeader, header_bytes) == 6);
static_assert(offsetof(SegmentHeader, max_sets) == 8);
static_assert(offsetof(SegmentHeader, max_points) == 12);
static_assert(offsetof(SegmentHeader, segment_bytes) == 16);
static_assert(offsetof(SegmentHeader, set_bytes) == 24);
static_assert(offsetof(SegmentHeader, sets_offset) == 32);
static_assert(offsetof(SegmentHeader, service_pid) == 40);
static_assert(offsetof(SegmentHeader, service_state) == 44);
static_assert(offsetof(SegmentHeader, heartbeat_ns) == 48);
static_assert(offsetof(SegmentHeader, doorbell) == 56);
static_assert(offsetof(SegmentHeader, service_sleeping) == 60);
static_assert(offsetof(SegmentHeader, stale_after_ns) == 64);
static_assert(offsetof(SegmentHeader, reserved) == 72);
static_assert(sizeof(SegmentHeader) == kSegmentHeaderBytes);

static_assert(offsetof(SetSlot, state) == 0);
static_assert(offsetof(SetSlot, point_count) == 4);
static_assert(offsetof(SetSlot, generation) == 8);
static_assert(offsetof(SetSlot, owner_pid) == 12);
static_assert(offsetof(SetSlot, name) == 16);
static_assert(offsetof(SetSlot, reserved0) == 48);
static_assert(offsetof(SetSlot, t_L_R) == 64);
static_assert(offsetof(SetSlot, q_L_R) == 88);
static_assert(offsetof(SetSlot, reserved1) == 120);
static_assert(offsetof(SetSlot, p_L) == 128);
static_assert(offsetof(SetSlot, pose) == kPoseChannelOffset);
static_assert(offsetof(SetSlot, reserved2) == 1840);
static_assert(offsetof(SetSlot, result) == kResultChannelOffset);
static_assert(offsetof(SetSlot, reserved3) == 7232);  // "the bytes from 7232 to 8192 are reserved"
static_assert(sizeof(SetSlot) == kSetBytes);

static_assert(offsetof(Segment, header) == 0);
static_assert(offsetof(Segment, sets) == kSetsOffset);
static_assert(sizeof(Segment) == kSegmentBytes && kSegmentBytes == 131'328);

// Channels: published at 0, reserved at 8, slot 0 seq at 16, payload at 24, slot 1 seq at 24 + P.
static_assert(offsetof(PoseChannel, published) == 0 && offsetof(PoseChannel, reserved) == 8);
static_assert(offsetof(PoseChannel, slot) == 16 && offsetof(PoseChannel::Slot, payload) == 8);
static_assert(sizeof(PoseChannel::Slot) == 8 + kPosePayloadBytes);  // slot 1 seq at 24 + P
static_assert(sizeof(PoseChannel) == 176);
static_assert(offsetof(ResultChannel, slot) == 16 && offsetof(ResultChannel::Slot, payload) == 8);
static_assert(sizeof(ResultChannel::Slot) == 8 + kResultPayloadBytes);
static_assert(sizeof(ResultChannel) == 5376);

static_assert(offsetof(PosePayload, pose_seq) == 0);
static_assert(offsetof(PosePayload, stamp_ns) == 8);
static_assert(offsetof(PosePayload, t_W_L) == 16);
static_assert(offsetof(PosePayload, q_W_L) == 40);
static_assert(sizeof(PosePayload) == kPosePayloadBytes);

static_assert(offsetof(PointPayload, force_W) == 0);
static_assert(offsetof(PointPayload, distance_m) == 24);
static_assert(offsetof(PointPayload, status) == 32);
static_assert(offsetof(PointPayload, observed_count) == 36);
static_assert(sizeof(PointPayload) == 40);

static_assert(offsetof(ResultPayload, pose_seq) == 0);
static_assert(offsetof(ResultPayload, pose_stamp_ns) == 8);
static_assert(offsetof(ResultPayload, computed_ns) == 16);
static_assert(offsetof(ResultPayload, map_frames) == 24);
static_assert(offsetof(ResultPayload, map_stamp_ns) == 32);
static_assert(offsetof(ResultPayload, generation) == 40);
static_assert(offsetof(ResultPayload, point_count) == 44);
static_assert(offsetof(ResultPayload, flags) == 48);
static_assert(offsetof(ResultPayload, n_cp) == 52);
static_assert(offsetof(ResultPayload, force_R) == 56);
static_assert(offsetof(ResultPayload, torque_R) == 80);
static_assert(offsetof(ResultPayload, wrench_scale) == 104);
static_assert(offsetof(ResultPayload, points) == 112);
static_assert(sizeof(ResultPayload) == kResultPayloadBytes);

// Atomic fields are naturally aligned (std::atomic_ref's requirement) given an 8-aligned segment.
static_assert(alignof(Segment) == 8 && std::atomic_ref<uint64_t>::required_alignment <= 8);

}  // namespace forcefield::client
