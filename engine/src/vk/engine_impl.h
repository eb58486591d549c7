#pragma once
// Private: what an Engine owns. Members are declared in the order that destroys them correctly
// (the device after everything made from it, the instance last).
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "forcefield/engine.h"
#include "vk/vk_common.h"

namespace forcefield::vk_detail {

struct ValidationLog {
  mutable std::mutex mutex;
  std::vector<std::string> messages;
};

struct EngineImpl {
  EngineOptions options;
  DeviceInfo info;
  ValidationLog validation;  // before the instance: the messenger callback writes here
  vk::raii::Context context;
  vk::raii::Instance instance{nullptr};
  vk::raii::DebugUtilsMessengerEXT messenger{nullptr};
  vk::raii::PhysicalDevice physical_device{nullptr};
  uint32_t queue_family = 0;
  vk::raii::Device device{nullptr};
  vk::raii::Queue queue{nullptr};
  /// vkQueueSubmit needs external synchronisation of the queue: every submit holds this, so
  /// passes owned by different threads (integration, force queries) may share the one queue.
  std::mutex queue_mutex;
  vk::PhysicalDeviceMemoryProperties memory_properties;

  /// A memory type index with all `required` and, if possible, all `preferred` properties.
  uint32_t find_memory_type(uint32_t type_bits, vk::MemoryPropertyFlags required,
                            vk::MemoryPropertyFlags preferred = {}) const;
};

}  // namespace forcefield::vk_detail
