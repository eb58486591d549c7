// The real-time segment in shared memory (host/client/realtime_segment.h, realtime_client.h): the
// service creates, fills and hands out slots; a client attaches and refuses what it cannot trust;
// poses cross processes whole, also from a writer killed mid-record; the doorbell wakes a
// sleeping service; a stale, stopped or replaced result never carries forces.
#include <fcntl.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "client/client_error.h"
#include "client/realtime_client.h"
#include "client/realtime_segment.h"
#include "client_test_support.h"

namespace forcefield::client {
namespace {

using namespace std::chrono_literals;
using test::unique_segment_name;
using test::wait_child;
using test::wait_until;

constexpr int64_t kSecondNs = 1'000'000'000;

SetRegistration two_points(const std::string& name = "link7", uint32_t owner_pid = 0) {
  SetRegistration r;
  r.name = name;
  r.points_L = {Eigen::Vector3d(0, 0, 0.1), Eigen::Vector3d(0, 0.05, 0.1)};
  r.t_L_R_m = Eigen::Vector3d(0.01, 0.02, 0.03);
  r.q_L_R_xyzw = Eigen::Vector4d(0, 0, 0, 1);
  r.owner_pid = owner_pid;
  return r;
}

// Pose n: every field derives from n, so a copy mixing two poses shows.
Eigen::Vector3d t_of(uint64_t n) { return Eigen::Vector3d(double(n), 2.0 * double(n), 3.0 * double(n)); }
Eigen::Vector4d q_of(uint64_t n) {
  return Eigen::Vector4d(4.0 * double(n), 5.0 * double(n), 6.0 * double(n), 7.0 * double(n));
}
bool consistent(const PosePayload& p) {
  const auto n = static_cast<double>(p.pose_seq);
  return p.stamp_ns == static_cast<int64_t>(p.pose_seq) && p.t_W_L == std::array<double, 3>{n, 2 * n, 3 * n} &&
         p.q_W_L == std::array<double, 4>{4 * n, 5 * n, 6 * n, 7 * n};
}

// Runs `body` in a forked child and returns its pid; the child ends with _exit(body()) (99 if it
// threw), never returning into the test framework.
template <class F>
pid_t fork_child(F body) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    int rc = 99;
    try {
      rc = body();
    } catch (...) {
    }
    ::_exit(rc);
  }
  return pid;
}

ResultPayload result_for(const AssignedSet& set, uint64_t pose_seq, int64_t pose_stamp_ns) {
  ResultPayload p{};
  p.pose_seq = pose_seq;
  p.pose_stamp_ns = pose_stamp_ns;
  p.computed_ns = monotonic_now_ns();
  p.map_frames = 12;
  p.map_stamp_ns = 777;
  p.generation = set.generation;
  p.point_count = 2;
  p.n_cp = 2;
  p.force_R = {1, 2, 3};
  p.torque_R = {4, 5, 6};
  p.wrench_scale = 0.5;
  p.points[0] = PointPayload{{0.5, 0, 0}, 0.02, 0, 100};
  p.points[1] = PointPayload{{0, 0.25, 0}, 0.03, 0, 90};
  return p;
}

bool forces_zero(const Result& r) {
  if (!r.force_R.isZero(0) || !r.torque_R.isZero(0)) return false;
  for (const PointForce& p : r.points) {
    if (!p.force_W.isZero(0)) return false;
  }
  return true;
}

bool shm_exists(const std::string& name) {
  const int fd = ::shm_open(name.c_str(), O_RDONLY, 0);
  if (fd < 0) return false;
  ::close(fd);
  return true;
}

ClientFailure failure_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ClientError& e) {
    return e.failure();
  }
  ADD_FAILURE() << "no ClientError thrown";
  return ClientFailure::kSystem;
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ClientError& e) {
    return e.what();
  }
  return "(nothing thrown)";
}

// ---- The service's side.

