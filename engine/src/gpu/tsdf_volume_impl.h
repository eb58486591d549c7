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
  vk::raii::BufferView depth_view{nullptr};  // R32_SFLOAT texels over `depth` (uniform texel buffer)
  std::optional<Buffer> tiles;  // host-visible min/max depth pyramid, read by cull.comp
  Buffer blocks;                // uint class per 8³ block, written by cull.comp
  uint64_t list_capacity;       // entries per work list
  Buffer block_lists;           // per slab a general and a free list (shared_types.h), by cull.comp
  Buffer dispatch_args;         // per list: (blocks listed, 1, 1), integrate's indirect dispatch
  uint32_t pyramid_levels = 0;
  vk_detail::ComputePipeline pipeline;       // integrate.comp (or its compact16 variant), general lists
  vk_detail::ComputePipeline free_pipeline;  // the same, specialised for the free lists
  vk_detail::ComputePipeline cull_pipeline;  // cull.comp
  vk::raii::DescriptorPool descriptor_pool{nullptr};
  std::vector<vk::raii::DescriptorSet> sets;  // per slab s: 2s general list, 2s + 1 free list
  vk::raii::DescriptorSet cull_set{nullptr};
  vk::raii::QueryPool timestamps{nullptr};
  vk_detail::CommandContext commands;

  Impl(vk_detail::EngineImpl& e, const VolumeConfig& config, const VolumeLayout& layout);
  /// (Re)creates the depth and pyramid buffers when the image size changes and points every
  /// set at them.
  void ensure_depth_buffer(uint32_t width, uint32_t height);
};


}  // namespace forcefield
