// Device copy bandwidth (forcefield/bandwidth.h): vkCmdCopyBuffer between two device-local buffers.
#include "forcefield/bandwidth.h"

#include <algorithm>
#include <chrono>
#include <limits>
#include <string>

#include "forcefield/error.h"
#include "vk/buffer.h"
#include "vk/commands.h"
#include "vk/gpu_timer.h"

namespace forcefield {

double measure_device_copy_bandwidth_gbps(Engine& engine, uint64_t bytes, int repeats) {
  if (bytes == 0 || bytes % 4 != 0) {
    throw Error(ErrorCode::kInvalidArgument,
                "device copy size must be a positive multiple of 4 bytes, got " + std::to_string(bytes));
  }
  if (repeats < 1) {
    throw Error(ErrorCode::kInvalidArgument, "device copy repeats must be >= 1, got " + std::to_string(repeats));
  }
  const DeviceLimits& limits = engine.device().limits;
  if (bytes > limits.max_buffer_size || bytes > limits.max_memory_allocation_size) {
    throw Error(ErrorCode::kDeviceLimit, "device copy buffer of " + std::to_string(bytes) +
                                             " bytes exceeds maxBufferSize (" + std::to_string(limits.max_buffer_size) +
                                             ") or maxMemoryAllocationSize (" +
                                             std::to_string(limits.max_memory_allocation_size) + ")");
  }
  if (limits.device_local_heap_bytes > 0 && 2 * bytes > limits.device_local_heap_bytes) {
    throw Error(ErrorCode::kDeviceLimit, "two device copy buffers of " + std::to_string(bytes) +
                                             " bytes exceed the largest device-local heap (" +
                                             std::to_string(limits.device_local_heap_bytes) + " bytes)");
  }

  vk_detail::EngineImpl& e = engine.impl();
  const auto usage = vk::BufferUsageFlagBits::eTransferSrc | vk::BufferUsageFlagBits::eTransferDst;
  vk_detail::Buffer src(e, bytes, usage, vk_detail::MemoryUse::kDeviceLocal);
  vk_detail::Buffer dst(e, bytes, usage, vk_detail::MemoryUse::kDeviceLocal);
  vk_detail::CommandContext commands(e);
  const vk_detail::GpuTimer timer(e);
  const vk::BufferCopy region(0, 0, bytes);

  // Fill both buffers (first touch of every page on CPU-backed devices), then one warm-up copy.
  commands.run([&](const vk::raii::CommandBuffer& cmd) {
    cmd.fillBuffer(*src.buffer(), 0, VK_WHOLE_SIZE, 0x3f800000u);  // 1.0f
    cmd.fillBuffer(*dst.buffer(), 0, VK_WHOLE_SIZE, 0u);
    // Fill writes → the copy's reads (src) and writes (dst).
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite,
                              vk::PipelineStageFlagBits::eTransfer,
                              vk::AccessFlagBits::eTransferRead | vk::AccessFlagBits::eTransferWrite);
    cmd.copyBuffer(*src.buffer(), *dst.buffer(), region);
  });

  double best_s = std::numeric_limits<double>::infinity();
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    commands.run([&](const vk::raii::CommandBuffer& cmd) {
      // The previous copy's writes of dst → this copy's writes of dst (write-after-write).
      vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite,
                                vk::PipelineStageFlagBits::eTransfer,
                                vk::AccessFlagBits::eTransferRead | vk::AccessFlagBits::eTransferWrite);
      timer.begin(cmd);
      cmd.copyBuffer(*src.buffer(), *dst.buffer(), region);
      timer.end(cmd);
    });
    const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::optional<double> gpu_s = timer.elapsed_s();
    const double seconds = gpu_s && *gpu_s > 0 ? *gpu_s : wall_s;
    best_s = std::min(best_s, seconds);
  }
  return 2.0 * static_cast<double>(bytes) / best_s / 1e9;
}

}  // namespace forcefield
