#pragma once
// Private: one reusable command buffer with its pool and fence. submit_and_wait() waits on the
// fence with the engine's timeout (never vkDeviceWaitIdle) and throws Error{kTimeout} past it.
#include <functional>

#include "vk/engine_impl.h"

namespace forcefield::vk_detail {

class CommandContext {
 public:
  /// A pool, command buffer and fence for `role`'s queue (the force pass: QueueRole::kQuery).
  explicit CommandContext(EngineImpl& engine, QueueRole role = QueueRole::kMain);

  /// Resets and begins the command buffer, lets `record` fill it, submits and waits.
  void run(const std::function<void(const vk::raii::CommandBuffer&)>& record);

 private:
  EngineImpl* engine_;
  QueueRole role_;
  vk::raii::CommandPool pool_{nullptr};
  vk::raii::CommandBuffer cmd_{nullptr};  // after the pool: destroyed first
  vk::raii::Fence fence_{nullptr};
};

/// A global memory barrier between two pipeline stages; `why` names the hazard at the call site.
void memory_barrier(const vk::raii::CommandBuffer& cmd, vk::PipelineStageFlags src_stage, vk::AccessFlags src_access,
                    vk::PipelineStageFlags dst_stage, vk::AccessFlags dst_access);

}  // namespace forcefield::vk_detail