TEST(RealtimeSegment, TheServiceFillsTheHeaderAndUnlinksAtTheEnd) {
  const std::string name = unique_segment_name();
  {
    ServiceSegment svc(name, 5 * kSecondNs);
    const SegmentHeader& h = svc.segment().header;
    EXPECT_EQ(h.magic, kSegmentMagic);
    EXPECT_EQ(h.version, 1);
    EXPECT_EQ(h.header_bytes, 256);
    EXPECT_EQ(h.max_sets, 16u);
    EXPECT_EQ(h.max_points, 64u);
    EXPECT_EQ(h.segment_bytes, 131'328u);
    EXPECT_EQ(h.set_bytes, 8192u);
    EXPECT_EQ(h.sets_offset, 256u);
    EXPECT_EQ(h.service_pid, static_cast<uint32_t>(::getpid()));
    EXPECT_EQ(h.service_state, static_cast<uint32_t>(ServiceState::kStarting));
    EXPECT_EQ(h.stale_after_ns, 5 * kSecondNs);
    EXPECT_LE(monotonic_now_ns() - h.heartbeat_ns, 60 * kSecondNs);
    EXPECT_TRUE(svc.takeover_notice().empty());
    svc.set_state(ServiceState::kServing);
    EXPECT_EQ(h.service_state, static_cast<uint32_t>(ServiceState::kServing));
    EXPECT_TRUE(shm_exists(name));
  }
  EXPECT_FALSE(shm_exists(name));
}

TEST(RealtimeSegment, SlotsAreAssignedWithNewGenerationsAndFreedOnlyByTheirOwnGeneration) {
  ServiceSegment svc(unique_segment_name());
  for (uint32_t s = 0; s < kMaxSets; ++s) {
    const auto a = svc.assign_set(two_points("set" + std::to_string(s)));
    ASSERT_TRUE(a.has_value());
    EXPECT_EQ(a->set, s);
    EXPECT_EQ(a->generation, 1u);
  }
  EXPECT_FALSE(svc.assign_set(two_points()).has_value()) << "a 17th set";
  EXPECT_FALSE(svc.free_set(3, 2)) << "wrong generation";
  EXPECT_FALSE(svc.free_set(kMaxSets, 1)) << "no such slot";
  EXPECT_TRUE(svc.free_set(3, 1));
  EXPECT_FALSE(svc.free_set(3, 1)) << "already free";
  EXPECT_FALSE(svc.set_active(3));
  const auto again = svc.assign_set(two_points("again", 4242));
  ASSERT_TRUE(again.has_value());
  EXPECT_EQ(again->set, 3u);
  EXPECT_EQ(again->generation, 2u);
  const SetRegistration r = svc.registration(3);
  EXPECT_EQ(r.name, "again");
  EXPECT_EQ(r.owner_pid, 4242u);
  ASSERT_EQ(r.points_L.size(), 2u);
  EXPECT_EQ(r.points_L[1], Eigen::Vector3d(0, 0.05, 0.1));
  EXPECT_EQ(r.t_L_R_m, Eigen::Vector3d(0.01, 0.02, 0.03));
  const SetSlot& slot = svc.segment().sets[3];
  EXPECT_EQ(slot.point_count, 2u);
  EXPECT_EQ(std::string(slot.name.data()), "again");
  EXPECT_EQ(slot.p_L[2], (std::array<double, 3>{0, 0, 0})) << "unused points are zero";
}

TEST(RealtimeSegment, RegistrationsOutsideTheProtocolAreRefused) {
  ServiceSegment svc(unique_segment_name());
  auto refused = [&](SetRegistration r, const std::string& needle) {
    const std::string m = message_of([&] { svc.assign_set(r); });
    EXPECT_NE(m.find(needle), std::string::npos) << m;
    EXPECT_EQ(failure_of([&] { svc.assign_set(r); }), ClientFailure::kInvalidArgument);
  };
  SetRegistration r = two_points();
  r.points_L.clear();
  refused(r, "points_L has 0 points");
  r.points_L.assign(65, Eigen::Vector3d::Zero());
  refused(r, "points_L has 65 points");
  r = two_points();
  r.points_L[1].y() = NAN;
  refused(r, "points_L[1]");
  r = two_points();
  r.points_L[0] = Eigen::Vector3d(0, 0, 10.5);
  refused(r, "points_L[0]");
  r = two_points("bad name");
  refused(r, "set name 'bad name'");
  r = two_points();
  r.q_L_R_xyzw = Eigen::Vector4d(0, 0, 0, 1.01);
  refused(r, "T_L_R.q");
  r = two_points();
  r.t_L_R_m = Eigen::Vector3d(11, 0, 0);
  refused(r, "T_L_R.t");
  EXPECT_FALSE(svc.set_active(0)) << "nothing was assigned";
}

TEST(RealtimeSegment, CreateRefusesTheNameWhileItsServiceLives) {
  const std::string name = unique_segment_name();
  ServiceSegment first(name);
  first.set_state(ServiceState::kServing);
  const std::string m = message_of([&] { ServiceSegment second(name); });
  EXPECT_NE(m.find("belongs to a running service (pid " + std::to_string(::getpid()) + ", serving)"), std::string::npos)
      << m;
  EXPECT_EQ(failure_of([&] { ServiceSegment second(name); }), ClientFailure::kSegmentInUse);
  EXPECT_EQ(first.segment().header.service_pid, static_cast<uint32_t>(::getpid())) << "the first one is untouched";
  EXPECT_TRUE(shm_exists(name));
}

TEST(RealtimeSegment, CreateTakesOverTheSegmentOfADeadService) {
  const std::string name = unique_segment_name();
  // A service that dies without cleaning up: the child creates the segment and exits at once.
  const pid_t child = fork_child([&] {
    auto* leaked = new ServiceSegment(name);  // never destroyed: the name stays
    leaked->set_state(ServiceState::kServing);
    return 0;
  });
  ASSERT_EQ(wait_child(child), 0);  // reaped: kill(pid, 0) now fails with ESRCH
  ASSERT_TRUE(shm_exists(name));
  ServiceSegment svc(name);
  EXPECT_NE(svc.takeover_notice().find("left by service pid " + std::to_string(child) + ", which is no longer running"),
            std::string::npos)
      << svc.takeover_notice();
  EXPECT_EQ(svc.segment().header.service_pid, static_cast<uint32_t>(::getpid()));
}

TEST(RealtimeSegment, AStoppedServicesSegmentIsTakenOverAndItsDestructorLeavesTheNewOne) {
  const std::string name = unique_segment_name();
  auto old_service = std::make_unique<ServiceSegment>(name);
  old_service->set_state(ServiceState::kStopped);
  auto new_service = std::make_unique<ServiceSegment>(name);
  EXPECT_NE(new_service->takeover_notice().find("had stopped"), std::string::npos) << new_service->takeover_notice();
  old_service.reset();  // its name now refers to the new segment: not unlinked
  EXPECT_TRUE(shm_exists(name));
  const ClientSegment attached(name);
  EXPECT_EQ(load_atomic(attached.segment().header.service_state), static_cast<uint32_t>(ServiceState::kStarting))
      << "the name is the new service's segment";
  new_service.reset();
  EXPECT_FALSE(shm_exists(name));
}

TEST(RealtimeSegment, TheSegmentIsMode0600WhateverTheUmask) {
  const std::string name = unique_segment_name();
  const mode_t old_umask = ::umask(0277);  // would leave 0400 without the fchmod
  ServiceSegment svc(name);
  ::umask(old_umask);
  const int fd = ::shm_open(name.c_str(), O_RDONLY, 0);
  ASSERT_GE(fd, 0);
  struct stat st {};
  ASSERT_EQ(::fstat(fd, &st), 0);
  ::close(fd);
  EXPECT_EQ(st.st_mode & 07777, 0600u);
  EXPECT_EQ(st.st_uid, ::geteuid());
  EXPECT_EQ(static_cast<uint64_t>(st.st_size), kSegmentBytes);
}

// ---- The client's attach.

TEST(RealtimeSegment, AttachRefusesAnotherMagicVersionOrLayoutNamingTheField) {
  const std::string name = unique_segment_name();
  ServiceSegment svc(name);
  SegmentHeader& h = svc.segment().header;
  auto refusal = [&](const std::function<void()>& corrupt, const std::function<void()>& repair,
                     const std::string& needle) {
    corrupt();
    const std::string m = message_of([&] { ClientSegment c(name); });
    EXPECT_NE(m.find(needle), std::string::npos) << m;
    EXPECT_EQ(failure_of([&] { ClientSegment c(name); }), ClientFailure::kSegmentMismatch);
    repair();
  };
  refusal([&] { h.magic[3] = 'X'; }, [&] { h.magic = kSegmentMagic; }, "has magic 'FFRX', not 'FFRT'");
  refusal([&] { h.version = 2; }, [&] { h.version = 1; }, "has version 2; this build speaks version 1");
  refusal([&] { h.header_bytes = 512; }, [&] { h.header_bytes = 256; }, "has header_bytes 512 where version 1 has 256");
  refusal([&] { h.set_bytes = 4096; }, [&] { h.set_bytes = 8192; }, "has set_bytes 4096");
  refusal([&] { h.sets_offset = 512; }, [&] { h.sets_offset = 256; }, "has sets_offset 512");
  refusal([&] { h.max_sets = 8; }, [&] { h.max_sets = 16; }, "has max_sets 8");
  ClientSegment ok(name);  // repaired: attaches
  EXPECT_EQ(ok.segment().header.version, 1);
}

TEST(RealtimeSegment, AttachRefusesAWrongSizeOtherUsersModeOrAMissingSegment) {
  const std::string name = unique_segment_name();
  // A segment with a valid header but the wrong size.
  const int fd = ::shm_open(name.c_str(), O_RDWR | O_CREAT | O_EXCL, 0600);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::ftruncate(fd, 4096), 0);
  SegmentHeader h{};
  h.magic = kSegmentMagic;
  h.version = 1;
  h.header_bytes = 256;
  h.max_sets = 16;
  h.max_points = 64;
  h.segment_bytes = kSegmentBytes;
  h.set_bytes = 8192;
  h.sets_offset = 256;
  ASSERT_EQ(::pwrite(fd, &h, sizeof h, 0), static_cast<ssize_t>(sizeof h));
  EXPECT_NE(message_of([&] { ClientSegment c(name); }).find("has 4096 bytes; its header says 131328"),
            std::string::npos);
  // Group-readable: refused before anything is mapped.
  ASSERT_EQ(::fchmod(fd, 0640), 0);
  EXPECT_NE(message_of([&] { ClientSegment c(name); }).find("has mode 0640"), std::string::npos);
  EXPECT_EQ(failure_of([&] { ClientSegment c(name); }), ClientFailure::kUnsafePath);
  // Too small for a header.
  ASSERT_EQ(::fchmod(fd, 0600), 0);
  ASSERT_EQ(::ftruncate(fd, 100), 0);
  EXPECT_NE(message_of([&] { ClientSegment c(name); }).find("has 100 bytes, fewer than the 256-byte header"),
            std::string::npos);
  ::close(fd);
  ::shm_unlink(name.c_str());
  EXPECT_NE(message_of([&] { ClientSegment c(name); }).find("is the service running"), std::string::npos);
  EXPECT_EQ(failure_of([&] { ClientSegment c("no-slash"); }), ClientFailure::kInvalidArgument);
}

