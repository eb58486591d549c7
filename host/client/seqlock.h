#pragma once
// The double-buffered seqlock of the real-time plane (docs/protocol.md, "Double-buffered
// seqlock"): one writer publishes fixed-size records into a channel in shared memory; any number
// of readers, in any process, copy the newest complete record without ever waiting for the writer.
//
// Layout of a channel (offsets in bytes, P = payload bytes, a multiple of 8):
//   0       u64 published   records published so far (0 = none yet)
//   8       u64 reserved    0
//   16      u64 slot 0 seq  2k − 1 while record k is written into it, 2k once complete
//   24      P   slot 0 payload
//   24 + P  u64 slot 1 seq
//   32 + P  P   slot 1 payload
//
// Writer, record k = published + 1 into slot k mod 2: seq = 2k − 1, release fence, the payload as
// 8-byte stores, seq = 2k (release), published = k (release). It never touches the slot that
// `published` names, so a reader copying that slot is disturbed only if two more records are
// written during its copy, and a writer killed mid-record leaves the previous record readable.
// Reader: published = k (acquire; 0 → kEmpty), seq of slot k mod 2 (acquire) must be 2k, copy the
// payload, acquire fence, re-load seq: unchanged → the copy is consistent; else start again from
// `published`, at most kSeqlockMaxTries times, then kBusy.
//
// Every access to the channel — the sequence words and every payload word — is a 32/64-bit atomic
// access through std::atomic_ref (the payload words relaxed; the fences order them), so the
// concurrent copy is not a data race in the C++ memory model and ThreadSanitizer sees none. The
// payload is moved in and out as words with std::bit_cast: no type punning of the shared bytes.
//
// Real time: header-only, no allocation, no locks, no system calls; a read is at most
// kSeqlockMaxTries copies of P bytes; a write is one copy.
// Thread safety: per channel, one writer at a time (in all processes together) — two concurrent
// writers corrupt it; readers are unrestricted, concurrent with each other and with the writer.
#include <array>
#include <atomic>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <type_traits>

namespace forcefield::client {

/// Consistent copies a reader attempts before it reports kBusy (docs/protocol.md: 8).
inline constexpr int kSeqlockMaxTries = 8;

static_assert(std::atomic_ref<uint64_t>::is_always_lock_free, "the seqlock needs lock-free 64-bit atomics");
static_assert(std::atomic_ref<uint32_t>::is_always_lock_free, "the segment needs lock-free 32-bit atomics");

/// A channel of records of kPayloadBytes bytes, as it lies in shared memory.
template <size_t kPayloadBytes>
struct SeqlockChannel {
  static_assert(kPayloadBytes > 0 && kPayloadBytes % 8 == 0, "a seqlock payload is a whole number of 8-byte words");
  static constexpr size_t kPayloadWords = kPayloadBytes / 8;
  struct Slot {
    uint64_t seq;                                 // 2k − 1 while record k is written, 2k when complete
    std::array<uint64_t, kPayloadWords> payload;  // the record, as words
  };
  uint64_t published;  // records published; the newest is in slot[published % 2]
  uint64_t reserved;   // 0
  std::array<Slot, 2> slot;
};

enum class SeqlockRead {
  kOk,     // `out` holds the newest record
  kEmpty,  // nothing published yet
  kBusy,   // the writer rewrote the slot during every one of kSeqlockMaxTries copies
};

/// Records published so far (acquire). The writer reads it to number its next record.
template <size_t N>
inline uint64_t seqlock_published(SeqlockChannel<N>& channel) noexcept {
  return std::atomic_ref<uint64_t>(channel.published).load(std::memory_order_acquire);
}

// GCC warns that ThreadSanitizer does not model std::atomic_thread_fence (-Wtsan). Here that costs
// nothing: every shared access is atomic, so there is no plain access whose ordering TSan would
// need the fences for; the fences remain for the hardware, as the protocol requires.
#if defined(__GNUC__) && !defined(__clang__) && defined(__SANITIZE_THREAD__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wtsan"
#endif

/// Publishes `payload` as record published + 1 and returns that record's number (≥ 1).
/// Payload: trivially copyable, exactly N bytes.
template <class Payload, size_t N>
inline uint64_t seqlock_publish(SeqlockChannel<N>& channel, const Payload& payload) noexcept {
  static_assert(sizeof(Payload) == N && std::is_trivially_copyable_v<Payload>, "the payload must be N plain bytes");
  using Words = std::array<uint64_t, N / 8>;
  const Words words = std::bit_cast<Words>(payload);
  // Only this writer stores `published`, so its own last value needs no ordering.
  const uint64_t k = std::atomic_ref<uint64_t>(channel.published).load(std::memory_order_relaxed) + 1;
  auto& slot = channel.slot[k % 2];
  std::atomic_ref<uint64_t>(slot.seq).store(2 * k - 1, std::memory_order_relaxed);
  std::atomic_thread_fence(std::memory_order_release);
  for (size_t i = 0; i < words.size(); ++i) {
    std::atomic_ref<uint64_t>(slot.payload[i]).store(words[i], std::memory_order_relaxed);
  }
  std::atomic_ref<uint64_t>(slot.seq).store(2 * k, std::memory_order_release);
  std::atomic_ref<uint64_t>(channel.published).store(k, std::memory_order_release);
  return k;
}

/// Copies the newest complete record into `out` (and its number into *record when given).
/// Leaves `out` unchanged unless it returns kOk.
template <class Payload, size_t N>
inline SeqlockRead seqlock_read(SeqlockChannel<N>& channel, Payload& out, uint64_t* record = nullptr) noexcept {
  static_assert(sizeof(Payload) == N && std::is_trivially_copyable_v<Payload>, "the payload must be N plain bytes");
  using Words = std::array<uint64_t, N / 8>;
  Words words;
  for (int attempt = 0; attempt < kSeqlockMaxTries; ++attempt) {
    const uint64_t k = std::atomic_ref<uint64_t>(channel.published).load(std::memory_order_acquire);
    if (k == 0) return SeqlockRead::kEmpty;
    auto& slot = channel.slot[k % 2];
    const uint64_t seq = std::atomic_ref<uint64_t>(slot.seq).load(std::memory_order_acquire);
    if (seq != 2 * k) continue;  // the writer has begun record k + 2 in this slot: re-read `published`
    for (size_t i = 0; i < words.size(); ++i) {
      words[i] = std::atomic_ref<uint64_t>(slot.payload[i]).load(std::memory_order_relaxed);
    }
    std::atomic_thread_fence(std::memory_order_acquire);
    if (std::atomic_ref<uint64_t>(slot.seq).load(std::memory_order_relaxed) != seq) continue;  // torn: again
    out = std::bit_cast<Payload>(words);
    if (record != nullptr) *record = k;
    return SeqlockRead::kOk;
  }
  return SeqlockRead::kBusy;
}

#if defined(__GNUC__) && !defined(__clang__) && defined(__SANITIZE_THREAD__)
#pragma GCC diagnostic pop
#endif

}  // namespace forcefield::client
