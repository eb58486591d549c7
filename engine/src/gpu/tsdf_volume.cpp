// The volume's GPU resources and the integration pass (shaders/integrate.comp).
#include "forcefield/tsdf_volume.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <optional>
#include <sstream>

#include "forcefield/cpu_integrator.h"
#include "forcefield/error.h"
#include "shared_types.h"
#include "gpu/tsdf_volume_impl.h"
#include "forcefield/voxel_codec.h"
#include "shaders/cull.spv.h"
#include "shaders/integrate.spv.h"
#include "shaders/integrate_compact.spv.h"
#include "shaders/integrate_int64.spv.h"

namespace forcefield {
namespace {

using vk_detail::Buffer;
using vk_detail::MemoryUse;

// Safety margin of the block classes (cull.comp) on camera depths, far above float rounding of
// metre-scale coordinates (~1e-7 m): a block is culled only when it is clear by this much.
constexpr double kCullMarginM = 1e-4;

uint64_t bytes_per_voxel(VoxelStorage storage) {
  return storage == VoxelStorage::kCompact16 ? sizeof(uint32_t) : 2 * sizeof(float);
}

/// Work lists: a general and a free one per slab.
uint64_t list_count(const VolumeLayout& layout) {
  return gpu::kListsPerSlab * static_cast<uint64_t>(layout.slab_count);
}

std::span<const uint32_t> integrate_spirv(const VolumeConfig& config, const DeviceInfo& device) {
  if (config.storage == VoxelStorage::kCompact16) return integrate_compact_spv;
  return device.shader_int64 ? std::span<const uint32_t>(integrate_int64_spv) : std::span<const uint32_t>(integrate_spv);
}

/// integrate.comp's specialisation constants (shared_types.h), indexed by constant_id.
std::array<uint32_t, 3> integrate_specialization(const VolumeConfig& config, uint32_t list) {
  std::array<uint32_t, 3> spec{};
  spec[gpu::kIntegrateSpecScheme] = static_cast<uint32_t>(config.merge);
  spec[gpu::kIntegrateSpecAligned] = config.dims[2] % gpu::kIntegrateQuad == 0 ? 1u : 0u;
  spec[gpu::kIntegrateSpecList] = list;
  return spec;
}

constexpr std::array kIntegrateBindingTypes{vk::DescriptorType::eUniformTexelBuffer, vk::DescriptorType::eStorageBuffer,
                                            vk::DescriptorType::eStorageBuffer};

/// Work-list entries per list (cull.comp → integrate.comp): every block of the block planes a
/// slab of planes_per_slab x-planes can overlap, rounded up to kBlockListAlignEntries.
uint64_t block_list_capacity(const VolumeConfig& config, int64_t planes_per_slab) {
  uint64_t per_plane = 1;
  for (int a = 1; a < 3; ++a) per_plane *= (static_cast<uint64_t>(config.dims[a]) + gpu::kBlockEdge - 1) / gpu::kBlockEdge;
  const uint64_t block_planes = static_cast<uint64_t>(planes_per_slab - 1) / gpu::kBlockEdge + 2;
  const uint64_t entries = per_plane * block_planes;
  return (entries + gpu::kBlockListAlignEntries - 1) / gpu::kBlockListAlignEntries * gpu::kBlockListAlignEntries;
}

uint64_t block_count(const VolumeConfig& config) {
  uint64_t n = 1;
  for (int a = 0; a < 3; ++a) n *= (static_cast<uint64_t>(config.dims[a]) + gpu::kBlockEdge - 1) / gpu::kBlockEdge;
  return n;
}

/// Tiles of pyramid level l: ceil(W / (8·2^l)) × ceil(H / (8·2^l)); levels until one tile
/// covers the image (cull.comp walks the same sequence).
std::array<uint32_t, 2> level_tiles(uint32_t width, uint32_t height, uint32_t level) {
  const uint32_t px = gpu::kDepthTileBasePx << level;
  return {(width + px - 1) / px, (height + px - 1) / px};
}
uint32_t pyramid_level_count(uint32_t width, uint32_t height) {
  uint32_t levels = 1;
  while (levels < gpu::kDepthPyramidMaxLevels && (gpu::kDepthTileBasePx << (levels - 1)) < std::max(width, height)) {
    ++levels;
  }
  return levels;
}
uint64_t pyramid_tile_count(uint32_t width, uint32_t height) {
  uint64_t n = 0;
  for (uint32_t l = 0; l < pyramid_level_count(width, height); ++l) {
    const auto t = level_tiles(width, height, l);
    n += uint64_t{t[0]} * t[1];
  }
  return n;
}

/// (max depth, min depth with invalid pixels as 0) per tile, level 0 from the pixels (invalid
/// already 0), each further level from its 2 × 2 children.
void build_depth_pyramid(const float* depth_m, uint32_t width, uint32_t height, float* tiles) {
  auto t0 = level_tiles(width, height, 0);
  for (uint32_t ty = 0; ty < t0[1]; ++ty) {
    for (uint32_t tx = 0; tx < t0[0]; ++tx) {
      float d_max = 0.0f, d_min = 3.0e38f;
      const uint32_t y1 = std::min(height, (ty + 1) * gpu::kDepthTileBasePx);
      const uint32_t x1 = std::min(width, (tx + 1) * gpu::kDepthTileBasePx);
      for (uint32_t y = ty * gpu::kDepthTileBasePx; y < y1; ++y) {
        const float* row = depth_m + static_cast<size_t>(y) * width;
        for (uint32_t x = tx * gpu::kDepthTileBasePx; x < x1; ++x) {
          d_max = std::max(d_max, row[x]);
          d_min = std::min(d_min, row[x]);
        }
      }
      float* t = tiles + 2 * (static_cast<size_t>(ty) * t0[0] + tx);
      t[0] = d_max;
      t[1] = d_min;
    }
  }
  const uint32_t levels = pyramid_level_count(width, height);
  size_t child_offset = 0;
  for (uint32_t l = 1; l < levels; ++l) {
    const auto tc = level_tiles(width, height, l - 1);
    const auto tp = level_tiles(width, height, l);
    const size_t offset = child_offset + size_t{tc[0]} * tc[1];
    for (uint32_t ty = 0; ty < tp[1]; ++ty) {
      for (uint32_t tx = 0; tx < tp[0]; ++tx) {
        float d_max = 0.0f, d_min = 3.0e38f;
        for (uint32_t cy = 2 * ty; cy < std::min(tc[1], 2 * ty + 2); ++cy) {
          for (uint32_t cx = 2 * tx; cx < std::min(tc[0], 2 * tx + 2); ++cx) {
            const float* c = tiles + 2 * (child_offset + size_t{cy} * tc[0] + cx);
            d_max = std::max(d_max, c[0]);
            d_min = std::min(d_min, c[1]);
          }
        }
        float* t = tiles + 2 * (offset + size_t{ty} * tp[0] + tx);
        t[0] = d_max;
        t[1] = d_min;
      }
    }
    child_offset = offset;
  }
}
constexpr uint64_t kReadbackChunkBytes = 64ull << 20;   // staging buffer for readback: 64 MiB
constexpr uint64_t kMaxPlanesPerSlab = 4096;

std::string mib(uint64_t bytes) {
  std::ostringstream os;
  os.precision(1);
  os << std::fixed << static_cast<double>(bytes) / (1024.0 * 1024.0) << " MiB";
  return os.str();
}

uint32_t div_up(uint64_t a, uint64_t b) { return static_cast<uint32_t>((a + b - 1) / b); }

}  // namespace

VolumeLayout plan_volume_layout(const VolumeConfig& config, const DeviceLimits& limits) {
  validate(config);
  for (int a = 0; a < 3; ++a) {
    // cull.comp's work-list entries hold each block coordinate in 10 bits (shared_types.h).
    if ((config.dims[a] + gpu::kBlockEdge - 1) / gpu::kBlockEdge > gpu::kMaxBlocksPerAxis) {
      throw Error(ErrorCode::kDeviceLimit, "volume axis " + std::to_string(a) + " has " + std::to_string(config.dims[a]) +
                                               " voxels; the GPU engine supports at most " +
                                               std::to_string(gpu::kMaxBlocksPerAxis * gpu::kBlockEdge));
    }
  }
  VolumeLayout layout;
  const uint64_t voxel_bytes = bytes_per_voxel(config.storage);
  layout.bytes_per_voxel = voxel_bytes;
  const uint64_t nx = static_cast<uint64_t>(config.dims[0]);
  const uint64_t ny = static_cast<uint64_t>(config.dims[1]);
  const uint64_t nz = static_cast<uint64_t>(config.dims[2]);
  layout.plane_bytes = ny * nz * voxel_bytes;
  layout.total_bytes = nx * layout.plane_bytes;
  // Indices in the shader are 32-bit and each dim goes into a uint push constant.
  for (int a = 0; a < 3; ++a) {
    if (config.dims[a] > (int64_t{1} << 20)) {
      throw Error(ErrorCode::kDeviceLimit, "volume dim " + std::to_string(config.dims[a]) + " exceeds 2^20 voxels");
    }
  }
  const uint64_t slab_limit =
      std::min({limits.max_storage_buffer_range, limits.max_memory_allocation_size, limits.max_buffer_size});
  if (layout.plane_bytes > slab_limit) {
    throw Error(ErrorCode::kDeviceLimit,
                "one x-plane of " + std::to_string(ny) + "x" + std::to_string(nz) + " voxels needs " +
                    mib(layout.plane_bytes) + " but one storage-buffer binding/allocation may cover at most " +
                    mib(slab_limit) + " (maxStorageBufferRange " + mib(limits.max_storage_buffer_range) +
                    ", maxMemoryAllocationSize " + mib(limits.max_memory_allocation_size) + ")");
  }
  // At most kMaxPlanesPerSlab planes: integrate.comp walks a slab's planes in one loop, and
  // llvmpipe silently stops loops after a fixed iteration count (see force.comp).
  layout.planes_per_slab =
      static_cast<int64_t>(std::min<uint64_t>({slab_limit / layout.plane_bytes, nx, kMaxPlanesPerSlab}));
  layout.slab_count = (config.dims[0] + layout.planes_per_slab - 1) / layout.planes_per_slab;
  layout.slab_bytes = static_cast<uint64_t>(layout.planes_per_slab) * layout.plane_bytes;
  if (layout.slab_count > kMaxVolumeSlabs) {
    throw Error(ErrorCode::kDeviceLimit,
                "volume of " + mib(layout.total_bytes) + " needs " + std::to_string(layout.slab_count) +
                    " slabs of at most " + mib(slab_limit) + " (maxStorageBufferRange), more than the " +
                    std::to_string(kMaxVolumeSlabs) + " a pass can bind");
  }
  if (limits.device_local_heap_bytes > 0 && layout.total_bytes > limits.device_local_heap_bytes) {
    throw Error(ErrorCode::kDeviceLimit, "volume needs " + mib(layout.total_bytes) +
                                             " but the largest device-local memory heap has " +
                                             mib(limits.device_local_heap_bytes));
  }
  return layout;
}

TsdfVolume::Impl::Impl(vk_detail::EngineImpl& e, const VolumeConfig& config, const VolumeLayout& layout)
      : engine(e),
        blocks(e, std::max<uint64_t>(block_count(config), 1) * sizeof(uint32_t), vk::BufferUsageFlagBits::eStorageBuffer,
               MemoryUse::kDeviceLocal),
        list_capacity(block_list_capacity(config, layout.planes_per_slab)),
        block_lists(e, list_capacity * list_count(layout) * sizeof(uint32_t),
                    vk::BufferUsageFlagBits::eStorageBuffer | vk::BufferUsageFlagBits::eTransferDst,
                    MemoryUse::kDeviceLocal),
        dispatch_args(e, list_count(layout) * gpu::kDispatchArgsWords * sizeof(uint32_t),
                      vk::BufferUsageFlagBits::eStorageBuffer | vk::BufferUsageFlagBits::eIndirectBuffer |
                          vk::BufferUsageFlagBits::eTransferDst,
                      MemoryUse::kDeviceLocal),
        pipeline(e, integrate_spirv(config, e.info), std::array<uint32_t, 3>{1, 1, 1}, sizeof(gpu::IntegratePush),
                 kIntegrateBindingTypes, integrate_specialization(config, gpu::kListGeneral)),
        free_pipeline(e, integrate_spirv(config, e.info), std::array<uint32_t, 3>{1, 1, 1}, sizeof(gpu::IntegratePush),
                      kIntegrateBindingTypes, integrate_specialization(config, gpu::kListFree)),
        cull_pipeline(e, cull_spv, std::array<uint32_t, 4>{1, 1, 1, 1}, sizeof(gpu::CullPush)),
        commands(e) {
    const int64_t nx = config.dims[0];
    vk_detail::vk_call("allocate volume", [&] {
      for (int64_t s = 0; s < layout.slab_count; ++s) {
        const int64_t planes = std::min(layout.planes_per_slab, nx - s * layout.planes_per_slab);
        slabs.emplace_back(e, static_cast<uint64_t>(planes) * layout.plane_bytes,
                           vk::BufferUsageFlagBits::eStorageBuffer | vk::BufferUsageFlagBits::eTransferSrc |
                               vk::BufferUsageFlagBits::eTransferDst,
                           MemoryUse::kDeviceLocal);
      }
      const auto set_count = static_cast<uint32_t>(gpu::kListsPerSlab * slabs.size() + 1);
      const std::array sizes{vk::DescriptorPoolSize(vk::DescriptorType::eStorageBuffer, 4 * set_count),
                             vk::DescriptorPoolSize(vk::DescriptorType::eUniformTexelBuffer, set_count)};
      descriptor_pool = vk::raii::DescriptorPool(
          e.device, vk::DescriptorPoolCreateInfo(vk::DescriptorPoolCreateFlagBits::eFreeDescriptorSet, set_count, sizes));
      std::vector<vk::DescriptorSetLayout> layouts(gpu::kListsPerSlab * slabs.size(), *pipeline.set_layout());
      sets = vk::raii::DescriptorSets(e.device, vk::DescriptorSetAllocateInfo(*descriptor_pool, layouts));
      const vk::DescriptorSetLayout cull_layout = *cull_pipeline.set_layout();
      cull_set = std::move(vk::raii::DescriptorSets(e.device, vk::DescriptorSetAllocateInfo(*descriptor_pool, cull_layout))[0]);
      if (e.info.limits.timestamps) {
        timestamps = vk::raii::QueryPool(e.device, vk::QueryPoolCreateInfo({}, vk::QueryType::eTimestamp, 2));
      }
    });
  }

void TsdfVolume::Impl::ensure_depth_buffer(uint32_t width, uint32_t height) {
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
    depth_view = vk::raii::BufferView(engine.device,
                                      vk::BufferViewCreateInfo({}, *depth->buffer(), vk::Format::eR32Sfloat, 0, VK_WHOLE_SIZE));
    tiles.emplace(engine, tile_bytes, vk::BufferUsageFlagBits::eStorageBuffer, MemoryUse::kHostVisible);
    pyramid_levels = pyramid_level_count(width, height);
    const vk::DescriptorBufferInfo tiles_info(*tiles->buffer(), 0, VK_WHOLE_SIZE);
    const vk::DescriptorBufferInfo blocks_info(*blocks.buffer(), 0, VK_WHOLE_SIZE);
    const vk::DescriptorBufferInfo lists_info(*block_lists.buffer(), 0, VK_WHOLE_SIZE);
    const vk::DescriptorBufferInfo args_info(*dispatch_args.buffer(), 0, VK_WHOLE_SIZE);
    const uint64_t list_bytes = list_capacity * sizeof(uint32_t);
    for (size_t l = 0; l < sets.size(); ++l) {
      const size_t s = l / gpu::kListsPerSlab;
      const vk::DescriptorBufferInfo slab_info(*slabs[s].buffer(), 0, VK_WHOLE_SIZE);
      const vk::DescriptorBufferInfo list_info(*block_lists.buffer(), l * list_bytes, list_bytes);
      const std::array writes{
          vk::WriteDescriptorSet(*sets[l], gpu::kIntegrateBindingDepth, 0, vk::DescriptorType::eUniformTexelBuffer, {}, {},
                                 *depth_view),
          vk::WriteDescriptorSet(*sets[l], gpu::kIntegrateBindingVoxels, 0, vk::DescriptorType::eStorageBuffer, {}, slab_info),
          vk::WriteDescriptorSet(*sets[l], gpu::kIntegrateBindingList, 0, vk::DescriptorType::eStorageBuffer, {}, list_info)};
      engine.device.updateDescriptorSets(writes, {});
    }
    const std::array cull_writes{
        vk::WriteDescriptorSet(*cull_set, gpu::kCullBindingTiles, 0, vk::DescriptorType::eStorageBuffer, {}, tiles_info),
        vk::WriteDescriptorSet(*cull_set, gpu::kCullBindingBlocks, 0, vk::DescriptorType::eStorageBuffer, {}, blocks_info),
        vk::WriteDescriptorSet(*cull_set, gpu::kCullBindingLists, 0, vk::DescriptorType::eStorageBuffer, {}, lists_info),
        vk::WriteDescriptorSet(*cull_set, gpu::kCullBindingArgs, 0, vk::DescriptorType::eStorageBuffer, {}, args_info)};
    engine.device.updateDescriptorSets(cull_writes, {});
  }

TsdfVolume::TsdfVolume(Engine& engine, const VolumeConfig& config)
    : engine_(engine), config_(config), layout_(plan_volume_layout(config, engine.device().limits)) {
  impl_ = std::make_unique<Impl>(engine.impl(), config_, layout_);
  reset();
}

TsdfVolume::~TsdfVolume() = default;

void TsdfVolume::reset() {
  impl_->commands.run([&](const vk::raii::CommandBuffer& cmd) {
    // Earlier shader reads/writes and transfers of the volume → the fill below.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eTransfer,
                              vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite |
                                  vk::AccessFlagBits::eTransferRead | vk::AccessFlagBits::eTransferWrite,
                              vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite);
    // All-zero bits = (tsdf 0.0, weight 0.0): weight 0 marks unobserved; tsdf is ignored there.
    for (const auto& slab : impl_->slabs) cmd.fillBuffer(*slab.buffer(), 0, VK_WHOLE_SIZE, 0u);
  });
  frames_ = 0;
}