// ---- Poses across processes.

TEST(RealtimeSegment, AChildProcessWritesPosesAndTheServiceReadsThemWhole) {
  const std::string name = unique_segment_name();
  ServiceSegment svc(name);
  svc.set_state(ServiceState::kServing);
  const auto a = svc.assign_set(two_points());
  ASSERT_TRUE(a.has_value());
  constexpr uint64_t kPoses = 20'000;
  const pid_t child = fork_child([&] {
    const RealtimeSet view(std::make_shared<ClientSegment>(name), a->set, a->generation);
    for (uint64_t n = 1; n <= kPoses; ++n) {
      if (view.write_pose(t_of(n), q_of(n), int64_t(n), Wake::kNever) != n) return 1;
    }
    return 0;
  });
  std::array<PosePayload, kMaxSets> poses{};
  uint64_t newest = 0, reads = 0, torn = 0, backwards = 0;
  auto read_once = [&] {
    const SetMask fresh = svc.read_new_poses(poses);
    EXPECT_EQ(fresh & ~(SetMask{1} << a->set), 0u) << "only the active set has poses";
    if ((fresh & (SetMask{1} << a->set)) == 0) return;
    const PosePayload& p = poses[a->set];
    ++reads;
    if (!consistent(p)) ++torn;
    if (p.pose_seq <= newest) ++backwards;
    newest = p.pose_seq;
  };
  // Read while the child writes, until its last pose is seen (a minute only if something hangs).
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  while (newest < kPoses && std::chrono::steady_clock::now() < deadline) read_once();
  EXPECT_EQ(wait_child(child), 0);
  EXPECT_EQ(torn, 0u);
  EXPECT_EQ(backwards, 0u) << "read_new_poses reports a pose only when it is newer";
  EXPECT_EQ(newest, kPoses);
  EXPECT_GT(reads, 0u);
  EXPECT_EQ(svc.read_new_poses(poses), 0u) << "nothing new after the last pose";
}

