// libFuzzer target of the real-time plane's readers (host/client/realtime_segment.h,
// realtime_client.h): a client can write every byte of its set slot, so the input replaces the
// slot's bytes (state, generation, registration, both seqlock channels) of a set the service
// assigned, and then
//   - the service reads it as its real-time loop does (read_new_poses, checked_pose, registration,
//     free_sets_of_dead_owners, publish_result), and
//   - a client reads the result channel (read_latest),
// with the contract asserted on every input: the service's view of the set (active, generation,
// registration) is exactly what it assigned, whatever the slot says; a pose it accepts has a
// positive sequence number and is a finite rigid transform within the documented bounds; nothing
// is read outside the segment (ASan); a client's result has point_count ≤ kMaxPointsPerSet, and
// zero forces unless its status is kOk.
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>

#include "client/realtime_client.h"
#include "client/realtime_segment.h"

using namespace forcefield::client;

namespace {

const std::string kShmName = "/forcefield-fuzz-" + std::to_string(::getpid());

SetRegistration the_registration() {
  SetRegistration r;
  r.name = "fuzz";
  r.points_L = {Eigen::Vector3d(0.01, 0.02, 0.03), Eigen::Vector3d(-0.5, 0.25, 1.0)};
  r.t_L_R_m = Eigen::Vector3d(0.1, 0, 0);
  r.q_L_R_xyzw = Eigen::Vector4d(0, 0, 0, 1);
  r.owner_pid = static_cast<uint32_t>(::getpid());  // alive: the set must never be freed
  return r;
}

bool same(const SetRegistration& a, const SetRegistration& b) {
  if (a.name != b.name || a.owner_pid != b.owner_pid || a.points_L.size() != b.points_L.size()) return false;
  for (size_t i = 0; i < a.points_L.size(); ++i) {
    if (a.points_L[i] != b.points_L[i]) return false;
  }
  return a.t_L_R_m == b.t_L_R_m && a.q_L_R_xyzw == b.q_L_R_xyzw;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // A fresh segment per input, so that every run is deterministic.
  ServiceSegment service(kShmName);
  service.set_state(ServiceState::kServing);
  const SetRegistration registered = the_registration();
  const std::optional<AssignedSet> assigned = service.assign_set(registered);
  if (!assigned || assigned->set != 0) __builtin_trap();
  auto client_segment = std::make_shared<ClientSegment>(kShmName);
  const RealtimeSet client(client_segment, assigned->set, assigned->generation);

  // The client's scribble: the input over the slot's bytes (the rest of the slot as assigned).
  SetSlot& slot = service.segment().sets[0];
  std::memcpy(&slot, data, std::min(size, sizeof(SetSlot)));

  // The client's reader on whatever the result channel now holds.
  Result r;
  const ReadStatus status = client.read_latest(r);
  if (r.point_count > kMaxPointsPerSet) __builtin_trap();
  if (status != ReadStatus::kOk) {
    if (!r.force_R.isZero(0) || !r.torque_R.isZero(0)) __builtin_trap();
    for (const PointForce& p : r.points) {
      if (!p.force_W.isZero(0)) __builtin_trap();
    }
  }

  // The service's reader.
  std::array<PosePayload, kMaxSets> poses{};
  const SetMask fresh = service.read_new_poses(poses);
  if ((fresh & ~SetMask{1}) != 0) __builtin_trap();  // only set 0 was assigned
  if (fresh & 1) {
    if (poses[0].pose_seq == 0) __builtin_trap();
    const std::optional<Eigen::Isometry3d> T_W_L = checked_pose(poses[0]);
    if (T_W_L) {
      const Eigen::Matrix3d R = T_W_L->linear();
      if (!T_W_L->matrix().allFinite()) __builtin_trap();
      if (!((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() <= 1e-9)) __builtin_trap();
      if (!(std::abs(R.determinant() - 1.0) <= 1e-9)) __builtin_trap();
      if (!(T_W_L->translation().norm() <= kMaxPoseTranslationM)) __builtin_trap();
    }
  }
  if (!service.set_active(0) || service.set_generation(0) != assigned->generation) __builtin_trap();
  if (!same(service.registration(0), [&] {
        SetRegistration e = registered;
        e.q_L_R_xyzw.normalize();
        return e;
      }())) {
    __builtin_trap();
  }
  if (service.free_sets_of_dead_owners() != 0) __builtin_trap();
  ResultPayload result{};
  result.generation = assigned->generation;
  result.point_count = static_cast<uint32_t>(registered.points_L.size());
  if (!service.publish_result(0, result)) __builtin_trap();
  (void)service.wait_for_pose(0);
  return 0;
}
