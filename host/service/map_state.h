#pragma once
// What the real-time thread needs to know about the map it reads: frames complete, the sensor stamp
// of the newest of them, and a generation that the integration thread makes odd while it replaces
// voxels wholesale (reset, load) and even again after. A query whose generation was odd, or changed
// while it read, saw a map being replaced: its result is flagged map_changed.
//
// Thread safety: one writer (the integration thread) calls publish_frame()/begin_replace()/
// end_replace(); any number of readers call read() at any time. Readers never wait: read() is a
// seqlock read retried at most kRetries times (a writer stores three words), and reports
// consistent = false if it could not get a stable copy.
#include <atomic>
#include <cstdint>
#include <limits>

namespace forcefield::service {

struct MapSnapshot {
  uint64_t frames = 0;                                       // frames complete in the map
  int64_t newest_stamp_ns = std::numeric_limits<int64_t>::min();  // INT64_MIN: no frame yet
  uint64_t generation = 0;                                   // odd: being replaced
  bool consistent = true;
};

class MapState {
 public:
  static constexpr int kRetries = 16;

  void publish_frame(uint64_t frames, int64_t stamp_ns) {
    const uint64_t s = seq_.load(std::memory_order_relaxed);
    // No fences (ThreadSanitizer does not model them): a reader that acquires a new field value
    // sees the odd sequence number stored before it, and re-reads the sequence after its acquire
    // loads, which later loads cannot pass.
    seq_.store(s + 1, std::memory_order_relaxed);
    frames_.store(frames, std::memory_order_release);
    stamp_ns_.store(stamp_ns, std::memory_order_release);
    seq_.store(s + 2, std::memory_order_release);
  }
  void begin_replace() { generation_.fetch_add(1, std::memory_order_acq_rel); }
  void end_replace(uint64_t frames) {
    publish_frame(frames, std::numeric_limits<int64_t>::min());
    generation_.fetch_add(1, std::memory_order_acq_rel);
  }

  MapSnapshot read() const {
    MapSnapshot out;
    out.generation = generation_.load(std::memory_order_acquire);
    for (int i = 0; i < kRetries; ++i) {
      const uint64_t s1 = seq_.load(std::memory_order_acquire);
      if (s1 & 1u) continue;
      out.frames = frames_.load(std::memory_order_acquire);
      out.newest_stamp_ns = stamp_ns_.load(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s1) return out;
    }
    out.consistent = false;
    return out;
  }
  uint64_t generation() const { return generation_.load(std::memory_order_acquire); }

 private:
  std::atomic<uint64_t> seq_{0};
  std::atomic<uint64_t> frames_{0};
  std::atomic<int64_t> stamp_ns_{std::numeric_limits<int64_t>::min()};
  std::atomic<uint64_t> generation_{0};
};

}  // namespace forcefield::service