TEST(RealtimeSegment, AWriterKilledWithSigkillLeavesAConsistentPose) {
  const std::string name = unique_segment_name();
  ServiceSegment svc(name);
  svc.set_state(ServiceState::kServing);
  const auto a = svc.assign_set(two_points());
  ASSERT_TRUE(a.has_value());
  PoseChannel& channel = svc.segment().sets[a->set].pose;
  int killed_mid_record = 0;
  for (int round = 0; round < 20; ++round) {
    const uint64_t before = seqlock_published(channel);
    const pid_t child = fork_child([&] {
      const RealtimeSet view(std::make_shared<ClientSegment>(name), a->set, a->generation);
      for (uint64_t n = before + 1;; ++n) view.write_pose(t_of(n), q_of(n), int64_t(n), Wake::kNever);
      return 0;
    });
    ASSERT_TRUE(wait_until([&] { return seqlock_published(channel) > before + 100; }));
    ASSERT_EQ(::kill(child, SIGKILL), 0);
    ASSERT_EQ(wait_child(child), 128 + SIGKILL);
    const uint64_t k = seqlock_published(channel);
    if (load_atomic(channel.slot[(k + 1) % 2].seq) % 2 == 1) ++killed_mid_record;
    std::array<PosePayload, kMaxSets> poses{};
    ASSERT_EQ(svc.read_new_poses(poses), SetMask{1} << a->set);
    EXPECT_TRUE(consistent(poses[a->set])) << "round " << round << ", pose " << poses[a->set].pose_seq;
    EXPECT_EQ(poses[a->set].pose_seq, k);
  }
  std::printf("%d of 20 writers were killed in the middle of a record\n", killed_mid_record);
}

// ---- The doorbell.

