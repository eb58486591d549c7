#include "vk/buffer.h"

#include <vector>

namespace forcefield::vk_detail {

Buffer::Buffer(EngineImpl& engine, uint64_t size_bytes, vk::BufferUsageFlags usage, MemoryUse use) : size_(size_bytes) {
  vk_call("create buffer", [&] {
    // Two queue families (a separate force-pass queue, EngineImpl::query_queue): concurrent
    // sharing, so the volume's slabs need no ownership transfers between them.
    const std::vector<uint32_t> families = engine.sharing_families();
    buffer_ = vk::raii::Buffer(
        engine.device,
        vk::BufferCreateInfo({}, size_bytes, usage,
                             families.empty() ? vk::SharingMode::eExclusive : vk::SharingMode::eConcurrent, families));
    const auto req = buffer_.getMemoryRequirements();
    const uint32_t type = use == MemoryUse::kDeviceLocal
                              ? engine.find_memory_type(req.memoryTypeBits, vk::MemoryPropertyFlagBits::eDeviceLocal)
                              : engine.find_memory_type(req.memoryTypeBits,
                                                        vk::MemoryPropertyFlagBits::eHostVisible |
                                                            vk::MemoryPropertyFlagBits::eHostCoherent,
                                                        vk::MemoryPropertyFlagBits::eHostCached);
    memory_ = vk::raii::DeviceMemory(engine.device, vk::MemoryAllocateInfo(req.size, type));
    buffer_.bindMemory(*memory_, 0);
    // Host-visible memory stays mapped: staging buffers always, device-local ones where the
    // device is unified or CPU-backed (lavapipe), so the host can read the volume in place.
    const auto flags = engine.memory_properties.memoryTypes[type].propertyFlags;
    if (use == MemoryUse::kHostVisible ||
        (engine.options.map_device_memory && flags & vk::MemoryPropertyFlagBits::eHostVisible &&
         flags & vk::MemoryPropertyFlagBits::eHostCoherent)) {
      mapped_ = memory_.mapMemory(0, VK_WHOLE_SIZE);
    }
  });
}

Buffer::~Buffer() {
  if (mapped_ != nullptr && *memory_) memory_.unmapMemory();
}

}  // namespace forcefield::vk_detail
