#include "client/realtime_segment.h"

#include <fcntl.h>
#include <linux/futex.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "client/client_error.h"
#include "client/endpoints.h"

namespace forcefield::client {
namespace {

// Closes a file descriptor when it goes out of scope.
class Fd {
 public:
  explicit Fd(int fd) : fd_(fd) {}
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  int get() const { return fd_; }

 private:
  int fd_;
};

// Unmaps a mapping unless released.
class Mapping {
 public:
  Mapping(void* address, size_t bytes) : address_(address), bytes_(bytes) {}
  ~Mapping() {
    if (address_ != nullptr) ::munmap(address_, bytes_);
  }
  Mapping(const Mapping&) = delete;
  Mapping& operator=(const Mapping&) = delete;
  void* get() const { return address_; }
  void* release() {
    void* a = address_;
    address_ = nullptr;
    return a;
  }

 private:
  void* address_;
  size_t bytes_;
};

std::string shm_file(const std::string& name) { return "/dev/shm" + name; }

std::string octal_mode(mode_t mode) {
  char text[8];
  std::snprintf(text, sizeof text, "%04o", static_cast<unsigned>(mode & 07777));
  return text;
}

std::string magic_text(const std::array<uint8_t, 4>& magic) {
  std::string text;
  for (const uint8_t b : magic) {
    if (b >= 0x20 && b < 0x7f) {
      text += static_cast<char>(b);
    } else {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", b);
      text += hex;
    }
  }
  return text;
}

const char* state_name(uint32_t state) {
  switch (static_cast<ServiceState>(state)) {
    case ServiceState::kStarting: return "starting";
    case ServiceState::kServing: return "serving";
    case ServiceState::kStopped: return "stopped";
  }
  return "unknown";
}

// Whether a process with this id exists. EPERM (it exists, and is another user's) counts as
// existing: taking over a segment whose owner may still be alive is the worse mistake.
bool process_exists(uint32_t pid) {
  if (pid == 0 || pid > static_cast<uint32_t>(INT32_MAX)) return false;
  return ::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM;
}

// The header fields a version-1 reader insists on; returns "" when they match, else the mismatch.
std::string header_mismatch(const SegmentHeader& h) {
  auto differs = [](const char* field, uint64_t got, uint64_t want) {
    return std::string("has ") + field + " " + std::to_string(got) + " where version 1 has " + std::to_string(want);
  };
  if (h.magic != kSegmentMagic) {
    return "has magic '" + magic_text(h.magic) + "', not '" + magic_text(kSegmentMagic) +
           "': it is not a forcefield real-time segment";
  }
  if (h.version != kSegmentVersion) {
    return "has version " + std::to_string(h.version) + "; this build speaks version " +
           std::to_string(kSegmentVersion) + " (docs/protocol.md): the service and the client must be built alike";
  }
  if (h.header_bytes != kSegmentHeaderBytes) return differs("header_bytes", h.header_bytes, kSegmentHeaderBytes);
  if (h.set_bytes != kSetBytes) return differs("set_bytes", h.set_bytes, kSetBytes);
  if (h.sets_offset != kSetsOffset) return differs("sets_offset", h.sets_offset, kSetsOffset);
  if (h.max_sets != kMaxSets) return differs("max_sets", h.max_sets, kMaxSets);
  if (h.max_points != kMaxPointsPerSet) return differs("max_points", h.max_points, kMaxPointsPerSet);
  if (h.segment_bytes != kSegmentBytes) return differs("segment_bytes", h.segment_bytes, kSegmentBytes);
  return {};
}

// A segment named `name` exists. Returns the notice when it belonged to a dead service and was
// unlinked; throws when it must be left alone.
std::string remove_dead_segment(const std::string& name) {
  const int raw = ::shm_open(name.c_str(), O_RDWR | O_CLOEXEC, 0);
  if (raw < 0) {
    if (errno == ENOENT) return {};  // gone meanwhile: create it
    if (errno == EACCES) {
      throw ClientError(ClientFailure::kUnsafePath, "the real-time segment " + name +
                                                        " exists and this user cannot open it; another user made it "
                                                        "(remove " +
                                                        shm_file(name) + " as that user or root)");
    }
    throw_system_error("shm_open " + name, errno);
  }
  const Fd fd(raw);
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0) throw_system_error("fstat " + name, errno);
  if (st.st_uid != ::geteuid()) {
    throw ClientError(ClientFailure::kUnsafePath, "the real-time segment " + name + " is owned by uid " +
                                                      std::to_string(st.st_uid) + ", not by this user; remove " +
                                                      shm_file(name) + " as that user or root");
  }
  const std::string remove_hint = "; if no service uses it, remove " + shm_file(name);
  if (st.st_size < static_cast<off_t>(kSegmentHeaderBytes)) {
    throw ClientError(ClientFailure::kSegmentMismatch, "the real-time segment " + name + " exists with " +
                                                           std::to_string(st.st_size) +
                                                           " bytes, too few for a forcefield segment" + remove_hint);
  }
  void* address = ::mmap(nullptr, kSegmentHeaderBytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd.get(), 0);
  if (address == MAP_FAILED) throw_system_error("mmap " + name, errno);
  const Mapping mapping(address, kSegmentHeaderBytes);
  auto& header = *static_cast<SegmentHeader*>(address);
  const std::string mismatch = header_mismatch(header);
  if (!mismatch.empty() && (header.magic != kSegmentMagic || header.version != kSegmentVersion)) {
    throw ClientError(ClientFailure::kSegmentMismatch,
                      "the real-time segment " + name + " exists and " + mismatch + remove_hint);
  }
  const uint32_t pid = header.service_pid;
  const uint32_t state = load_atomic(header.service_state);
  if (state != static_cast<uint32_t>(ServiceState::kStopped) && process_exists(pid)) {
    throw ClientError(ClientFailure::kSegmentInUse,
                      "the real-time segment " + name + " belongs to a running service (pid " + std::to_string(pid) +
                          ", " + state_name(state) +
                          "); stop it first (forcefield client stop) or give this service another --name");
  }
  if (::shm_unlink(name.c_str()) != 0 && errno != ENOENT) throw_system_error("shm_unlink " + name, errno);
  return "replaced the real-time segment " + name + " left by service pid " + std::to_string(pid) + ", which " +
         (state == static_cast<uint32_t>(ServiceState::kStopped) ? "had stopped" : "is no longer running");
}

void zero_words(std::span<uint64_t> words) noexcept {
  for (uint64_t& w : words) store_atomic(w, uint64_t{0}, std::memory_order_relaxed);
}

template <size_t N>
void empty_channel(SeqlockChannel<N>& channel) noexcept {
  store_atomic(channel.published, uint64_t{0});
  for (auto& slot : channel.slot) {
    store_atomic(slot.seq, uint64_t{0});
    zero_words(slot.payload);
  }
}

}  // namespace