TEST(RealtimeSegment, ASleepingServiceWakesWhenAClientThreadWritesAPose) {
  const std::string name = unique_segment_name();
  ServiceSegment svc(name);
  svc.set_state(ServiceState::kServing);
  const auto a = svc.assign_set(two_points());
  ASSERT_TRUE(a.has_value());
  const RealtimeSet view(std::make_shared<ClientSegment>(name), a->set, a->generation);
  SegmentHeader& h = view.segment()->segment().header;
  std::atomic<bool> woke{false};
  std::atomic<int64_t> slept_ns{0};
  std::thread waiter([&] {
    const int64_t t0 = monotonic_now_ns();
    woke = svc.wait_for_pose(30'000'000);  // 30 s: only a missed wake-up reaches it
    slept_ns = monotonic_now_ns() - t0;
  });
  ASSERT_TRUE(wait_until([&] { return load_atomic(h.service_sleeping) == 1u; }));
  EXPECT_EQ(view.write_pose(t_of(1), q_of(1), 1, Wake::kIfSleeping), 1u);
  waiter.join();
  EXPECT_TRUE(woke.load());
  EXPECT_LT(slept_ns.load(), 10 * kSecondNs) << "woken by the FUTEX_WAKE, not by the timeout";
  EXPECT_EQ(load_atomic(h.service_sleeping), 0u);
  EXPECT_EQ(load_atomic(h.doorbell), 1u);
}

TEST(RealtimeSegment, ASleepingServiceWakesWhenAnotherProcessWritesAPose) {
  const std::string name = unique_segment_name();
  ServiceSegment svc(name);
  svc.set_state(ServiceState::kServing);
  const auto a = svc.assign_set(two_points());
  ASSERT_TRUE(a.has_value());
  const pid_t child = fork_child([&] {
    const RealtimeSet view(std::make_shared<ClientSegment>(name), a->set, a->generation);
    SegmentHeader& h = view.segment()->segment().header;
    if (!wait_until([&] { return load_atomic(h.service_sleeping) == 1u; })) return 2;
    return view.write_pose(t_of(1), q_of(1), 1) == 1 ? 0 : 1;
  });
  const int64_t t0 = monotonic_now_ns();
  const bool woke = svc.wait_for_pose(30'000'000);
  const int64_t slept_ns = monotonic_now_ns() - t0;
  EXPECT_EQ(wait_child(child), 0);
  EXPECT_TRUE(woke);
  EXPECT_LT(slept_ns, 10 * kSecondNs) << "a shared futex: the wake crosses processes";
  std::array<PosePayload, kMaxSets> poses{};
  EXPECT_EQ(svc.read_new_poses(poses), SetMask{1} << a->set);
}

