// Projective integration of one depth frame (shaders/cull.comp via BlockCuller, then
// shaders/integrate.comp over the work lists).
#include "forcefield/projective_integrator.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <string>

#include "forcefield/depth_pyramid.h"
#include "forcefield/error.h"
#include "forcefield/validation.h"
#include "gpu/block_culler.h"
#include "gpu/tsdf_volume_impl.h"
#include "shaders/integrate.spv.h"
#include "shaders/integrate_compact.spv.h"
#include "shaders/integrate_int64.spv.h"
#include "shared_types.h"
#include "vk/buffer.h"
#include "vk/commands.h"
#include "vk/gpu_timer.h"
#include "vk/pipeline.h"

namespace forcefield {
namespace {

using vk_detail::Buffer;
using vk_detail::DescriptorBinding;
using vk_detail::MemoryUse;

// The merge scheme reaches integrate.comp as a specialisation constant holding the enum's value.
static_assert(static_cast<uint32_t>(MergeScheme::kAverage) == gpu::kMergeAverage &&
                  static_cast<uint32_t>(MergeScheme::kMinimum) == gpu::kMergeMinimum &&
                  static_cast<uint32_t>(MergeScheme::kExp) == gpu::kMergeExp,
              "MergeScheme (volume_config.h) and shared_types.h's kMerge* must agree");

// integrate.comp's descriptor set: the layout, the pool sizes and each write's type come from here.
constexpr std::array<DescriptorBinding, 3> kIntegrateBindings{{
    {gpu::kIntegrateBindingDepth, vk::DescriptorType::eUniformTexelBuffer},
    {gpu::kIntegrateBindingVoxels, vk::DescriptorType::eStorageBuffer},
    {gpu::kIntegrateBindingList, vk::DescriptorType::eStorageBuffer},
}};

/// Work lists: a general and a free one per slab.
uint64_t list_count(const VolumeLayout& layout) {
  return gpu::kListsPerSlab * static_cast<uint64_t>(layout.slab_count);
}

std::span<const uint32_t> integrate_spirv(const VolumeConfig& config, const DeviceInfo& device) {
  if (config.storage == VoxelStorage::kCompact16) return integrate_compact_spv;
  return device.shader_int64 ? std::span<const uint32_t>(integrate_int64_spv)
                             : std::span<const uint32_t>(integrate_spv);
}

/// integrate.comp's specialisation constants (shared_types.h), indexed by constant_id.
std::array<uint32_t, 3> integrate_specialization(const VolumeConfig& config, uint32_t list) {
  std::array<uint32_t, 3> spec{};
  spec[gpu::kIntegrateSpecScheme] = static_cast<uint32_t>(config.merge);
  spec[gpu::kIntegrateSpecAligned] = config.dims[2] % gpu::kIntegrateQuad == 0 ? 1u : 0u;
  spec[gpu::kIntegrateSpecList] = list;
  return spec;
}

/// Work-list entries per list (cull.comp → integrate.comp): every block of the block planes a
/// slab of planes_per_slab x-planes can overlap, rounded up to kBlockListAlignEntries.
uint64_t block_list_capacity(const VolumeConfig& config, int64_t planes_per_slab) {
  uint64_t per_plane = 1;
  for (int a = 1; a < 3; ++a)
    per_plane *= (static_cast<uint64_t>(config.dims[a]) + gpu::kBlockEdge - 1) / gpu::kBlockEdge;
  const uint64_t block_planes = static_cast<uint64_t>(planes_per_slab - 1) / gpu::kBlockEdge + 2;
  const uint64_t entries = per_plane * block_planes;
  return (entries + gpu::kBlockListAlignEntries - 1) / gpu::kBlockListAlignEntries * gpu::kBlockListAlignEntries;
}

}  // namespace

struct ProjectiveIntegrator::Impl {
  vk_detail::EngineImpl& engine;
  std::optional<Buffer> depth;               // host-visible, read by the shader directly
  vk::raii::BufferView depth_view{nullptr};  // R32_SFLOAT texels over `depth` (uniform texel buffer)
  std::optional<Buffer> tiles;               // host-visible min/max depth pyramid, read by cull.comp
  uint32_t pyramid_levels = 0;
  uint64_t list_capacity;  // entries per work list
  Buffer block_lists;      // per slab a general and a free list (shared_types.h), by cull.comp
  Buffer dispatch_args;    // per list: (blocks listed, 1, 1), integrate's indirect dispatch
  BlockCuller culler;
  vk_detail::ComputePipeline pipeline;       // integrate.comp (or its compact16 variant), general lists
  vk_detail::ComputePipeline free_pipeline;  // the same, specialised for the free lists
  vk::raii::DescriptorPool descriptor_pool{nullptr};
  std::vector<vk::raii::DescriptorSet> sets;  // per slab s: 2s general list, 2s + 1 free list
  vk_detail::GpuTimer timer;
  vk_detail::CommandContext commands;