void validate_segment_name(const std::string& shm_name) {
  const bool ok = shm_name.size() >= 2 && shm_name.size() <= 255 && shm_name.front() == '/' &&
                  shm_name.find('/', 1) == std::string::npos && shm_name.find('\0') == std::string::npos;
  if (!ok) {
    throw ClientError(ClientFailure::kInvalidArgument,
                      "'" + shm_name + "' is not a shared-memory name ('/' then 1 to 254 bytes without '/')");
  }
}

void validate_registration(const SetRegistration& r) {
  validate_name(r.name, "set name");
  auto fail = [&](const std::string& what) {
    throw ClientError(ClientFailure::kInvalidArgument, "set '" + r.name + "': " + what);
  };
  if (r.points_L.empty() || r.points_L.size() > kMaxPointsPerSet) {
    fail("points_L has " + std::to_string(r.points_L.size()) + " points; accepted: 1 to " +
         std::to_string(kMaxPointsPerSet));
  }
  for (size_t i = 0; i < r.points_L.size(); ++i) {
    const Eigen::Vector3d& p = r.points_L[i];
    if (!p.allFinite() || p.norm() > kMaxSetPointNormM) {
      fail("points_L[" + std::to_string(i) + "] is not finite within " + std::to_string(int(kMaxSetPointNormM)) +
           " m of L's origin");
    }
  }
  if (!r.t_L_R_m.allFinite() || r.t_L_R_m.norm() > kMaxSetTranslationM) {
    fail("T_L_R.t is not finite within " + std::to_string(int(kMaxSetTranslationM)) + " m");
  }
  if (!r.q_L_R_xyzw.allFinite() || std::abs(r.q_L_R_xyzw.norm() - 1.0) > kSetQuaternionNormTolerance) {
    fail("T_L_R.q is not a unit quaternion (| |q| - 1 | must be at most 1e-3)");
  }
}

// ---------------------------------------------------------------------------------------------
// ServiceSegment