void TsdfVolume::integrate(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                           const IntegrationParams& params) {
  validate_frame(depth, K, T_W_C, params);
  Impl& impl = *impl_;
  const uint64_t pixels = depth.depth_m.size();
  const auto width = static_cast<uint32_t>(K.width), height = static_cast<uint32_t>(K.height);
  impl.ensure_depth_buffer(width, height);
  // Upload, mapping every invalid depth (NaN, ±inf, ≤ min, > max) to 0 so the shader needs a
  // single comparison and the CPU reference and the GPU agree on what is invalid.
  auto* dst = static_cast<float*>(impl.depth->mapped());
  const float min_d = static_cast<float>(params.min_depth_m);
  const float max_d = static_cast<float>(std::min(params.max_depth_m, 3.0e38));
  for (uint64_t p = 0; p < pixels; ++p) {
    const float d = depth.depth_m[p];
    const bool valid = std::isfinite(d) && d > min_d && d <= max_d;
    dst[p] = valid ? d : 0.0f;
  }
  build_depth_pyramid(dst, width, height, static_cast<float*>(impl.tiles->mapped()));

  const Eigen::Matrix4d T_C_W = T_W_C.inverse();
  gpu::IntegratePush push{};
  auto row = [&](int r) {
    return gpu::vec4{float(T_C_W(r, 0)), float(T_C_W(r, 1)), float(T_C_W(r, 2)), float(T_C_W(r, 3))};
  };
  push.T_C_W_row0 = row(0);
  push.T_C_W_row1 = row(1);
  push.T_C_W_row2 = row(2);
  push.intrinsics = {float(K.fx), float(K.fy), float(K.cx), float(K.cy)};
  push.min_corner_voxel = {float(config_.min_corner_m.x()), float(config_.min_corner_m.y()),
                           float(config_.min_corner_m.z()), float(config_.voxel_size_m)};
  push.params = {float(config_.truncation_distance_m), float(config_.exp_n), float(config_.max_weight),
                 std::exp(-float(config_.exp_n))};
  gpu::CullPush cull{};
  cull.T_C_W_row0 = push.T_C_W_row0;
  cull.T_C_W_row1 = push.T_C_W_row1;
  cull.T_C_W_row2 = push.T_C_W_row2;
  cull.intrinsics = push.intrinsics;
  cull.min_corner_voxel = push.min_corner_voxel;
  cull.dims_levels = {static_cast<uint32_t>(config_.dims[0]), static_cast<uint32_t>(config_.dims[1]),
                      static_cast<uint32_t>(config_.dims[2]), impl.pyramid_levels};
  cull.image = {width, height, static_cast<uint32_t>(layout_.planes_per_slab), static_cast<uint32_t>(impl.list_capacity)};
  cull.params = {float(config_.truncation_distance_m), float(kCullMarginM), block_culling_ ? 0.0f : 1.0f, 0.0f};
  const auto ny = static_cast<uint32_t>(config_.dims[1]);
  const auto nz = static_cast<uint32_t>(config_.dims[2]);

  impl.commands.run([&](const vk::raii::CommandBuffer& cmd) {
    // Previous integration / clear / readback of the volume → this pass's reads and writes.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eTransfer,
                              vk::AccessFlagBits::eShaderWrite | vk::AccessFlagBits::eTransferWrite |
                                  vk::AccessFlagBits::eTransferRead,
                              vk::PipelineStageFlagBits::eComputeShader,
                              vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite);
    if (*impl.timestamps) {
      cmd.resetQueryPool(*impl.timestamps, 0, 2);
      cmd.writeTimestamp(vk::PipelineStageFlagBits::eTopOfPipe, *impl.timestamps, 0);
    }
    // Pass 1: classify the 8³ blocks (cull.comp); it appends the blocks to integrate to each
    // slab's work list and counts them in the slab's dispatch arguments, which start at (0, 1, 1).
    std::vector<uint32_t> args(static_cast<size_t>(list_count(layout_)) * gpu::kDispatchArgsWords, 1u);
    for (size_t a = 0; a < args.size(); a += gpu::kDispatchArgsWords) args[a] = 0u;
    cmd.updateBuffer<uint32_t>(*impl.dispatch_args.buffer(), 0, args);
    cmd.fillBuffer(*impl.block_lists.buffer(), 0, VK_WHOLE_SIZE, gpu::kBlockEntryNone);
    // Argument reset → the shader's atomics.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite,
                              vk::PipelineStageFlagBits::eComputeShader,
                              vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite);
    cmd.bindPipeline(vk::PipelineBindPoint::eCompute, *impl.cull_pipeline.pipeline());
    cmd.bindDescriptorSets(vk::PipelineBindPoint::eCompute, *impl.cull_pipeline.layout(), 0, *impl.cull_set, {});
    cmd.pushConstants<gpu::CullPush>(*impl.cull_pipeline.layout(), vk::ShaderStageFlagBits::eCompute, 0, cull);
    cmd.dispatch(div_up(block_count(config_), gpu::kCullLocalSize), 1, 1);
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
      for (size_t s = 0; s < impl.slabs.size(); ++s) {
        const int64_t first_i = static_cast<int64_t>(s) * layout_.planes_per_slab;
        const int64_t planes = std::min(layout_.planes_per_slab, config_.dims[0] - first_i);
        const size_t list = gpu::kListsPerSlab * s + kind;
        push.dims_first_i = {static_cast<uint32_t>(config_.dims[0]), ny, nz, static_cast<uint32_t>(first_i)};
        push.image_planes_merge = {static_cast<uint32_t>(K.width), static_cast<uint32_t>(K.height),
                                   static_cast<uint32_t>(planes), 0u};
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
    if (*impl.timestamps) cmd.writeTimestamp(vk::PipelineStageFlagBits::eBottomOfPipe, *impl.timestamps, 1);
    // Block classes → host reads (last_block_stats) of the mapped buffer on unified devices.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader, vk::AccessFlagBits::eShaderWrite,
                              vk::PipelineStageFlagBits::eHost, vk::AccessFlagBits::eHostRead);
  });
  if (*impl.timestamps) {
    const auto [result, ticks] = impl.timestamps.getResults<uint64_t>(0, 2, 2 * sizeof(uint64_t), sizeof(uint64_t),
                                                                      vk::QueryResultFlagBits::e64);
    if (result == vk::Result::eSuccess && ticks[1] >= ticks[0]) {
      last_gpu_ms_ = static_cast<double>(ticks[1] - ticks[0]) * engine_.device().limits.timestamp_period_ns * 1e-6;
    }
  }
  ++frames_;
}

