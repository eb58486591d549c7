// The real-time segment's layout (host/client/realtime_layout.h) against docs/protocol.md's tables:
// the static_asserts in the header pin offsetof and sizeof; here every field is written through
// the structs and its bytes are looked for at the document's offset, little-endian, so a
// mismatch between the C++ names and the table (two fields swapped, a wrong type) shows too.
#include <array>
#include <bit>
#include <cstring>
#include <limits>
#include <memory>

#include <gtest/gtest.h>

#include "client/realtime_layout.h"

namespace forcefield::client {
namespace {

// The little-endian bytes of `value` are at base + offset.
template <class T>
::testing::AssertionResult bytes_at(const void* base, size_t offset, T value) {
  const auto expected = std::bit_cast<std::array<uint8_t, sizeof(T)>>(value);
  const auto* p = static_cast<const uint8_t*>(base) + offset;
  if (std::memcmp(p, expected.data(), sizeof(T)) == 0) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "the field's bytes are not at offset " << offset;
}

TEST(RealtimeLayout, SizesAreTheDocuments) {
  EXPECT_EQ(sizeof(SegmentHeader), 256u);
  EXPECT_EQ(sizeof(SetSlot), 8192u);
  EXPECT_EQ(sizeof(Segment), 131'328u);
  EXPECT_EQ(kSegmentBytes, 131'328u);
  EXPECT_EQ(sizeof(PosePayload), 72u);
  EXPECT_EQ(sizeof(ResultPayload), 2672u);
  EXPECT_EQ(sizeof(PoseChannel), 16u + 2 * 80);
  EXPECT_EQ(sizeof(ResultChannel), 16u + 2 * 2680);
  EXPECT_EQ(kSegmentMagic, (std::array<uint8_t, 4>{'F', 'F', 'R', 'T'}));
  EXPECT_EQ(kSegmentVersion, 1);
}

TEST(RealtimeLayout, HeaderFieldsLandAtTheDocumentsOffsets) {
  auto segment = std::make_unique<Segment>();
  std::memset(static_cast<void*>(segment.get()), 0, sizeof(Segment));
  SegmentHeader& h = segment->header;
  h.magic = kSegmentMagic;
  h.version = 0x0102;
  h.header_bytes = 0x0304;
  h.max_sets = 0x05060708;
  h.max_points = 0x090a0b0c;
  h.segment_bytes = 0x1112131415161718;
  h.set_bytes = 0x2122232425262728;
  h.sets_offset = 0x3132333435363738;
  h.service_pid = 0x41424344;
  store_atomic(h.service_state, 0x45464748u);
  store_atomic(h.heartbeat_ns, int64_t{-0x5152535455565758});
  store_atomic(h.doorbell, 0x61626364u);
  store_atomic(h.service_sleeping, 0x65666768u);
  h.stale_after_ns = 0x7172737475767778;
  const void* base = segment.get();
  EXPECT_TRUE(bytes_at(base, 0, kSegmentMagic));
  EXPECT_TRUE(bytes_at(base, 4, uint16_t{0x0102}));
  EXPECT_TRUE(bytes_at(base, 6, uint16_t{0x0304}));
  EXPECT_TRUE(bytes_at(base, 8, uint32_t{0x05060708}));
  EXPECT_TRUE(bytes_at(base, 12, uint32_t{0x090a0b0c}));
  EXPECT_TRUE(bytes_at(base, 16, uint64_t{0x1112131415161718}));
  EXPECT_TRUE(bytes_at(base, 24, uint64_t{0x2122232425262728}));
  EXPECT_TRUE(bytes_at(base, 32, uint64_t{0x3132333435363738}));
  EXPECT_TRUE(bytes_at(base, 40, uint32_t{0x41424344}));
  EXPECT_TRUE(bytes_at(base, 44, uint32_t{0x45464748}));
  EXPECT_TRUE(bytes_at(base, 48, int64_t{-0x5152535455565758}));
  EXPECT_TRUE(bytes_at(base, 56, uint32_t{0x61626364}));
  EXPECT_TRUE(bytes_at(base, 60, uint32_t{0x65666768}));
  EXPECT_TRUE(bytes_at(base, 64, int64_t{0x7172737475767778}));
  // Nothing spilled into the reserved bytes 72 … 255.
  for (size_t i = 72; i < 256; ++i) ASSERT_EQ(static_cast<const uint8_t*>(base)[i], 0) << "byte " << i;
}

TEST(RealtimeLayout, SetSlotFieldsLandAtTheDocumentsOffsets) {
  auto segment = std::make_unique<Segment>();
  std::memset(static_cast<void*>(segment.get()), 0, sizeof(Segment));
  constexpr uint32_t s = 5;
  SetSlot& slot = segment->sets[s];
  store_atomic(slot.state, 0x01020304u);
  slot.point_count = 0x05060708;
  store_atomic(slot.generation, 0x090a0b0cu);
  slot.owner_pid = 0x0d0e0f10;
  slot.name = {'l', 'i', 'n', 'k', '7'};
  slot.t_L_R = {1.5, -2.25, 3.125};
  slot.q_L_R = {0.5, -0.5, 0.25, -0.25};
  slot.p_L[0] = {10.5, 11.5, 12.5};
  slot.p_L[63] = {-1.0, -2.0, -3.0};
  store_atomic(slot.pose.published, uint64_t{0x1111111111111111});
  store_atomic(slot.pose.slot[0].seq, uint64_t{0x2222222222222222});
  slot.pose.slot[0].payload[0] = 0x3333333333333333;
  store_atomic(slot.pose.slot[1].seq, uint64_t{0x4444444444444444});
  slot.pose.slot[1].payload[8] = 0x5555555555555555;  // the last word of slot 1's 72 bytes
  store_atomic(slot.result.published, uint64_t{0x6666666666666666});
  store_atomic(slot.result.slot[1].seq, uint64_t{0x7777777777777777});
  slot.result.slot[1].payload[333] = 0x7878787878787878;  // the last word of slot 1's 2672 bytes

  const auto* base = reinterpret_cast<const uint8_t*>(segment.get()) + 256 + s * 8192;
  EXPECT_EQ(reinterpret_cast<const uint8_t*>(&slot), base);
  EXPECT_TRUE(bytes_at(base, 0, uint32_t{0x01020304}));
  EXPECT_TRUE(bytes_at(base, 4, uint32_t{0x05060708}));
  EXPECT_TRUE(bytes_at(base, 8, uint32_t{0x090a0b0c}));
  EXPECT_TRUE(bytes_at(base, 12, uint32_t{0x0d0e0f10}));
  EXPECT_EQ(std::memcmp(base + 16, "link7\0\0", 7), 0);
  EXPECT_TRUE(bytes_at(base, 64, 1.5));
  EXPECT_TRUE(bytes_at(base, 72, -2.25));
  EXPECT_TRUE(bytes_at(base, 80, 3.125));
  EXPECT_TRUE(bytes_at(base, 88, 0.5));
  EXPECT_TRUE(bytes_at(base, 112, -0.25));
  EXPECT_TRUE(bytes_at(base, 128, 10.5));
  EXPECT_TRUE(bytes_at(base, 144, 12.5));
  EXPECT_TRUE(bytes_at(base, 128 + 63 * 24 + 16, -3.0));
  // Pose channel at 1664: published 0, slot 0 seq 16, payload 24, slot 1 seq 24 + 72, payload 32 + 72.
  EXPECT_TRUE(bytes_at(base, 1664 + 0, uint64_t{0x1111111111111111}));
  EXPECT_TRUE(bytes_at(base, 1664 + 16, uint64_t{0x2222222222222222}));
  EXPECT_TRUE(bytes_at(base, 1664 + 24, uint64_t{0x3333333333333333}));
  EXPECT_TRUE(bytes_at(base, 1664 + 24 + 72, uint64_t{0x4444444444444444}));
  EXPECT_TRUE(bytes_at(base, 1664 + 32 + 72 + 64, uint64_t{0x5555555555555555}));
  EXPECT_EQ(1664 + 176, 1840);  // the pose channel ends where reserved2 begins
  // Result channel at 1856: slot 1 seq at 24 + 2672, its last word at 32 + 2672 + 2664.
  EXPECT_TRUE(bytes_at(base, 1856 + 0, uint64_t{0x6666666666666666}));
  EXPECT_TRUE(bytes_at(base, 1856 + 24 + 2672, uint64_t{0x7777777777777777}));
  EXPECT_TRUE(bytes_at(base, 1856 + 32 + 2672 + 2664, uint64_t{0x7878787878787878}));
  EXPECT_EQ(1856 + 5376, 7232);
  for (size_t i = 7232; i < 8192; ++i) ASSERT_EQ(base[i], 0) << "reserved byte " << i;
}

TEST(RealtimeLayout, PayloadFieldsLandAtTheDocumentsOffsets) {
  PosePayload pose{};
  pose.pose_seq = 0x0102030405060708;
  pose.stamp_ns = -12345;
  pose.t_W_L = {1.0, 2.0, 3.0};
  pose.q_W_L = {0.1, 0.2, 0.3, 0.4};
  const auto pose_bytes = std::bit_cast<std::array<uint8_t, 72>>(pose);
  EXPECT_TRUE(bytes_at(pose_bytes.data(), 0, uint64_t{0x0102030405060708}));
  EXPECT_TRUE(bytes_at(pose_bytes.data(), 8, int64_t{-12345}));
  EXPECT_TRUE(bytes_at(pose_bytes.data(), 16, 1.0));
  EXPECT_TRUE(bytes_at(pose_bytes.data(), 32, 3.0));
  EXPECT_TRUE(bytes_at(pose_bytes.data(), 40, 0.1));
  EXPECT_TRUE(bytes_at(pose_bytes.data(), 64, 0.4));

  auto result = std::make_unique<ResultPayload>();
  std::memset(static_cast<void*>(result.get()), 0, sizeof(ResultPayload));
  result->pose_seq = 11;
  result->pose_stamp_ns = 12;
  result->computed_ns = 13;
  result->map_frames = 14;
  result->map_stamp_ns = INT64_MIN;
  result->generation = 15;
  result->point_count = 16;
  result->flags = result_flags::kPoseInvalid | result_flags::kMapChanged;
  result->n_cp = 17;
  result->force_R = {1.25, 1.5, 1.75};
  result->torque_R = {2.25, 2.5, 2.75};
  result->wrench_scale = 0.5;
  result->points[0] = PointPayload{{3.25, 3.5, 3.75}, -0.01, 0x80000001u, 999u};
  result->points[63].observed_count = 0xabcdef01u;
  const void* r = result.get();
  EXPECT_TRUE(bytes_at(r, 0, uint64_t{11}));
  EXPECT_TRUE(bytes_at(r, 8, int64_t{12}));
  EXPECT_TRUE(bytes_at(r, 16, int64_t{13}));
  EXPECT_TRUE(bytes_at(r, 24, uint64_t{14}));
  EXPECT_TRUE(bytes_at(r, 32, int64_t{INT64_MIN}));
  EXPECT_TRUE(bytes_at(r, 40, uint32_t{15}));
  EXPECT_TRUE(bytes_at(r, 44, uint32_t{16}));
  EXPECT_TRUE(bytes_at(r, 48, uint32_t{3}));  // bit 0 pose_invalid, bit 1 map_changed
  EXPECT_TRUE(bytes_at(r, 52, uint32_t{17}));
  EXPECT_TRUE(bytes_at(r, 56, 1.25));
  EXPECT_TRUE(bytes_at(r, 72, 1.75));
  EXPECT_TRUE(bytes_at(r, 80, 2.25));
  EXPECT_TRUE(bytes_at(r, 96, 2.75));
  EXPECT_TRUE(bytes_at(r, 104, 0.5));
  EXPECT_TRUE(bytes_at(r, 112, 3.25));
  EXPECT_TRUE(bytes_at(r, 112 + 24, -0.01));
  EXPECT_TRUE(bytes_at(r, 112 + 32, uint32_t{0x80000001u}));
  EXPECT_TRUE(bytes_at(r, 112 + 36, uint32_t{999}));
  EXPECT_TRUE(bytes_at(r, 112 + 63 * 40 + 36, uint32_t{0xabcdef01u}));
}

TEST(RealtimeLayout, ThePublishedRecordLandsInTheSlotTheDocumentNames) {
  PoseChannel channel{};
  PosePayload pose{};
  pose.pose_seq = 1;
  pose.stamp_ns = 0x7777;
  EXPECT_EQ(seqlock_publish(channel, pose), 1u);
  const auto* base = reinterpret_cast<const uint8_t*>(&channel);
  // Record 1 → slot 1 mod 2 = 1: seq 2 at 24 + 72, payload at 32 + 72.
  EXPECT_TRUE(bytes_at(base, 0, uint64_t{1}));
  EXPECT_TRUE(bytes_at(base, 24 + 72, uint64_t{2}));
  EXPECT_TRUE(bytes_at(base, 32 + 72, uint64_t{1}));
  EXPECT_TRUE(bytes_at(base, 32 + 72 + 8, int64_t{0x7777}));
  pose.pose_seq = 2;
  EXPECT_EQ(seqlock_publish(channel, pose), 2u);
  // Record 2 → slot 0: seq 4 at 16, payload at 24; published 2.
  EXPECT_TRUE(bytes_at(base, 0, uint64_t{2}));
  EXPECT_TRUE(bytes_at(base, 16, uint64_t{4}));
  EXPECT_TRUE(bytes_at(base, 24, uint64_t{2}));
}

TEST(RealtimeLayout, ElapsedSaturatesInsteadOfOverflowing) {
  constexpr int64_t kMin = std::numeric_limits<int64_t>::min();
  constexpr int64_t kMax = std::numeric_limits<int64_t>::max();
  EXPECT_EQ(elapsed_ns(10, 3), 7);
  EXPECT_EQ(elapsed_ns(3, 10), -7);
  EXPECT_EQ(elapsed_ns(0, kMin), kMax) << "0 − INT64_MIN does not fit: saturates";
  EXPECT_EQ(elapsed_ns(kMax, -1), kMax);
  EXPECT_EQ(elapsed_ns(-2, kMax), kMin);
  EXPECT_EQ(elapsed_ns(kMin, 1), kMin);
  EXPECT_EQ(elapsed_ns(kMax, kMax), 0);
}

}  // namespace
}  // namespace forcefield::client
