#include "vk/commands.h"

#include <mutex>
#include <string>

namespace forcefield::vk_detail {

CommandContext::CommandContext(EngineImpl& engine, QueueRole role) : engine_(&engine), role_(role) {
  vk_call("create command context", [&] {
    pool_ = vk::raii::CommandPool(
        engine.device,
        vk::CommandPoolCreateInfo(vk::CommandPoolCreateFlagBits::eResetCommandBuffer, engine.family(role)));
    vk::raii::CommandBuffers buffers(engine.device,
                                     vk::CommandBufferAllocateInfo(*pool_, vk::CommandBufferLevel::ePrimary, 1));
    cmd_ = std::move(buffers[0]);
    fence_ = vk::raii::Fence(engine.device, vk::FenceCreateInfo());
  });
}

void CommandContext::run(const std::function<void(const vk::raii::CommandBuffer&)>& record) {
  vk_call("record and submit", [&] {
    cmd_.reset();
    cmd_.begin(vk::CommandBufferBeginInfo(vk::CommandBufferUsageFlagBits::eOneTimeSubmit));
    record(cmd_);
    cmd_.end();
    engine_->device.resetFences(*fence_);
    const vk::CommandBuffer cmd = *cmd_;
    std::lock_guard lock(engine_->mutex_for(role_));
    engine_->queue_for(role_).submit(vk::SubmitInfo({}, {}, cmd), *fence_);
  });
  const auto timeout_ns = static_cast<uint64_t>(
      std::chrono::duration_cast<std::chrono::nanoseconds>(engine_->options.fence_timeout).count());
  const vk::Result r =
      vk_call("wait for fence", [&] { return engine_->device.waitForFences(*fence_, VK_TRUE, timeout_ns); });
  if (r == vk::Result::eTimeout) {
    throw Error(ErrorCode::kTimeout,
                "GPU work did not finish within " + std::to_string(engine_->options.fence_timeout.count()) + " ms");
  }
}

void memory_barrier(const vk::raii::CommandBuffer& cmd, vk::PipelineStageFlags src_stage, vk::AccessFlags src_access,
                    vk::PipelineStageFlags dst_stage, vk::AccessFlags dst_access) {
  const vk::MemoryBarrier barrier(src_access, dst_access);
  cmd.pipelineBarrier(src_stage, dst_stage, {}, barrier, {}, {});
}

}  // namespace forcefield::vk_detail
