#include "vk/gpu_timer.h"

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
  const auto [result, ticks] = vk_call("read timestamps", [&] {
    return pool_.getResults<uint64_t>(0, 2, 2 * sizeof(uint64_t), sizeof(uint64_t), vk::QueryResultFlagBits::e64);
  });
  if (result != vk::Result::eSuccess || ticks[1] < ticks[0]) return std::nullopt;
  return static_cast<double>(ticks[1] - ticks[0]) * period_ns_ * 1e-9;
}

}  // namespace forcefield::vk_detail