TEST(RealtimeSegment, ATimedWaitReturnsAfterItsTimeoutWhenNoPoseComes) {
  ServiceSegment svc(unique_segment_name());
  const int64_t t0 = monotonic_now_ns();
  EXPECT_FALSE(svc.wait_for_pose(50'000));
  const int64_t slept_ns = monotonic_now_ns() - t0;
  EXPECT_GE(slept_ns, 50'000'000);
  EXPECT_LT(slept_ns, 10 * kSecondNs);
  EXPECT_FALSE(svc.wait_for_pose(0)) << "0: only checks";
  EXPECT_EQ(load_atomic(svc.segment().header.service_sleeping), 0u);
}

TEST(RealtimeSegment, APoseWrittenWithoutWakeIsFoundWhenTheWaitEnds) {
  const std::string name = unique_segment_name();
  ServiceSegment svc(name);
  svc.set_state(ServiceState::kServing);
  const auto a = svc.assign_set(two_points());
  ASSERT_TRUE(a.has_value());
  const RealtimeSet view(std::make_shared<ClientSegment>(name), a->set, a->generation);
  // Rung before the wait: the wait returns at once.
  view.write_pose(t_of(1), q_of(1), 1, Wake::kNever);
  EXPECT_TRUE(svc.wait_for_pose(30'000'000));
  // Rung during the wait without a wake-up: found by the time the wait's timeout ends.
  std::atomic<bool> rang{false};
  std::thread waiter([&] { rang = svc.wait_for_pose(200'000); });
  ASSERT_TRUE(wait_until([&] { return load_atomic(view.segment()->segment().header.service_sleeping) == 1u; }));
  view.write_pose(t_of(2), q_of(2), 2, Wake::kNever);
  waiter.join();
  EXPECT_TRUE(rang.load());
}

// ---- Results as the client reads them.

class RealtimeResults : public ::testing::Test {
 protected:
  void SetUp() override {
    // stale_after 60 s: a fresh result cannot go stale however slowly the test runs.
    svc_.set_state(ServiceState::kServing);
    set_ = *svc_.assign_set(two_points());
    view_ = RealtimeSet(std::make_shared<ClientSegment>(name_), set_.set, set_.generation);
  }
  std::string name_ = unique_segment_name();
  ServiceSegment svc_{name_, 60 * kSecondNs};
  AssignedSet set_;
  RealtimeSet view_;
};

TEST_F(RealtimeResults, AFreshResultIsReadWithItsForces) {
  Result r;
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kNoneYet);
  EXPECT_TRUE(forces_zero(r));
  const int64_t stamp_ns = monotonic_now_ns();
  const uint64_t seq = view_.write_pose(t_of(1), q_of(1), stamp_ns);
  EXPECT_EQ(seq, 1u);
  ASSERT_TRUE(svc_.publish_result(set_.set, result_for(set_, seq, stamp_ns)));
  ASSERT_EQ(view_.read_latest(r), ReadStatus::kOk);
  EXPECT_TRUE(r.ok());
  EXPECT_EQ(r.pose_seq, seq);
  EXPECT_EQ(r.pose_stamp_ns, stamp_ns);
  EXPECT_EQ(r.generation, set_.generation);
  EXPECT_EQ(r.point_count, 2u);
  EXPECT_EQ(r.n_cp, 2u);
  EXPECT_EQ(r.map_frames, 12u);
  EXPECT_EQ(r.force_R, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(r.torque_R, Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(r.wrench_scale, 0.5);
  EXPECT_EQ(r.points[1].force_W, Eigen::Vector3d(0, 0.25, 0));
  EXPECT_EQ(r.points[1].distance_m, 0.03);
  EXPECT_EQ(r.points[1].observed_count, 90u);
  EXPECT_FALSE(r.pose_invalid());
  EXPECT_FALSE(r.map_changed());
  // The service's flags pass through.
  ResultPayload flagged = result_for(set_, seq, stamp_ns);
  flagged.flags = result_flags::kPoseInvalid | result_flags::kMapChanged;
  ASSERT_TRUE(svc_.publish_result(set_.set, flagged));
  ASSERT_EQ(view_.read_latest(r), ReadStatus::kOk);
  EXPECT_TRUE(r.pose_invalid());
  EXPECT_TRUE(r.map_changed());
  // A result for another generation is not published.
  ResultPayload other = result_for(set_, seq, stamp_ns);
  other.generation = set_.generation + 1;
  EXPECT_FALSE(svc_.publish_result(set_.set, other));
}

TEST_F(RealtimeResults, AStaleResultKeepsItsRecordWithZeroForces) {
  const int64_t stamp_ns = monotonic_now_ns() - 3600 * kSecondNs;  // an hour old
  const uint64_t seq = view_.write_pose(t_of(1), q_of(1), stamp_ns);
  ASSERT_TRUE(svc_.publish_result(set_.set, result_for(set_, seq, stamp_ns)));
  Result r;
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kStale);
  EXPECT_TRUE(r.stale());
  EXPECT_TRUE(forces_zero(r));
  EXPECT_EQ(r.pose_seq, seq) << "the record is kept";
  EXPECT_EQ(r.points[0].distance_m, 0.02);
}

TEST_F(RealtimeResults, AnyStampInTheChannelIsReadWithoutOverflow) {
  // The result channel lives in memory a client can write, so its stamp can be anything: the age
  // now − stamp saturates (elapsed_ns) instead of overflowing — a fuzzer found the overflow.
  const uint64_t seq = view_.write_pose(t_of(1), q_of(1), monotonic_now_ns());
  Result r;
  ASSERT_TRUE(svc_.publish_result(set_.set, result_for(set_, seq, std::numeric_limits<int64_t>::min())));
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kStale) << "a stamp in the far past is stale";
  EXPECT_TRUE(forces_zero(r));
  ASSERT_TRUE(svc_.publish_result(set_.set, result_for(set_, seq, std::numeric_limits<int64_t>::max())));
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kOk) << "a stamp in the future is not stale";
}

TEST_F(RealtimeResults, AServiceThatStoppedOrStopsBeatingIsGoneWithZeroForces) {
  const int64_t stamp_ns = monotonic_now_ns();
  const uint64_t seq = view_.write_pose(t_of(1), q_of(1), stamp_ns);
  ASSERT_TRUE(svc_.publish_result(set_.set, result_for(set_, seq, stamp_ns)));
  Result r;
  ASSERT_EQ(view_.read_latest(r), ReadStatus::kOk);
  svc_.heartbeat(monotonic_now_ns() - 2 * kSecondNs);
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kServiceGone);
  EXPECT_TRUE(forces_zero(r));
  svc_.heartbeat();
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kOk);
  svc_.set_state(ServiceState::kStopped);
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kServiceGone);
  EXPECT_TRUE(forces_zero(r));
  svc_.set_state(ServiceState::kStarting);
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kServiceGone) << "only serving counts";
  // wait_result gives up at once, not at its timeout.
  const int64_t t0 = monotonic_now_ns();
  EXPECT_FALSE(view_.wait_result(seq, 30'000'000, r));
  EXPECT_LT(monotonic_now_ns() - t0, 10 * kSecondNs);
  EXPECT_EQ(r.status, ReadStatus::kServiceGone);
}

