// The block classification pass (shaders/cull.comp).
#include "gpu/block_culler.h"

#include <algorithm>
#include <array>
#include <vector>

#include "forcefield/depth_pyramid.h"
#include "shaders/cull.spv.h"
#include "vk/commands.h"

namespace forcefield {
namespace {

using vk_detail::Buffer;
using vk_detail::DescriptorBinding;
using vk_detail::MemoryUse;

// The host-side constants (block_class.h, depth_pyramid.h: Vulkan-free, used by the CPU twins)
// and the shaders' (shared_types.h) are one set.
static_assert(kBlockEdgeVoxels == gpu::kBlockEdge);
static_assert(kDepthTileBasePx == gpu::kDepthTileBasePx && kDepthTileBaseShift == gpu::kDepthTileBaseShift);
static_assert(kCullTileSpan == gpu::kCullTileSpan);
static_assert(kDepthPyramidMaxLevels == gpu::kDepthPyramidMaxLevels);
static_assert(static_cast<uint32_t>(BlockClass::kSkip) == gpu::kBlockSkip &&
              static_cast<uint32_t>(BlockClass::kFree) == gpu::kBlockFree &&
              static_cast<uint32_t>(BlockClass::kGeneral) == gpu::kBlockGeneral);

// cull.comp's descriptor set: the layout, the pool sizes and each write's type come from here.
constexpr std::array<DescriptorBinding, 4> kCullBindings{{
    {gpu::kCullBindingTiles, vk::DescriptorType::eStorageBuffer},
    {gpu::kCullBindingBlocks, vk::DescriptorType::eStorageBuffer},
    {gpu::kCullBindingLists, vk::DescriptorType::eStorageBuffer},
    {gpu::kCullBindingArgs, vk::DescriptorType::eStorageBuffer},
}};

uint64_t count_blocks(const VolumeConfig& config) {
  return static_cast<uint64_t>(blocks_along(config.dims[0]) * blocks_along(config.dims[1]) *
                               blocks_along(config.dims[2]));
}

uint32_t div_up(uint64_t a, uint64_t b) { return static_cast<uint32_t>((a + b - 1) / b); }

gpu::vec4 row(const Eigen::Matrix4d& T, int r) {
  return gpu::vec4{float(T(r, 0)), float(T(r, 1)), float(T(r, 2)), float(T(r, 3))};
}

}  // namespace

BlockCuller::BlockCuller(vk_detail::EngineImpl& engine, const VolumeConfig& config, uint32_t sets)
    : config_(config),
      block_count_(count_blocks(config)),
      engine_(engine),
      blocks_(engine, std::max<uint64_t>(block_count_, 1) * sizeof(uint32_t), vk::BufferUsageFlagBits::eStorageBuffer,
              MemoryUse::kDeviceLocal),
      pipeline_(engine, cull_spv, kCullBindings, sizeof(gpu::CullPush)) {
  vk_detail::vk_call("allocate cull descriptor set", [&] {
    const auto sizes = vk_detail::descriptor_pool_sizes(kCullBindings, sets);
    pool_ = vk::raii::DescriptorPool(
        engine.device, vk::DescriptorPoolCreateInfo(vk::DescriptorPoolCreateFlagBits::eFreeDescriptorSet, sets, sizes));
    const std::vector<vk::DescriptorSetLayout> layouts(sets, *pipeline_.set_layout());
    sets_ = vk::raii::DescriptorSets(engine.device, vk::DescriptorSetAllocateInfo(*pool_, layouts));
  });
}

void BlockCuller::bind(uint32_t set, const Buffer& tiles, const Buffer& lists, const Buffer& args) {
  const vk::DescriptorBufferInfo tiles_info(*tiles.buffer(), 0, VK_WHOLE_SIZE);
  const vk::DescriptorBufferInfo blocks_info(*blocks_.buffer(), 0, VK_WHOLE_SIZE);
  const vk::DescriptorBufferInfo lists_info(*lists.buffer(), 0, VK_WHOLE_SIZE);
  const vk::DescriptorBufferInfo args_info(*args.buffer(), 0, VK_WHOLE_SIZE);
  auto write = [&](uint32_t binding, const vk::DescriptorBufferInfo& info) {
    return vk::WriteDescriptorSet(*sets_[set], binding, 0, vk_detail::descriptor_type(kCullBindings, binding), {},
                                  info);
  };
  const std::array writes{write(gpu::kCullBindingTiles, tiles_info), write(gpu::kCullBindingBlocks, blocks_info),
                          write(gpu::kCullBindingLists, lists_info), write(gpu::kCullBindingArgs, args_info)};
  engine_.device.updateDescriptorSets(writes, {});
}

gpu::CullPush BlockCuller::push(const Eigen::Matrix4d& T_C_W, const Intrinsics& K, uint32_t pyramid_levels,
                                uint32_t planes_per_slab, uint32_t list_capacity, bool enabled,
                                bool hidden_decay) const {
  gpu::CullPush push{};
  push.T_C_W_row0 = row(T_C_W, 0);
  push.T_C_W_row1 = row(T_C_W, 1);
  push.T_C_W_row2 = row(T_C_W, 2);
  push.intrinsics = {float(K.fx), float(K.fy), float(K.cx), float(K.cy)};
  push.min_corner_voxel = {float(config_.min_corner_m.x()), float(config_.min_corner_m.y()),
                           float(config_.min_corner_m.z()), float(config_.voxel_size_m)};
  push.dims_levels = {static_cast<uint32_t>(config_.dims[0]), static_cast<uint32_t>(config_.dims[1]),
                      static_cast<uint32_t>(config_.dims[2]), pyramid_levels};
  push.image = {static_cast<uint32_t>(K.width), static_cast<uint32_t>(K.height), planes_per_slab, list_capacity};
  push.params = {float(config_.truncation_distance_m), float(kCullMarginM), enabled ? 0.0f : 1.0f,
                 hidden_decay ? 1.0f : 0.0f};
  return push;
}

void BlockCuller::record(const vk::raii::CommandBuffer& cmd, uint32_t set, const gpu::CullPush& push) const {
  cmd.bindPipeline(vk::PipelineBindPoint::eCompute, *pipeline_.pipeline());
  cmd.bindDescriptorSets(vk::PipelineBindPoint::eCompute, *pipeline_.layout(), 0, *sets_[set], {});
  cmd.pushConstants<gpu::CullPush>(*pipeline_.layout(), vk::ShaderStageFlagBits::eCompute, 0, push);
  cmd.dispatch(div_up(block_count_, gpu::kCullLocalSize), 1, 1);
}

}  // namespace forcefield
