// The hand-over of frames to the integration thread (host/service/frame_mailbox.h): newest wins
// for a producer that does not wait, and none is lost for one that waits (the replay's --no-drop).
#include <chrono>
#include <cstdint>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "service/frame_mailbox.h"

namespace forcefield::service {
namespace {

using namespace std::chrono_literals;

TEST(FrameMailbox, ANewerFrameReplacesAPendingOneAndWaitTakenSaysWhenItIsTaken) {
  FrameMailbox box;
  DepthFrame* working = box.initial_working();
  box.spare().frame_seq = 1;
  EXPECT_EQ(box.publish(), FrameMailbox::Publish::kQueued);
  EXPECT_FALSE(box.wait_taken(0, 20ms)) << "frame 1 is still pending";
  EXPECT_TRUE(box.wait_taken(3, 0ms)) << "camera 3 has nothing pending";
  box.spare().frame_seq = 2;
  EXPECT_EQ(box.publish(), FrameMailbox::Publish::kReplacedOlder);
  ASSERT_TRUE(box.take(working, 0ms));
  EXPECT_EQ(working->frame_seq, 2u) << "newest wins";
  EXPECT_TRUE(box.wait_taken(0, 0ms));
  EXPECT_FALSE(box.take(working, 0ms)) << "frame 1 was dropped, not kept";
}

// A producer that waits for each frame to be taken loses none, however slow the consumer; the
// consumer sees every sequence number once, in order. (Run under ThreadSanitizer too.)
TEST(FrameMailbox, AProducerThatWaitsForEachFrameToBeTakenLosesNone) {
  constexpr uint64_t kFrames = 200;
  FrameMailbox box;
  std::vector<uint64_t> seen;
  std::thread consumer([&] {
    DepthFrame* working = box.initial_working();
    while (seen.size() < kFrames) {
      if (!box.take(working, 1000ms)) continue;
      seen.push_back(working->frame_seq);
      if (seen.size() % 16 == 0) std::this_thread::sleep_for(1ms);  // a slow frame now and then
    }
  });
  uint64_t replaced = 0;
  for (uint64_t seq = 1; seq <= kFrames; ++seq) {
    box.spare().frame_seq = seq;
    box.spare().camera_id = 0;
    if (box.publish() == FrameMailbox::Publish::kReplacedOlder) ++replaced;
    while (!box.wait_taken(0, 100ms)) {
    }
  }
  consumer.join();
  EXPECT_EQ(replaced, 0u);
  ASSERT_EQ(seen.size(), kFrames);
  for (uint64_t i = 0; i < kFrames; ++i) EXPECT_EQ(seen[i], i + 1);
}

}  // namespace
}  // namespace forcefield::service