VolumeData TsdfVolume::read(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims) const {
  validate_box(config_, origin, dims);
  Impl& impl = *impl_;
  VolumeData out = VolumeData::box(origin, dims);
  const uint64_t voxel_bytes = layout_.bytes_per_voxel;
  const uint64_t row_bytes = static_cast<uint64_t>(dims[2]) * voxel_bytes;  // contiguous along k
  const uint64_t box_plane_bytes = row_bytes * static_cast<uint64_t>(dims[1]);
  const uint64_t chunk_bytes = std::max(kReadbackChunkBytes, box_plane_bytes);
  Buffer staging(impl.engine, std::min<uint64_t>(chunk_bytes, box_plane_bytes * static_cast<uint64_t>(dims[0])),
                 vk::BufferUsageFlagBits::eTransferDst, MemoryUse::kHostVisible);
  const int64_t planes_per_chunk = static_cast<int64_t>(staging.size() / box_plane_bytes);
  const float mu = static_cast<float>(config_.truncation_distance_m);

  for (int64_t i0 = 0; i0 < dims[0]; i0 += planes_per_chunk) {
    const int64_t planes = std::min(planes_per_chunk, dims[0] - i0);
    impl.commands.run([&](const vk::raii::CommandBuffer& cmd) {
      // Shader writes of integration / fill → transfer reads of this copy.
      vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eTransfer,
                                vk::AccessFlagBits::eShaderWrite | vk::AccessFlagBits::eTransferWrite,
                                vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferRead);
      uint64_t dst_offset = 0;
      for (int64_t p = 0; p < planes; ++p) {
        const int64_t i = origin[0] + i0 + p;
        const auto slab = static_cast<size_t>(i / layout_.planes_per_slab);
        const int64_t local_i = i - static_cast<int64_t>(slab) * layout_.planes_per_slab;
        std::vector<vk::BufferCopy> regions;
        const bool whole_rows = dims[2] == config_.dims[2];
        if (whole_rows) {  // the box's part of this plane is one contiguous run
          const int64_t first = (local_i * config_.dims[1] + origin[1]) * config_.dims[2];
          regions.emplace_back(static_cast<uint64_t>(first) * voxel_bytes, dst_offset, box_plane_bytes);
        } else {
          for (int64_t j = 0; j < dims[1]; ++j) {
            const int64_t first = (local_i * config_.dims[1] + origin[1] + j) * config_.dims[2] + origin[2];
            regions.emplace_back(static_cast<uint64_t>(first) * voxel_bytes,
                                 dst_offset + static_cast<uint64_t>(j) * row_bytes, row_bytes);
          }
        }
        cmd.copyBuffer(*impl.slabs[slab].buffer(), *staging.buffer(), regions);
        dst_offset += box_plane_bytes;
      }
      // Transfer writes → host reads of the mapped staging memory.
      vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite,
                                vk::PipelineStageFlagBits::eHost, vk::AccessFlagBits::eHostRead);
    });
    const size_t first_voxel = static_cast<size_t>(i0 * dims[1] * dims[2]);
    const size_t voxels = static_cast<size_t>(planes * dims[1] * dims[2]);
    if (config_.storage == VoxelStorage::kCompact16) {
      const auto* src = static_cast<const uint32_t*>(staging.mapped());
      for (size_t v = 0; v < voxels; ++v) {
        codec::decode_voxel16(src[v], mu, out.tsdf_m[first_voxel + v], out.weight[first_voxel + v]);
      }
    } else {
      const auto* src = static_cast<const float*>(staging.mapped());
      for (size_t v = 0; v < voxels; ++v) {
        const float weight = src[2 * v + 1];
        out.tsdf_m[first_voxel + v] = weight > 0.0f ? src[2 * v] : mu;
        out.weight[first_voxel + v] = weight;
      }
    }
  }
  return out;
}