ServiceSegment::ServiceSegment(std::string shm_name, int64_t stale_after_ns) : name_(std::move(shm_name)) {
  validate_segment_name(name_);
  if (stale_after_ns <= 0) {
    throw ClientError(ClientFailure::kInvalidArgument,
                      "stale_after_ns = " + std::to_string(stale_after_ns) + "; it must be positive");
  }
  int raw = ::shm_open(name_.c_str(), O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
  if (raw < 0 && errno == EEXIST) {
    takeover_notice_ = remove_dead_segment(name_);
    raw = ::shm_open(name_.c_str(), O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
    if (raw < 0 && errno == EEXIST) {
      throw ClientError(ClientFailure::kSegmentInUse,
                        "the real-time segment " + name_ + " was created again by another process meanwhile");
    }
  }
  if (raw < 0) throw_system_error("shm_open " + name_ + " (O_CREAT | O_EXCL)", errno);
  const Fd fd(raw);
  try {
    // shm_open's mode went through the umask, which can only remove bits; state it exactly.
    if (::fchmod(fd.get(), 0600) != 0) throw_system_error("fchmod 0600 " + name_, errno);
    if (::ftruncate(fd.get(), static_cast<off_t>(kSegmentBytes)) != 0) {
      throw_system_error("ftruncate " + name_ + " to " + std::to_string(kSegmentBytes) + " bytes", errno);
    }
    struct stat st {};
    if (::fstat(fd.get(), &st) != 0) throw_system_error("fstat " + name_, errno);
    device_ = st.st_dev;
    inode_ = st.st_ino;
    void* address = ::mmap(nullptr, kSegmentBytes, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_POPULATE, fd.get(), 0);
    if (address == MAP_FAILED) throw_system_error("mmap " + name_, errno);
    segment_ = static_cast<Segment*>(address);
  } catch (...) {
    ::shm_unlink(name_.c_str());
    throw;
  }
  // Touch every page (the file is new and only this process has it) so none is allocated on the
  // real-time path, then fill the header.
  std::memset(static_cast<void*>(segment_), 0, kSegmentBytes);
  SegmentHeader& h = segment_->header;
  h.magic = kSegmentMagic;
  h.version = kSegmentVersion;
  h.header_bytes = kSegmentHeaderBytes;
  h.max_sets = kMaxSets;
  h.max_points = kMaxPointsPerSet;
  h.segment_bytes = kSegmentBytes;
  h.set_bytes = kSetBytes;
  h.sets_offset = kSetsOffset;
  h.service_pid = static_cast<uint32_t>(::getpid());
  store_atomic(h.stale_after_ns, stale_after_ns);
  store_atomic(h.doorbell, 0u);
  store_atomic(h.service_sleeping, 0u);
  heartbeat();
  store_atomic(h.service_state, static_cast<uint32_t>(ServiceState::kStarting));
}

ServiceSegment::~ServiceSegment() {
  set_state(ServiceState::kStopped);
  // Unlink the name only while it still refers to this segment (a service that took the name
  // over after deciding this one was dead must keep its own).
  const int raw = ::shm_open(name_.c_str(), O_RDONLY | O_CLOEXEC, 0);
  if (raw >= 0) {
    const Fd fd(raw);
    struct stat st {};
    if (::fstat(fd.get(), &st) == 0 && st.st_dev == device_ && st.st_ino == inode_) ::shm_unlink(name_.c_str());
  }
  ::munmap(static_cast<void*>(segment_), kSegmentBytes);
}

void ServiceSegment::set_state(ServiceState state) noexcept {
  if (state == ServiceState::kServing) heartbeat();
  store_atomic(segment_->header.service_state, static_cast<uint32_t>(state));
}

void ServiceSegment::heartbeat(int64_t now_ns) noexcept { store_atomic(segment_->header.heartbeat_ns, now_ns); }

std::optional<AssignedSet> ServiceSegment::assign_set(const SetRegistration& r) {
  validate_registration(r);
  for (uint32_t s = 0; s < kMaxSets; ++s) {
    OwnedSet& owned = owned_[s];
    if (owned.active) continue;
    uint32_t generation = owned.generation + 1;
    if (generation == 0) generation = 1;  // after 2³² assignments
    SetSlot& slot = segment_->sets[s];
    // Taken from the client's side too, so that a client of the slot's previous generation sees it end.
    store_atomic(slot.state, static_cast<uint32_t>(SetState::kFree));
    // The registration: plain fields, written while the slot is free.
    slot.point_count = static_cast<uint32_t>(r.points_L.size());
    slot.owner_pid = r.owner_pid;
    slot.name.fill('\0');
    std::memcpy(slot.name.data(), r.name.data(), r.name.size());
    slot.reserved0.fill(0);
    const Eigen::Vector4d q = r.q_L_R_xyzw.normalized();
    for (int i = 0; i < 3; ++i) slot.t_L_R[i] = r.t_L_R_m[i];
    for (int i = 0; i < 4; ++i) slot.q_L_R[i] = q[i];
    slot.reserved1.fill(0);
    for (size_t i = 0; i < kMaxPointsPerSet; ++i) {
      for (int a = 0; a < 3; ++a) slot.p_L[i][a] = i < r.points_L.size() ? r.points_L[i][a] : 0.0;
    }
    // Both channels empty (atomically: a client of the slot's previous generation may still read them).
    empty_channel(slot.pose);
    empty_channel(slot.result);
    last_pose_seq_[s] = 0;
    // The service's own record, which is what it trusts: a client can write every byte of the slot.
    owned.registration = r;
    owned.registration.q_L_R_xyzw = q;
    owned.generation = generation;
    owned.active = true;
    store_atomic(slot.generation, generation);
    store_atomic(slot.state, static_cast<uint32_t>(SetState::kActive));
    return AssignedSet{s, generation};
  }
  return std::nullopt;
}

bool ServiceSegment::free_set(uint32_t set, uint32_t generation) noexcept {
  if (set >= kMaxSets || !owned_[set].active || owned_[set].generation != generation) return false;
  owned_[set].active = false;
  store_atomic(segment_->sets[set].state, static_cast<uint32_t>(SetState::kFree));
  return true;
}

SetMask ServiceSegment::free_sets_of_dead_owners() noexcept {
  SetMask freed = 0;
  for (uint32_t s = 0; s < kMaxSets; ++s) {
    const uint32_t pid = owned_[s].registration.owner_pid;
    if (!owned_[s].active || pid == 0) continue;
    if (pid > static_cast<uint32_t>(INT32_MAX) || (::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH)) {
      owned_[s].active = false;
      store_atomic(segment_->sets[s].state, static_cast<uint32_t>(SetState::kFree));
      freed |= SetMask{1} << s;
    }
  }
  return freed;
}

bool ServiceSegment::set_active(uint32_t set) const noexcept { return set < kMaxSets && owned_[set].active; }

uint32_t ServiceSegment::set_generation(uint32_t set) const noexcept {
  return set < kMaxSets ? owned_[set].generation : 0;
}

const SetRegistration& ServiceSegment::registration(uint32_t set) const {
  if (!set_active(set)) {
    throw ClientError(ClientFailure::kInvalidArgument, "set " + std::to_string(set) + " is not active");
  }
  return owned_[set].registration;
}

std::optional<Eigen::Isometry3d> checked_pose(const PosePayload& p) noexcept {
  const Eigen::Vector3d t(p.t_W_L[0], p.t_W_L[1], p.t_W_L[2]);
  const Eigen::Vector4d q(p.q_W_L[0], p.q_W_L[1], p.q_W_L[2], p.q_W_L[3]);
  if (!t.allFinite() || !q.allFinite() || !(t.norm() <= kMaxPoseTranslationM) ||
      !(std::abs(q.norm() - 1.0) <= kPoseQuaternionNormTolerance)) {
    return std::nullopt;
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized().toRotationMatrix();
  T.translation() = t;
  return T;
}

SetMask ServiceSegment::read_new_poses(std::array<PosePayload, kMaxSets>& poses) noexcept {
  SetMask fresh = 0;
  for (uint32_t s = 0; s < kMaxSets; ++s) {
    if (!owned_[s].active) continue;
    SetSlot& slot = segment_->sets[s];
    PosePayload pose;
    if (seqlock_read(slot.pose, pose) != SeqlockRead::kOk || pose.pose_seq <= last_pose_seq_[s]) continue;
    last_pose_seq_[s] = pose.pose_seq;
    poses[s] = pose;
    fresh |= SetMask{1} << s;
  }
  return fresh;
}

bool ServiceSegment::publish_result(uint32_t set, const ResultPayload& result) noexcept {
  if (set >= kMaxSets || !owned_[set].active || owned_[set].generation != result.generation) return false;
  seqlock_publish(segment_->sets[set].result, result);
  return true;
}

bool ServiceSegment::wait_for_pose(int64_t timeout_us) noexcept {
  SegmentHeader& h = segment_->header;
  uint32_t bell = load_atomic(h.doorbell, std::memory_order_seq_cst);
  if (bell == seen_doorbell_ && timeout_us > 0) {
    const int64_t deadline_ns = monotonic_now_ns() + std::min(timeout_us, kMaxWaitUs) * 1000;
    // The handshake: announce the sleep, then re-read the doorbell. A client adds to the doorbell
    // and then reads service_sleeping (both sequentially consistent), so either it sees 1 and
    // wakes us, or we see its increment here and do not sleep.
    store_atomic(h.service_sleeping, 1u, std::memory_order_seq_cst);
    for (;;) {
      bell = load_atomic(h.doorbell, std::memory_order_seq_cst);
      const int64_t remaining_ns = deadline_ns - monotonic_now_ns();
      if (bell != seen_doorbell_ || remaining_ns <= 0) break;
      timespec timeout{};
      timeout.tv_sec = static_cast<time_t>(remaining_ns / 1'000'000'000);
      timeout.tv_nsec = static_cast<long>(remaining_ns % 1'000'000'000);
      // A shared (not FUTEX_PRIVATE) wait: the wakers are other processes. Returns at a wake, at
      // once when the word no longer holds seen_doorbell_ (EAGAIN), at the timeout or a signal.
      ::syscall(SYS_futex, &h.doorbell, FUTEX_WAIT, seen_doorbell_, &timeout, nullptr, 0);
    }
    store_atomic(h.service_sleeping, 0u, std::memory_order_seq_cst);
    bell = load_atomic(h.doorbell, std::memory_order_seq_cst);
  }
  const bool rang = bell != seen_doorbell_;
  seen_doorbell_ = bell;
  return rang;
}

// ---------------------------------------------------------------------------------------------
// ClientSegment

ClientSegment::ClientSegment(std::string shm_name) : name_(std::move(shm_name)) {
  validate_segment_name(name_);
  const int raw = ::shm_open(name_.c_str(), O_RDWR | O_CLOEXEC, 0);
  if (raw < 0) {
    const int e = errno;
    throw ClientError(e == ENOENT ? ClientFailure::kSegmentMismatch : ClientFailure::kSystem,
                      "cannot open the real-time segment " + name_ + ": " + std::strerror(e) +
                          (e == ENOENT ? " (is the service running, and is this its segment?)" : ""));
  }
  const Fd fd(raw);
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0) throw_system_error("fstat " + name_, errno);
  if (st.st_uid != ::geteuid()) {
    throw ClientError(ClientFailure::kUnsafePath, "the real-time segment " + name_ + " is owned by uid " +
                                                      std::to_string(st.st_uid) + ", not by this user (uid " +
                                                      std::to_string(::geteuid()) + "); refused");
  }
  if ((st.st_mode & 077) != 0) {
    throw ClientError(ClientFailure::kUnsafePath, "the real-time segment " + name_ + " has mode " +
                                                      octal_mode(st.st_mode) +
                                                      ": other users could write forces into it; refused (the "
                                                      "service creates it 0600)");
  }
  if (st.st_size < static_cast<off_t>(kSegmentHeaderBytes)) {
    throw ClientError(ClientFailure::kSegmentMismatch, "the real-time segment " + name_ + " has " +
                                                           std::to_string(st.st_size) + " bytes, fewer than the " +
                                                           std::to_string(kSegmentHeaderBytes) + "-byte header");
  }
  // Map what is there, check the header, then insist on the version-1 size.
  const auto file_bytes = static_cast<size_t>(st.st_size);
  void* address = ::mmap(nullptr, file_bytes, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_POPULATE, fd.get(), 0);
  if (address == MAP_FAILED) throw_system_error("mmap " + name_, errno);
  Mapping mapping(address, file_bytes);
  const std::string mismatch = header_mismatch(*static_cast<const SegmentHeader*>(address));
  if (!mismatch.empty()) {
    throw ClientError(ClientFailure::kSegmentMismatch, "the real-time segment " + name_ + " " + mismatch);
  }
  if (file_bytes != kSegmentBytes) {
    throw ClientError(ClientFailure::kSegmentMismatch, "the real-time segment " + name_ + " has " +
                                                           std::to_string(file_bytes) + " bytes; its header says " +
                                                           std::to_string(kSegmentBytes));
  }
  locked_ = ::mlock(address, kSegmentBytes) == 0;
  segment_ = static_cast<Segment*>(mapping.release());
}

ClientSegment::~ClientSegment() {
  if (locked_) ::munlock(static_cast<void*>(segment_), kSegmentBytes);
  ::munmap(static_cast<void*>(segment_), kSegmentBytes);
}

}  // namespace forcefield::client
