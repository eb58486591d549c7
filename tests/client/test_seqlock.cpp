// The double-buffered seqlock (host/client/seqlock.h): concurrent readers only ever copy whole
// records, in order; a writer that dies mid-record leaves the previous one readable; a reader
// gives up after kSeqlockMaxTries and says busy.
#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "client/realtime_layout.h"
#include "client/seqlock.h"

namespace forcefield::client {
namespace {

// A record the size of a result payload whose words all equal the record number: a torn copy
// (words of two records) shows as unequal words.
struct Record {
  std::array<uint64_t, kResultPayloadBytes / 8> words;
};
static_assert(sizeof(Record) == kResultPayloadBytes);

Record record_of(uint64_t n) {
  Record r;
  r.words.fill(n);
  return r;
}

// How this test was shown to catch a broken seqlock: with the re-check of `seq` after the copy
// taken out of seqlock_read (its `if (... != seq) continue;` line replaced by nothing), this test
// failed in 3 runs of 3 on the 2-vCPU development VM, e.g. "torn copy: words of records 1 and 61"
// (a reader preempted mid-copy while the writer went on), 5 to 12 torn copies per run, and
// records seen out of order. With the re-check restored it passes.
TEST(Seqlock, ConcurrentReadersCopyOnlyWholeRecordsInOrder) {
  constexpr uint64_t kRecords = 20'000;
  constexpr int kReaders = 2;
  auto channel = std::make_unique<ResultChannel>();
  std::atomic<bool> writer_done{false};
  std::atomic<uint64_t> torn{0}, out_of_order{0}, mislabelled{0};
  std::array<uint64_t, kReaders> ok_reads{}, busy_reads{}, last_seen{};

  std::vector<std::thread> readers;
  for (int t = 0; t < kReaders; ++t) {
    readers.emplace_back([&, t] {
      uint64_t previous = 0;
      Record copy;
      for (;;) {
        const bool done = writer_done.load(std::memory_order_acquire);
        uint64_t k = 0;
        const SeqlockRead r = seqlock_read(*channel, copy, &k);
        if (r == SeqlockRead::kBusy) ++busy_reads[t];
        if (r == SeqlockRead::kOk) {
          ++ok_reads[t];
          const uint64_t n = copy.words[0];
          if (!std::all_of(copy.words.begin(), copy.words.end(), [n](uint64_t w) { return w == n; })) {
            if (torn.fetch_add(1) == 0) {
              ADD_FAILURE() << "torn copy: words of records " << *std::min_element(copy.words.begin(), copy.words.end())
                            << " and " << *std::max_element(copy.words.begin(), copy.words.end());
            }
          }
          if (n < previous) ++out_of_order;
          if (n != k) ++mislabelled;
          previous = n;
        }
        // Stop once the writer has finished and its last record has been read.
        if (done && r == SeqlockRead::kOk && previous == kRecords) break;
      }
      last_seen[t] = previous;
    });
  }
  std::thread writer([&] {
    for (uint64_t n = 1; n <= kRecords; ++n) {
      const uint64_t k = seqlock_publish(*channel, record_of(n));
      if (k != n) ADD_FAILURE() << "record " << n << " published as " << k;
    }
    writer_done.store(true, std::memory_order_release);
  });
  writer.join();
  for (auto& r : readers) r.join();

  EXPECT_EQ(torn.load(), 0u);
  EXPECT_EQ(out_of_order.load(), 0u) << "a reader saw an older record after a newer one";
  EXPECT_EQ(mislabelled.load(), 0u) << "the record number returned differs from the record copied";
  for (int t = 0; t < kReaders; ++t) {
    EXPECT_EQ(last_seen[t], kRecords);
    EXPECT_GT(ok_reads[t], 0u);
    std::printf("reader %d: %llu consistent copies, %llu busy\n", t, static_cast<unsigned long long>(ok_reads[t]),
                static_cast<unsigned long long>(busy_reads[t]));
  }
}

TEST(Seqlock, NothingPublishedReadsEmptyAndLeavesTheOutputAlone) {
  auto channel = std::make_unique<ResultChannel>();
  Record out = record_of(42);
  EXPECT_EQ(seqlock_read(*channel, out), SeqlockRead::kEmpty);
  EXPECT_EQ(out.words[0], 42u);
}

// A writer killed while writing record k + 1 leaves seq odd in the slot it was writing (half old,
// half new words) and `published` at k: readers still get record k, whole.
TEST(Seqlock, AWriterKilledMidRecordLeavesThePreviousRecordReadable) {
  auto channel = std::make_unique<ResultChannel>();
  seqlock_publish(*channel, record_of(1));
  seqlock_publish(*channel, record_of(2));
  // The writer's first steps for record 3 (slot 1), then it dies: seq = 2·3 − 1, half the words.
  auto& slot = channel->slot[3 % 2];
  store_atomic(slot.seq, uint64_t{5}, std::memory_order_relaxed);
  for (size_t i = 0; i < slot.payload.size() / 2; ++i) store_atomic(slot.payload[i], uint64_t{3});
  Record out{};
  uint64_t k = 0;
  for (int i = 0; i < 3; ++i) {  // as often as asked: never busy, always record 2
    ASSERT_EQ(seqlock_read(*channel, out, &k), SeqlockRead::kOk);
    EXPECT_EQ(k, 2u);
    EXPECT_TRUE(std::all_of(out.words.begin(), out.words.end(), [](uint64_t w) { return w == 2; }));
  }
  // A writer that takes over (the same channel, after a restart) continues with record 3.
  EXPECT_EQ(seqlock_publish(*channel, record_of(3)), 3u);
  ASSERT_EQ(seqlock_read(*channel, out, &k), SeqlockRead::kOk);
  EXPECT_EQ(k, 3u);
  EXPECT_TRUE(std::all_of(out.words.begin(), out.words.end(), [](uint64_t w) { return w == 3; }));
}

TEST(Seqlock, AWriterKilledInItsFirstRecordLeavesNothingToRead) {
  auto channel = std::make_unique<PoseChannel>();
  store_atomic(channel->slot[1].seq, uint64_t{1}, std::memory_order_relaxed);  // record 1 begun, never finished
  PosePayload out{};
  EXPECT_EQ(seqlock_read(*channel, out), SeqlockRead::kEmpty);
}

// The slot `published` names being rewritten (as when two records are written during one copy)
// on every attempt: the reader stops after kSeqlockMaxTries and reports busy, output untouched.
TEST(Seqlock, AReaderGivesUpAfterItsBoundedTriesAndSaysBusy) {
  auto channel = std::make_unique<PoseChannel>();
  PosePayload pose{};
  pose.pose_seq = 1;
  seqlock_publish(*channel, pose);
  pose.pose_seq = 2;
  seqlock_publish(*channel, pose);
  // published = 2 names slot 0, whose seq says record 4 is being written into it.
  store_atomic(channel->slot[0].seq, uint64_t{7}, std::memory_order_relaxed);
  PosePayload out{};
  out.pose_seq = 99;
  EXPECT_EQ(kSeqlockMaxTries, 8);
  EXPECT_EQ(seqlock_read(*channel, out), SeqlockRead::kBusy);
  EXPECT_EQ(out.pose_seq, 99u);
}

}  // namespace
}  // namespace forcefield::client