TEST_F(RealtimeResults, AFreedOrReassignedSetIsGoneAndTakesNoMorePoses) {
  const int64_t stamp_ns = monotonic_now_ns();
  const uint64_t seq = view_.write_pose(t_of(1), q_of(1), stamp_ns);
  ASSERT_TRUE(svc_.publish_result(set_.set, result_for(set_, seq, stamp_ns)));
  ASSERT_TRUE(svc_.free_set(set_.set, set_.generation));
  Result r;
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kSetGone);
  EXPECT_TRUE(forces_zero(r));
  const auto next = svc_.assign_set(two_points("next"));
  ASSERT_TRUE(next.has_value());
  ASSERT_EQ(next->set, set_.set);
  EXPECT_EQ(next->generation, set_.generation + 1);
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kSetGone) << "generation mismatch";
  EXPECT_FALSE(view_.registered());
  PoseChannel& pose = svc_.segment().sets[set_.set].pose;
  EXPECT_EQ(view_.write_pose(t_of(2), q_of(2), stamp_ns), 0u) << "the old view writes nothing";
  EXPECT_EQ(seqlock_published(pose), 0u);
  // The new registration starts empty: none of the old generation's results.
  const RealtimeSet fresh(view_.segment(), next->set, next->generation);
  EXPECT_EQ(fresh.read_latest(r), ReadStatus::kNoneYet);
  EXPECT_EQ(fresh.write_pose(t_of(1), q_of(1), stamp_ns), 1u) << "pose_seq starts again at 1";
}

TEST_F(RealtimeResults, ABusyChannelReadsBusyWithZeroForces) {
  const int64_t stamp_ns = monotonic_now_ns();
  for (uint64_t n = 1; n <= 2; ++n) ASSERT_TRUE(svc_.publish_result(set_.set, result_for(set_, n, stamp_ns)));
  ResultChannel& channel = svc_.segment().sets[set_.set].result;
  store_atomic(channel.slot[0].seq, uint64_t{7});  // published = 2 names slot 0; "record 4 is being written"
  Result r;
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kBusy);
  EXPECT_TRUE(forces_zero(r));
  store_atomic(channel.slot[0].seq, uint64_t{4});
  EXPECT_EQ(view_.read_latest(r), ReadStatus::kOk);
}

