// Headless device selection and its errors.
#include <gtest/gtest.h>

#include <string>

#include "forcefield/engine.h"
#include "forcefield/error.h"

namespace forcefield {
namespace {

TEST(DeviceSelection, EnumeratesDevicesWithTheLimitsThatSizeResources) {
  const auto devices = enumerate_devices();
  ASSERT_FALSE(devices.empty()) << "no Vulkan device (lavapipe: mesa-vulkan-drivers)";
  bool any_suitable = false;
  for (const auto& d : devices) {
    EXPECT_FALSE(d.name.empty());
    EXPECT_GT(d.limits.max_storage_buffer_range, 0u);
    EXPECT_GT(d.limits.max_memory_allocation_size, 0u);
    EXPECT_GE(d.limits.max_push_constants_size, 128u);
    any_suitable = any_suitable || d.suitable;
    if (!d.suitable) {
      EXPECT_FALSE(d.rejection.empty());
    }
  }
  EXPECT_TRUE(any_suitable);
}

TEST(DeviceSelection, ChoosesByNameSubstringCaseInsensitively) {
  const auto devices = enumerate_devices();
  ASSERT_FALSE(devices.empty());
  const std::string name = devices.front().name;
  EngineOptions options;
  options.enable_validation = true;
  options.device_substring = name.substr(0, 4);
  for (auto& c : options.device_substring) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  Engine engine(options);
  EXPECT_EQ(engine.device().name.substr(0, 4), name.substr(0, 4));
  EXPECT_EQ(engine.validation_message_count(), 0u);
}

TEST(DeviceSelection, NoSuitableDeviceListsEveryCandidateAndWhy) {
  EngineOptions options;
  options.device_substring = "no-such-gpu-9000";
  try {
    Engine engine(options);
    FAIL() << "expected kNoSuitableDevice";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kNoSuitableDevice);
    const std::string message = e.what();
    for (const auto& d : enumerate_devices()) {
      EXPECT_NE(message.find(d.name), std::string::npos) << message;
    }
    EXPECT_NE(message.find("does not contain 'no-such-gpu-9000'"), std::string::npos) << message;
  }
}

// The force pass gets a queue of its own exactly where the device has a second compute queue and
// the test aid allows it. On lavapipe (one queue) it shares the queue: that path is the one
// tested here; the separate-queue path is untested on hardware (engine.h).
TEST(DeviceSelection, SecondComputeQueueOnlyWhereTheDeviceHasOne) {
  EngineOptions options;
  options.enable_validation = true;
  Engine engine(options);
  EXPECT_EQ(engine.separate_query_queue(), engine.device().second_compute_queue);
  if (engine.device().driver_name == "llvmpipe") {
    EXPECT_FALSE(engine.device().second_compute_queue) << "lavapipe has one queue";
  }
  options.use_second_queue = false;
  Engine one_queue(options);
  EXPECT_FALSE(one_queue.separate_query_queue());
  EXPECT_EQ(one_queue.device().second_compute_queue, engine.device().second_compute_queue);
  EXPECT_EQ(engine.validation_message_count() + one_queue.validation_message_count(), 0u);
}

}  // namespace
}  // namespace forcefield