  Impl(vk_detail::EngineImpl& e, const VolumeConfig& config, const VolumeLayout& layout)
      : engine(e),
        list_capacity(block_list_capacity(config, layout.planes_per_slab)),
        block_lists(e, list_capacity * list_count(layout) * sizeof(uint32_t),
                    vk::BufferUsageFlagBits::eStorageBuffer | vk::BufferUsageFlagBits::eTransferDst,
                    MemoryUse::kDeviceLocal),
        dispatch_args(e, list_count(layout) * gpu::kDispatchArgsWords * sizeof(uint32_t),
                      vk::BufferUsageFlagBits::eStorageBuffer | vk::BufferUsageFlagBits::eIndirectBuffer |
                          vk::BufferUsageFlagBits::eTransferDst,
                      MemoryUse::kDeviceLocal),
        culler(e, config),
        pipeline(e, integrate_spirv(config, e.info), kIntegrateBindings, sizeof(gpu::IntegratePush),
                 integrate_specialization(config, gpu::kListGeneral)),
        free_pipeline(e, integrate_spirv(config, e.info), kIntegrateBindings, sizeof(gpu::IntegratePush),
                      integrate_specialization(config, gpu::kListFree)),
        timer(e),
        commands(e) {
    vk_detail::vk_call("allocate integration descriptor sets", [&] {
      const auto set_count = static_cast<uint32_t>(list_count(layout));
      const auto sizes = vk_detail::descriptor_pool_sizes(kIntegrateBindings, set_count);
      descriptor_pool = vk::raii::DescriptorPool(
          e.device,
          vk::DescriptorPoolCreateInfo(vk::DescriptorPoolCreateFlagBits::eFreeDescriptorSet, set_count, sizes));
      std::vector<vk::DescriptorSetLayout> layouts(set_count, *pipeline.set_layout());
      sets = vk::raii::DescriptorSets(e.device, vk::DescriptorSetAllocateInfo(*descriptor_pool, layouts));
    });
  }

