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

/// Which queue a pass submits to. kQuery is the force pass's: a second compute queue where the
/// device has one (EngineImpl::separate_query_queue), else the one queue everything shares.
enum class QueueRole { kMain, kQuery };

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
  /// The force pass's queue: a second compute queue (index 1 of queue_family, or index 0 of
  /// another family with compute) where the device has one and EngineOptions::use_second_queue
  /// allows it; otherwise `queue` itself. UNTESTED ON HARDWARE: lavapipe has one queue.
  bool separate_query_queue = false;
  uint32_t query_queue_family = 0;
  vk::raii::Queue query_queue{nullptr};
  std::mutex query_queue_mutex;  // guards query_queue when it is separate
  vk::PhysicalDeviceMemoryProperties memory_properties;

  uint32_t family(QueueRole role) const {
    return role == QueueRole::kQuery && separate_query_queue ? query_queue_family : queue_family;
  }
  const vk::raii::Queue& queue_for(QueueRole role) const {
    return role == QueueRole::kQuery && separate_query_queue ? query_queue : queue;
  }
  std::mutex& mutex_for(QueueRole role) {
    return role == QueueRole::kQuery && separate_query_queue ? query_queue_mutex : queue_mutex;
  }
  /// Buffers used on both queues of two different families are created with concurrent sharing
  /// (no ownership transfers); these are the families, or empty where one family serves both.
  std::vector<uint32_t> sharing_families() const {
    if (!separate_query_queue || query_queue_family == queue_family) return {};
    return {queue_family, query_queue_family};
  }

  /// A memory type index with all `required` and, if possible, all `preferred` properties.
  uint32_t find_memory_type(uint32_t type_bits, vk::MemoryPropertyFlags required,
                            vk::MemoryPropertyFlags preferred = {}) const;
};

}  // namespace forcefield::vk_detail