void TsdfVolume::write(const VolumeData& data) {
  validate_box(config_, data.origin, data.dims);
  const size_t count = static_cast<size_t>(data.dims[0] * data.dims[1] * data.dims[2]);
  if (data.tsdf_m.size() != count || data.weight.size() != count) {
    throw Error(ErrorCode::kInvalidArgument, "VolumeData holds " + std::to_string(data.tsdf_m.size()) + " tsdf and " +
                                                 std::to_string(data.weight.size()) + " weight values for a box of " +
                                                 std::to_string(count) + " voxels");
  }
  const double mu_limit = config_.truncation_distance_m * (1.0 + 1e-6);
  for (size_t v = 0; v < count; ++v) {
    const float w = data.weight[v], t = data.tsdf_m[v];
    if (!std::isfinite(w) || w < 0 || (w > 0 && !(std::isfinite(t) && std::abs(double(t)) <= mu_limit))) {
      throw Error(ErrorCode::kInvalidArgument, "VolumeData voxel " + std::to_string(v) +
                                                   ": weight must be finite and >= 0 and an observed tsdf within ±μ");
    }
  }
  Impl& impl = *impl_;
  const uint64_t voxel_bytes = layout_.bytes_per_voxel;
  const uint64_t row_bytes = static_cast<uint64_t>(data.dims[2]) * voxel_bytes;
  const uint64_t box_plane_bytes = row_bytes * static_cast<uint64_t>(data.dims[1]);
  Buffer staging(impl.engine, std::min<uint64_t>(std::max(kReadbackChunkBytes, box_plane_bytes),
                                                 box_plane_bytes * static_cast<uint64_t>(data.dims[0])),
                 vk::BufferUsageFlagBits::eTransferSrc, MemoryUse::kHostVisible);
  const int64_t planes_per_chunk = static_cast<int64_t>(staging.size() / box_plane_bytes);
  for (int64_t i0 = 0; i0 < data.dims[0]; i0 += planes_per_chunk) {
    const int64_t planes = std::min(planes_per_chunk, data.dims[0] - i0);
    const size_t first_voxel = static_cast<size_t>(i0 * data.dims[1] * data.dims[2]);
    const size_t voxels = static_cast<size_t>(planes * data.dims[1] * data.dims[2]);
    if (config_.storage == VoxelStorage::kCompact16) {
      auto* dst = static_cast<uint32_t*>(staging.mapped());
      const float mu = static_cast<float>(config_.truncation_distance_m);
      for (size_t v = 0; v < voxels; ++v) {
        dst[v] = codec::encode_voxel16(data.tsdf_m[first_voxel + v], data.weight[first_voxel + v], mu);
      }
    } else {
      auto* dst = static_cast<float*>(staging.mapped());
      for (size_t v = 0; v < voxels; ++v) {
        dst[2 * v] = data.weight[first_voxel + v] > 0 ? data.tsdf_m[first_voxel + v] : 0.0f;
        dst[2 * v + 1] = data.weight[first_voxel + v];
      }
    }
    impl.commands.run([&](const vk::raii::CommandBuffer& cmd) {
      // Earlier shader reads/writes and transfers of the volume → the copy's writes.
      vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eTransfer,
                                vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite |
                                    vk::AccessFlagBits::eTransferRead | vk::AccessFlagBits::eTransferWrite,
                                vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite);
      uint64_t src_offset = 0;
      for (int64_t p = 0; p < planes; ++p) {
        const int64_t i = data.origin[0] + i0 + p;
        const auto slab = static_cast<size_t>(i / layout_.planes_per_slab);
        const int64_t local_i = i - static_cast<int64_t>(slab) * layout_.planes_per_slab;
        std::vector<vk::BufferCopy> regions;
        for (int64_t j = 0; j < data.dims[1]; ++j) {
          const int64_t first = (local_i * config_.dims[1] + data.origin[1] + j) * config_.dims[2] + data.origin[2];
          regions.emplace_back(src_offset + static_cast<uint64_t>(j) * row_bytes,
                               static_cast<uint64_t>(first) * voxel_bytes, row_bytes);
        }
        cmd.copyBuffer(*staging.buffer(), *impl.slabs[slab].buffer(), regions);
        src_offset += box_plane_bytes;
      }
    });
  }
}

TsdfVolume::BlockStats TsdfVolume::last_block_stats() const {
  BlockStats stats;
  const auto* classes = static_cast<const uint32_t*>(impl_->blocks.mapped());
  if (classes == nullptr || frames_ == 0) return stats;
  stats.available = true;
  const uint64_t blocks = block_count(config_);
  for (uint64_t b = 0; b < blocks; ++b) {
    switch (classes[b]) {
      case gpu::kBlockSkip: ++stats.skipped; break;
      case gpu::kBlockFree: ++stats.free_space; break;
      default: ++stats.general; break;
    }
  }
  return stats;
}

VolumeData TsdfVolume::read_all() const { return read({0, 0, 0}, config_.dims); }

}  // namespace forcefield
