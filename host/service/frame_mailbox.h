#pragma once
// The hand-over of depth frames from the ingest (or replay) thread to the integration thread:
// one slot per camera, newest frame wins. Memory is bounded by construction: each camera slot holds
// at most one pending frame, plus one buffer being filled by the producer and one being integrated,
// each at most max_pixels floats; a frame that arrives while its camera's slot is still pending
// replaces it and the replaced one is counted as dropped. No allocation once every buffer has
// reached the largest frame size seen (std::vector keeps its capacity).
//
// Thread safety: one producer thread calls spare()/publish()/wait_taken(); one consumer thread
// calls take(). wake_consumer() may be called from any thread. Everything else is internal (a mutex held for a
// buffer swap, never while converting or integrating a frame).
#include <array>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "forcefield/camera.h"
#include "forcefield/volume_config.h"

namespace forcefield::service {

/// One depth frame, decoded, with what the integrator needs.
struct DepthFrame {
  uint32_t camera_id = 0;
  uint64_t frame_seq = 0;  // the sender's sequence number
  int64_t stamp_ns = 0;    // the sensor timestamp
  DepthImage depth;        // metres, 0 = invalid
  Intrinsics K;
  Eigen::Matrix4d T_W_C = Eigen::Matrix4d::Identity();
  IntegrationParams params;
  std::vector<double> q_rad;  // the robot's joint state at the frame's time (empty: none was sent)
};

/// Cameras one service fuses at once (a frame from a further camera id is refused, counted).
inline constexpr size_t kMaxCameras = 8;

class FrameMailbox {
 public:
  /// The producer's buffer to fill (reused: its vector keeps its capacity).
  DepthFrame& spare() { return *spare_; }

  enum class Publish { kQueued, kReplacedOlder, kTooManyCameras };
  /// Hands spare() over as its camera's newest frame and wakes the consumer. kReplacedOlder: the
  /// camera's previous frame had not been taken yet and is dropped.
  Publish publish() {
    std::lock_guard lock(mutex_);
    Slot* slot = nullptr;
    for (Slot& s : slots_) {
      if (s.used && s.camera_id == spare_->camera_id) slot = &s;
    }
    if (slot == nullptr) {
      for (Slot& s : slots_) {
        if (!s.used && slot == nullptr) slot = &s;
      }
      if (slot == nullptr) return Publish::kTooManyCameras;
      slot->used = true;
      slot->camera_id = spare_->camera_id;
    }
    const bool replaced = slot->pending;
    std::swap(slot->frame, spare_);
    slot->pending = true;
    cv_.notify_one();
    return replaced ? Publish::kReplacedOlder : Publish::kQueued;
  }

  /// Waits up to `timeout` for a pending frame (cameras in turn, oldest pending first) and swaps
  /// it into `working`; false on timeout or wake_consumer().
  bool take(DepthFrame*& working, std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex_);
    cv_.wait_for(lock, timeout, [&] { return woken_ || any_pending(); });
    woken_ = false;
    Slot* best = nullptr;
    for (Slot& s : slots_) {
      if (s.pending && (best == nullptr || s.frame->stamp_ns < best->frame->stamp_ns)) best = &s;
    }
    if (best == nullptr) return false;
    std::swap(best->frame, working);
    best->pending = false;
    taken_cv_.notify_all();
    return true;
  }

  /// The producer's wait for the consumer to take `camera_id`'s pending frame (the replay's
  /// --no-drop): true once nothing of that camera is pending, false if `timeout` passed first.
  bool wait_taken(uint32_t camera_id, std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex_);
    return taken_cv_.wait_for(lock, timeout, [&] {
      for (const Slot& s : slots_) {
        if (s.used && s.camera_id == camera_id && s.pending) return false;
      }
      return true;
    });
  }

  /// Makes a waiting take() return (a control task or shutdown is waiting).
  void wake_consumer() {
    std::lock_guard lock(mutex_);
    woken_ = true;
    cv_.notify_one();
  }

 private:
  struct Slot {
    bool used = false, pending = false;
    uint32_t camera_id = 0;
    DepthFrame* frame = nullptr;
  };
  bool any_pending() const {
    for (const Slot& s : slots_) {
      if (s.pending) return true;
    }
    return false;
  }

 public:
  /// The consumer's first working buffer (the mailbox owns every buffer).
  DepthFrame* initial_working() { return &buffers_[kMaxCameras + 1]; }
  FrameMailbox() {
    for (size_t i = 0; i < kMaxCameras; ++i) slots_[i].frame = &buffers_[i];
    spare_ = &buffers_[kMaxCameras];
  }
  FrameMailbox(const FrameMailbox&) = delete;
  FrameMailbox& operator=(const FrameMailbox&) = delete;

 private:
  std::array<DepthFrame, kMaxCameras + 2> buffers_;
  std::array<Slot, kMaxCameras> slots_;
  DepthFrame* spare_ = nullptr;
  std::mutex mutex_;
  std::condition_variable cv_;        // the consumer waits here for a frame
  std::condition_variable taken_cv_;  // the producer waits here for a frame to be taken
  bool woken_ = false;
};

}  // namespace forcefield::service
