#pragma once
// Private: a VkBuffer with its own allocation. Host-visible buffers stay mapped for their life.
#include <cstdint>

#include "vk/engine_impl.h"

namespace forcefield::vk_detail {

enum class MemoryUse {
  kDeviceLocal,  // GPU-resident data (the volume); host-visible too where the device is unified
  kHostVisible,  // staging / upload / readback: host-visible and coherent, mapped
};

class Buffer {
 public:
  Buffer(EngineImpl& engine, uint64_t size_bytes, vk::BufferUsageFlags usage, MemoryUse use);
  Buffer(Buffer&&) noexcept = default;
  Buffer& operator=(Buffer&&) noexcept = default;
  ~Buffer();

  const vk::raii::Buffer& buffer() const { return buffer_; }
  uint64_t size() const { return size_; }
  /// Host pointer of a kHostVisible buffer, or of a kDeviceLocal one whose memory is also
  /// host-visible and coherent (unified / CPU devices); nullptr otherwise.
  void* mapped() const { return mapped_; }

 private:
  uint64_t size_ = 0;
  vk::raii::Buffer buffer_{nullptr};
  vk::raii::DeviceMemory memory_{nullptr};
  void* mapped_ = nullptr;
};

}  // namespace forcefield::vk_detail
