#include "vk/gpu_timer.h"

#include <array>
#include <cstdint>
#include <string>

#include "vk/vk_common.h"

namespace forcefield::vk_detail {

GpuTimer::GpuTimer(EngineImpl& engine) : period_ns_(engine.info.limits.timestamp_period_ns) {
  if (!engine.info.limits.timestamps) return;
  pool_ = vk_call("create timestamp query pool", [&] {
    return vk::raii::QueryPool(engine.device, vk::QueryPoolCreateInfo({}, vk::QueryType::eTimestamp, 2));
  });
}

void GpuTimer::begin(const vk::raii::CommandBuffer& cmd) const {
  if (!*pool_) return;
  cmd.resetQueryPool(*pool_, 0, 2);
  cmd.writeTimestamp(vk::PipelineStageFlagBits::eTopOfPipe, *pool_, 0);
}

void GpuTimer::end(const vk::raii::CommandBuffer& cmd) const {
  if (*pool_) cmd.writeTimestamp(vk::PipelineStageFlagBits::eBottomOfPipe, *pool_, 1);
}

std::optional<double> GpuTimer::elapsed_s() const {
  if (!*pool_) return std::nullopt;
  // The C entry point into a local array: QueryPool::getResults returns a std::vector, and the
  // integrator reads its timer once per frame in steady state, where it allocates nothing.
  std::array<uint64_t, 2> ticks{};
  const auto result = static_cast<vk::Result>(pool_.getDispatcher()->vkGetQueryPoolResults(
      static_cast<VkDevice>(pool_.getDevice()), static_cast<VkQueryPool>(*pool_), 0, 2, sizeof ticks, ticks.data(),
      sizeof(uint64_t), VK_QUERY_RESULT_64_BIT));
  if (result != vk::Result::eSuccess && result != vk::Result::eNotReady) {
    throw Error(ErrorCode::kVulkan, "read timestamps: " + vk::to_string(result), static_cast<int>(result));
  }
  if (result != vk::Result::eSuccess || ticks[1] < ticks[0]) return std::nullopt;
  return static_cast<double>(ticks[1] - ticks[0]) * period_ns_ * 1e-9;
}

}  // namespace forcefield::vk_detail