TEST_F(RealtimeResults, WaitResultReturnsTheAwaitedResultOrGivesUpAtItsTimeout) {
  const int64_t stamp_ns = monotonic_now_ns();
  const uint64_t seq = view_.write_pose(t_of(1), q_of(1), stamp_ns);
  ASSERT_TRUE(svc_.publish_result(set_.set, result_for(set_, seq, stamp_ns)));
  Result r;
  EXPECT_TRUE(view_.wait_result(seq, 30'000'000, r));
  EXPECT_EQ(r.pose_seq, seq);
  const int64_t t0 = monotonic_now_ns();
  EXPECT_FALSE(view_.wait_result(seq + 1, 20'000, r));
  EXPECT_GE(monotonic_now_ns() - t0, 20'000'000);
  EXPECT_EQ(r.status, ReadStatus::kOk) << "the newest read is kept";
  EXPECT_EQ(r.pose_seq, seq) << "... and it is the older pose's";
}

// The loop of docs/client.md: a service thread answers each pose; the client writes a pose and
// waits for its forces, a hundred times.
TEST_F(RealtimeResults, AServiceThreadAnswersEveryPoseAClientWaitsFor) {
  std::atomic<bool> stop{false};
  std::thread service([&] {
    std::array<PosePayload, kMaxSets> poses{};
    while (!stop.load(std::memory_order_relaxed)) {
      svc_.heartbeat();
      const SetMask fresh = svc_.read_new_poses(poses);
      if ((fresh & (SetMask{1} << set_.set)) != 0) {
        const PosePayload& p = poses[set_.set];
        ResultPayload res = result_for(set_, p.pose_seq, p.stamp_ns);
        res.force_R = {p.t_W_L[0], 0, 0};  // the answer names its pose
        svc_.publish_result(set_.set, res);
      } else {
        svc_.wait_for_pose(1000);
      }
    }
  });
  int answered = 0;
  for (uint64_t n = 1; n <= 100; ++n) {
    const uint64_t seq = view_.write_pose(t_of(n), q_of(n), monotonic_now_ns());
    ASSERT_EQ(seq, n);
    Result r;
    if (view_.wait_result(seq, 30'000'000, r) && r.ok() && r.force_R.x() == double(n) && r.pose_seq == n) ++answered;
  }
  stop = true;
  service.join();
  EXPECT_EQ(answered, 100);
}

TEST(RealtimeSegment, AClientWritingOverItsSlotChangesNothingTheServiceSees) {
  // A client can write every byte of its slot: the service decides from its own record.
  const std::string name = unique_segment_name();
  ServiceSegment svc(name);
  svc.set_state(ServiceState::kServing);
  const SetRegistration registered = two_points("scribbled", static_cast<uint32_t>(::getpid()));
  const auto a = svc.assign_set(registered);
  ASSERT_TRUE(a.has_value());
  const RealtimeSet view(std::make_shared<ClientSegment>(name), a->set, a->generation);
  ASSERT_EQ(view.write_pose(t_of(1), q_of(1), 1, Wake::kNever), 1u);
  SetSlot& slot = svc.segment().sets[a->set];
  std::memset(&slot, 0xA5, offsetof(SetSlot, pose));  // state, generation, owner_pid, registration
  std::memset(&slot.reserved3, 0xA5, sizeof(slot.reserved3));
  EXPECT_TRUE(svc.set_active(a->set));
  EXPECT_EQ(svc.set_generation(a->set), a->generation);
  const SetRegistration& r = svc.registration(a->set);
  EXPECT_EQ(r.name, registered.name);
  EXPECT_EQ(r.owner_pid, registered.owner_pid);
  EXPECT_EQ(r.points_L, registered.points_L);
  EXPECT_EQ(r.t_L_R_m, registered.t_L_R_m);
  EXPECT_EQ(svc.free_sets_of_dead_owners(), 0u) << "the scribbled owner_pid (0xA5A5A5A5) was believed";
  std::array<PosePayload, kMaxSets> poses{};
  EXPECT_EQ(svc.read_new_poses(poses), SetMask{1} << a->set) << "the slot's scribbled state hid its pose";
  EXPECT_EQ(poses[a->set].pose_seq, 1u);
  ResultPayload result{};
  result.generation = a->generation;
  EXPECT_TRUE(svc.publish_result(a->set, result));
  result.generation = 0xA5A5A5A5u;  // the scribbled generation is not the set's
  EXPECT_FALSE(svc.publish_result(a->set, result));
  // The set is still freed (and then re-assigned) by its own generation only.
  EXPECT_TRUE(svc.free_set(a->set, a->generation));
  EXPECT_EQ(slot.state, static_cast<uint32_t>(SetState::kFree)) << "a freed set's client sees it end";
  const auto again = svc.assign_set(two_points("again"));
  ASSERT_TRUE(again.has_value());
  EXPECT_EQ(again->generation, a->generation + 1) << "generations continue from the service's record";
}

TEST(RealtimeSegment, CheckedPoseTakesOnlyFiniteRigidPosesWithinTheBounds) {
  auto pose = [](Eigen::Vector3d t, Eigen::Vector4d q) {
    PosePayload p{};
    p.pose_seq = 1;
    for (int i = 0; i < 3; ++i) p.t_W_L[i] = t[i];
    for (int i = 0; i < 4; ++i) p.q_W_L[i] = q[i];
    return p;
  };
  const Eigen::Vector4d unit(0, 0, std::sin(0.25), std::cos(0.25));
  const auto ok = checked_pose(pose(Eigen::Vector3d(1, 2, 3), unit));
  ASSERT_TRUE(ok.has_value());
  EXPECT_TRUE(ok->translation().isApprox(Eigen::Vector3d(1, 2, 3)));
  EXPECT_NEAR(ok->linear()(0, 0), std::cos(0.5), 1e-15);
  // Within the quaternion tolerance: normalised, so the rotation is orthonormal.
  const auto near_unit = checked_pose(pose(Eigen::Vector3d::Zero(), unit * (1 + 0.5 * kPoseQuaternionNormTolerance)));
  ASSERT_TRUE(near_unit.has_value());
  EXPECT_LT((near_unit->linear().transpose() * near_unit->linear() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(checked_pose(pose(Eigen::Vector3d(nan, 0, 0), unit)));
  EXPECT_FALSE(checked_pose(pose(Eigen::Vector3d(0, inf, 0), unit)));
  EXPECT_FALSE(checked_pose(pose(Eigen::Vector3d::Zero(), Eigen::Vector4d(0, 0, 0, nan))));
  EXPECT_FALSE(checked_pose(pose(Eigen::Vector3d(kMaxPoseTranslationM * 1.001, 0, 0), unit)));
  EXPECT_FALSE(checked_pose(pose(Eigen::Vector3d::Zero(), unit * (1 + 2 * kPoseQuaternionNormTolerance))));
  EXPECT_FALSE(checked_pose(pose(Eigen::Vector3d::Zero(), Eigen::Vector4d::Zero())));
}

TEST(RealtimeSegment, SetsOfDeadOwnersAreFreed) {
  ServiceSegment svc(unique_segment_name());
  const pid_t child = fork_child([] { return 0; });
  ASSERT_EQ(wait_child(child), 0);
  const auto dead = svc.assign_set(two_points("dead", static_cast<uint32_t>(child)));
  const auto alive = svc.assign_set(two_points("alive", static_cast<uint32_t>(::getpid())));
  const auto anonymous = svc.assign_set(two_points("anonymous", 0));
  ASSERT_TRUE(dead && alive && anonymous);
  EXPECT_EQ(svc.free_sets_of_dead_owners(), SetMask{1} << dead->set);
  EXPECT_FALSE(svc.set_active(dead->set));
  EXPECT_TRUE(svc.set_active(alive->set));
  EXPECT_TRUE(svc.set_active(anonymous->set));
}

}  // namespace
}  // namespace forcefield::client