  /// (Re)creates the depth and pyramid buffers when the image size changes and points every
  /// set at them and at the volume's slabs.
  void ensure_depth_buffer(const TsdfVolume::Impl& volume, uint32_t width, uint32_t height) {
    const uint64_t bytes = uint64_t{width} * height * sizeof(float);
    const uint64_t tile_bytes = pyramid_tile_count(width, height) * 2 * sizeof(float);
    if (depth && depth->size() == bytes && tiles && tiles->size() == tile_bytes) return;
    // Checked before anything is released: a refused frame leaves the volume and its buffers as
    // they were.
    const uint64_t pixels = uint64_t{width} * height;
    if (pixels > engine.info.limits.max_texel_buffer_elements) {
      throw Error(ErrorCode::kDeviceLimit, "depth image of " + std::to_string(width) + "x" + std::to_string(height) +
                                               " = " + std::to_string(pixels) +
                                               " pixels exceeds the device's maxTexelBufferElements (" +
                                               std::to_string(engine.info.limits.max_texel_buffer_elements) + ")");
    }
    depth_view = nullptr;
    depth.reset();
    tiles.reset();
    depth.emplace(engine, bytes, vk::BufferUsageFlagBits::eUniformTexelBuffer, MemoryUse::kHostVisible);
    depth_view = vk::raii::BufferView(
        engine.device, vk::BufferViewCreateInfo({}, *depth->buffer(), vk::Format::eR32Sfloat, 0, VK_WHOLE_SIZE));
    tiles.emplace(engine, tile_bytes, vk::BufferUsageFlagBits::eStorageBuffer, MemoryUse::kHostVisible);
    pyramid_levels = pyramid_level_count(width, height);
    const uint64_t list_bytes = list_capacity * sizeof(uint32_t);
    auto type = [](uint32_t binding) { return vk_detail::descriptor_type(kIntegrateBindings, binding); };
    for (size_t l = 0; l < sets.size(); ++l) {
      const size_t s = l / gpu::kListsPerSlab;
      const vk::DescriptorBufferInfo slab_info(*volume.slabs[s].buffer(), 0, VK_WHOLE_SIZE);
      const vk::DescriptorBufferInfo list_info(*block_lists.buffer(), l * list_bytes, list_bytes);
      const std::array writes{vk::WriteDescriptorSet(*sets[l], gpu::kIntegrateBindingDepth, 0,
                                                     type(gpu::kIntegrateBindingDepth), {}, {}, *depth_view),
                              vk::WriteDescriptorSet(*sets[l], gpu::kIntegrateBindingVoxels, 0,
                                                     type(gpu::kIntegrateBindingVoxels), {}, slab_info),
                              vk::WriteDescriptorSet(*sets[l], gpu::kIntegrateBindingList, 0,
                                                     type(gpu::kIntegrateBindingList), {}, list_info)};
      engine.device.updateDescriptorSets(writes, {});
    }
    culler.bind(*tiles, block_lists, dispatch_args);
  }
};

ProjectiveIntegrator::ProjectiveIntegrator(Engine& engine, TsdfVolume& volume)
    : engine_(engine),
      volume_(volume),
      impl_(std::make_unique<Impl>(engine.impl(), volume.config(), volume.layout())) {}

ProjectiveIntegrator::~ProjectiveIntegrator() = default;

void ProjectiveIntegrator::integrate(TsdfVolume& volume, const DepthImage& depth, const Intrinsics& K,
                                     const Eigen::Matrix4d& T_W_C, const IntegrationParams& params,
                                     const FrameStamp& stamp) {
  if (&volume != &volume_) {
    throw Error(ErrorCode::kInvalidArgument,
                "ProjectiveIntegrator::integrate: not the volume this integrator was built for");
  }
  validate_frame(depth, K, T_W_C, params);
  Impl& impl = *impl_;
  const VolumeConfig& config = volume.config();
  const VolumeLayout& layout = volume.layout();
  const auto width = static_cast<uint32_t>(K.width), height = static_cast<uint32_t>(K.height);
  impl.ensure_depth_buffer(volume.impl(), width, height);
  // Upload with every invalid depth (NaN, ±inf, ≤ min, > max) mapped to 0, so the shader needs a
  // single comparison and the CPU twins and the GPU agree on what is invalid.
  auto* dst = static_cast<float*>(impl.depth->mapped());
  mask_invalid_depth(depth, params, dst);
  build_depth_pyramid(dst, width, height, static_cast<float*>(impl.tiles->mapped()));

  const Eigen::Matrix4d T_C_W = T_W_C.inverse();
  const gpu::CullPush cull =
      impl.culler.push(T_C_W, K, impl.pyramid_levels, static_cast<uint32_t>(layout.planes_per_slab),
                       static_cast<uint32_t>(impl.list_capacity), block_culling_);
  gpu::IntegratePush push{};
  push.T_C_W_row0 = cull.T_C_W_row0;
  push.T_C_W_row1 = cull.T_C_W_row1;
  push.T_C_W_row2 = cull.T_C_W_row2;
  push.intrinsics = cull.intrinsics;
  push.min_corner_voxel = cull.min_corner_voxel;
  push.params = {float(config.truncation_distance_m), float(config.exp_n), float(config.max_weight),
                 std::exp(-float(config.exp_n))};
  const auto ny = static_cast<uint32_t>(config.dims[1]);
  const auto nz = static_cast<uint32_t>(config.dims[2]);
  const auto& slabs = volume.impl().slabs;

  impl.commands.run([&](const vk::raii::CommandBuffer& cmd) {
    // Previous integration / clear / readback of the volume → this pass's reads and writes.
    vk_detail::memory_barrier(
        cmd, vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eTransfer,
        vk::AccessFlagBits::eShaderWrite | vk::AccessFlagBits::eTransferWrite | vk::AccessFlagBits::eTransferRead,
        vk::PipelineStageFlagBits::eComputeShader, vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite);
    impl.timer.begin(cmd);
    // Pass 1: classify the 8³ blocks (cull.comp); it appends the blocks to integrate to each
    // slab's work list and counts them in the slab's dispatch arguments, which start at (0, 1, 1).
    std::vector<uint32_t> args(static_cast<size_t>(list_count(layout)) * gpu::kDispatchArgsWords, 1u);
    for (size_t a = 0; a < args.size(); a += gpu::kDispatchArgsWords) args[a] = 0u;
    cmd.updateBuffer<uint32_t>(*impl.dispatch_args.buffer(), 0, args);
    cmd.fillBuffer(*impl.block_lists.buffer(), 0, VK_WHOLE_SIZE, gpu::kBlockEntryNone);
    // Argument reset → the shader's atomics.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite,
                              vk::PipelineStageFlagBits::eComputeShader,
                              vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite);
    impl.culler.record(cmd, cull);
    // Work lists and counts written → read by the integration below and its indirect dispatch.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader, vk::AccessFlagBits::eShaderWrite,
                              vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eDrawIndirect,
                              vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eIndirectCommandRead);
    // Pass 2: integrate, one dispatch per work list: the general lists, then the free lists.
    const bool persistent = dispatch_ == Dispatch::kPersistent ||
                            (dispatch_ == Dispatch::kAuto && engine_.device().type == DeviceType::kCpu);
    for (const uint32_t kind : {gpu::kListGeneral, gpu::kListFree}) {
      const auto& pipeline = kind == gpu::kListGeneral ? impl.pipeline : impl.free_pipeline;
      cmd.bindPipeline(vk::PipelineBindPoint::eCompute, *pipeline.pipeline());
      for (size_t s = 0; s < slabs.size(); ++s) {
        const int64_t first_i = static_cast<int64_t>(s) * layout.planes_per_slab;
        const int64_t planes = std::min(layout.planes_per_slab, config.dims[0] - first_i);
        const size_t list = gpu::kListsPerSlab * s + kind;
        push.dims_first_i = {static_cast<uint32_t>(config.dims[0]), ny, nz, static_cast<uint32_t>(first_i)};
        push.image_planes_merge = {width, height, static_cast<uint32_t>(planes), 0u};
        cmd.bindDescriptorSets(vk::PipelineBindPoint::eCompute, *pipeline.layout(), 0, *impl.sets[list], {});
        cmd.pushConstants<gpu::IntegratePush>(*pipeline.layout(), vk::ShaderStageFlagBits::eCompute, 0, push);
        // A GPU: one workgroup per listed block. A CPU device: a few workgroups that loop over
        // the list, as starting a workgroup costs there (integrate.comp).
        if (persistent) {
          cmd.dispatch(gpu::kIntegrateCpuGroups, 1, 1);
        } else {
          cmd.dispatchIndirect(*impl.dispatch_args.buffer(), list * gpu::kDispatchArgsWords * sizeof(uint32_t));
        }
      }
    }
    impl.timer.end(cmd);
    // Block classes → host reads (last_block_classes) of the mapped buffer on unified devices.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader, vk::AccessFlagBits::eShaderWrite,
                              vk::PipelineStageFlagBits::eHost, vk::AccessFlagBits::eHostRead);
  });
  if (const std::optional<double> gpu_s = impl.timer.elapsed_s()) last_gpu_ms_ = *gpu_s * 1e3;
  volume.publish_frame(stamp);
}

std::vector<BlockClass> ProjectiveIntegrator::last_block_classes() const {
  const uint32_t* classes = impl_->culler.mapped_classes();
  if (classes == nullptr || volume_.frames_integrated() == 0) return {};
  std::vector<BlockClass> out(static_cast<size_t>(impl_->culler.block_count()));
  for (size_t b = 0; b < out.size(); ++b) out[b] = static_cast<BlockClass>(classes[b]);
  return out;
}

ProjectiveIntegrator::BlockStats ProjectiveIntegrator::last_block_stats() const {
  BlockStats stats;
  const std::vector<BlockClass> classes = last_block_classes();
  if (classes.empty()) return stats;
  stats.available = true;
  for (const BlockClass c : classes) {
    switch (c) {
      case BlockClass::kSkip: ++stats.skipped; break;
      case BlockClass::kFree: ++stats.free_space; break;
      default: ++stats.general; break;
    }
  }
  return stats;
}

}  // namespace forcefield
