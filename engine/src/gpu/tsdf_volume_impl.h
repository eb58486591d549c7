#pragma once
// Private: the GPU resources of a TsdfVolume, shared with the passes that read the volume
// (the force query binds the same slab buffers).
#include <optional>
#include <vector>

#include "forcefield/tsdf_volume.h"
#include "vk/buffer.h"
#include "vk/commands.h"
#include "vk/pipeline.h"

namespace forcefield {

struct TsdfVolume::Impl {
  using Buffer = vk_detail::Buffer;
  vk_detail::EngineImpl& engine;
  std::vector<Buffer> slabs;
  std::optional<Buffer> depth;  // host-visible, read by the shader directly
  vk_detail::ComputePipeline pipeline;
  vk::raii::DescriptorPool descriptor_pool{nullptr};
  std::vector<vk::raii::DescriptorSet> sets;  // one per slab
  vk::raii::QueryPool timestamps{nullptr};
  vk_detail::CommandContext commands;

  Impl(vk_detail::EngineImpl& e, const VolumeLayout& layout, int64_t nx);
  /// (Re)creates the depth buffer when the image size changes and points every set at it.
  void ensure_depth_buffer(uint64_t pixels);
};


}  // namespace forcefield
