// Projective integration of one depth frame (shaders/cull.comp via BlockCuller, then
// shaders/integrate.comp over the work lists).
#include "forcefield/projective_integrator.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>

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
constexpr std::array<DescriptorBinding, 6> kIntegrateBindings{{
    {gpu::kIntegrateBindingDepth, vk::DescriptorType::eUniformTexelBuffer},
    {gpu::kIntegrateBindingVoxels, vk::DescriptorType::eStorageBuffer},
    {gpu::kIntegrateBindingList, vk::DescriptorType::eStorageBuffer},
    {gpu::kIntegrateBindingVoxelTexels, vk::DescriptorType::eUniformTexelBuffer},
    {gpu::kIntegrateBindingArgs, vk::DescriptorType::eStorageBuffer},
    {gpu::kIntegrateBindingTiles, vk::DescriptorType::eUniformTexelBuffer},  // R32G32_SFLOAT over the tiles
}};

/// Whether integrate.comp reads a slab's voxels as one 16-byte texel per quad (compact16) or per two
/// voxels (float32), kTexelLoadsQuad: when rows are 16-byte aligned, as the quad path needs.
bool quad_texels(const VolumeConfig& config) { return config.dims[2] % gpu::kIntegrateQuad == 0; }

/// The texel format integrate.comp reads a slab's voxels as (kIntegrateBindingVoxelTexels), their
/// bits unchanged: R32G32B32A32_UINT with quad_texels(), else one texel per voxel.
vk::Format voxel_texel_format(const VolumeConfig& config) {
  if (quad_texels(config)) return vk::Format::eR32G32B32A32Uint;
  return config.storage == VoxelStorage::kCompact16 ? vk::Format::eR32Uint : vk::Format::eR32G32Uint;
}
uint64_t voxel_texel_bytes(const VolumeConfig& config) {
  if (quad_texels(config)) return 16u;
  return config.storage == VoxelStorage::kCompact16 ? 4u : 8u;
}

/// The frame's tile buffer (integration_tile_floats) in R32G32_SFLOAT texels, its float count
/// rounded up to whole texels: integrate.comp reads it through a texel view.
uint64_t tile_texels(uint32_t width, uint32_t height) { return (integration_tile_floats(width, height) + 1) / 2; }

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
std::array<uint32_t, 7> integrate_specialization(const VolumeConfig& config, uint32_t list, bool texel_loads,
                                                 bool forget = false, bool hidden = false) {
  std::array<uint32_t, 7> spec{};
  spec[gpu::kIntegrateSpecHidden] = hidden ? 1u : 0u;
  spec[gpu::kIntegrateSpecForget] = forget || hidden ? 1u : 0u;
  spec[gpu::kIntegrateSpecReadings] =
      (config.exp_weight == ExpWeightReading::kAsPrinted ? gpu::kReadingExpAsPrinted : 0u) |
      (config.first_weight_one ? gpu::kReadingFirstWeightOne : 0u);
  spec[gpu::kIntegrateSpecTexelLoads] =
      !texel_loads ? gpu::kTexelLoadsNone : (quad_texels(config) ? gpu::kTexelLoadsQuad : gpu::kTexelLoadsVoxel);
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

// One frame's resources (ring slot): what the host writes for a frame and what a frame's
// command buffer binds exclusively. Shared by every slot: the pipelines, the work lists and
// dispatch arguments (reset at the start of each frame, after the previous frame's reads: see
// the first barrier in record()) and the block-class buffer.
struct Slot {
  std::optional<Buffer> depth;               // host-visible, read by the shader directly
  vk::raii::BufferView depth_view{nullptr};  // R32_SFLOAT texels over `depth` (uniform texel buffer)
  std::optional<Buffer> tiles;               // host-visible min/max depth pyramid (cull.comp), then the free-to one
  vk::raii::BufferView tiles_view{nullptr};  // R32G32_SFLOAT texels over `tiles` (integrate.comp's reads)
  uint32_t pyramid_levels = 0;
  std::vector<vk::raii::DescriptorSet> sets;  // per slab s: 2s general list, 2s + 1 free list
  vk::raii::CommandBuffer cmd{nullptr};
  vk::raii::Fence fence{nullptr};
  vk_detail::GpuTimer timer;
  FrameStamp stamp;  // of the frame in flight here

  explicit Slot(vk_detail::EngineImpl& e) : timer(e) {}
};

struct ProjectiveIntegrator::Impl {
  vk_detail::EngineImpl& engine;
  uint64_t list_capacity;                  // entries per work list
  Buffer block_lists;                      // per slab a general and a free list (shared_types.h), by cull.comp
  Buffer dispatch_args;                    // per list: (blocks listed, 1, 1, persistent groups, 1, 1) (shared_types.h)
  std::vector<uint32_t> initial_args;      // what dispatch_args starts each frame as: (0, 1, 1, 0, 1, 1) per list
  std::vector<float> free_to_scratch;      // the frame's free-to image (forgetting), host only
  std::vector<float> hidden_from_scratch;  // the frame's hidden-from image (hidden decay), host only
  // Forgetting's "came" rule (IntegrationParams::forget_came): each camera's previous frame, the
  // twin of CpuProjectiveIntegrator's. Written by submit() only (the owner thread).
  std::map<int64_t, CameReference> came_references;
  BlockCuller culler;                        // one descriptor set per slot
  bool texel_loads_used;                     // texel_loads() of this volume: every pipeline's choice
  vk_detail::ComputePipeline pipeline;       // integrate.comp (or its compact16 variant), general lists
  vk_detail::ComputePipeline free_pipeline;  // the same, specialised for the free lists
  // General lists of frames with the hidden decay on (kIntegrateSpecHidden, and forgetting's code),
  // and both lists of frames with forgetting on (kIntegrateSpecForget): each made on the first such
  // frame, so that nobody else pays for its creation. The two above have neither: a CPU driver runs
  // the code of both sides of a branch, and a frame without forgetting paid for its rules
  // (3.8x at 256³ on the orbit, docs/bench.md).
  std::optional<vk_detail::ComputePipeline> hidden_pipeline;
  std::optional<vk_detail::ComputePipeline> forget_pipeline;
  std::optional<vk_detail::ComputePipeline> forget_free_pipeline;
  std::vector<vk::raii::BufferView> slab_texels;  // per slab: its voxels as texels (voxel_texel_format)
  vk::raii::DescriptorPool descriptor_pool{nullptr};
  vk::raii::CommandPool command_pool{nullptr};
  std::vector<Slot> slots;  // after the pools: freed first

  /// Whether every slab fits in one texel-buffer view (maxTexelBufferElements): then integrate.comp
  /// reads voxels as texels, else through the storage buffer.
  static bool texel_loads(const vk_detail::EngineImpl& e, const VolumeConfig& config, const TsdfVolume::Impl& volume,
                          bool requested) {
    return requested && std::all_of(volume.slabs.begin(), volume.slabs.end(), [&](const Buffer& b) {
             return b.size() / voxel_texel_bytes(config) <= e.info.limits.max_texel_buffer_elements;
           });
  }

  Impl(vk_detail::EngineImpl& e, const VolumeConfig& config, const VolumeLayout& layout, const TsdfVolume::Impl& volume,
       uint32_t ring_size, bool texel_voxel_loads)
      : engine(e),
        list_capacity(block_list_capacity(config, layout.planes_per_slab)),
        block_lists(e, list_capacity * list_count(layout) * sizeof(uint32_t),
                    vk::BufferUsageFlagBits::eStorageBuffer | vk::BufferUsageFlagBits::eTransferDst,
                    MemoryUse::kDeviceLocal),
        dispatch_args(e, list_count(layout) * gpu::kDispatchArgsStride * sizeof(uint32_t),
                      vk::BufferUsageFlagBits::eStorageBuffer | vk::BufferUsageFlagBits::eIndirectBuffer |
                          vk::BufferUsageFlagBits::eTransferDst,
                      MemoryUse::kDeviceLocal),
        initial_args(static_cast<size_t>(list_count(layout)) * gpu::kDispatchArgsStride, 1u),
        culler(e, config, ring_size),
        texel_loads_used(texel_loads(e, config, volume, texel_voxel_loads)),
        pipeline(e, integrate_spirv(config, e.info), kIntegrateBindings, sizeof(gpu::IntegratePush),
                 integrate_specialization(config, gpu::kListGeneral, texel_loads_used)),
        free_pipeline(e, integrate_spirv(config, e.info), kIntegrateBindings, sizeof(gpu::IntegratePush),
                      integrate_specialization(config, gpu::kListFree, texel_loads_used)) {
    vk_detail::vk_call("create the voxel texel views", [&] {
      const uint64_t texel = voxel_texel_bytes(config);
      for (const Buffer& slab : volume.slabs) {
        // A slab past the limit gets a view of its first texels: valid for the set, never read.
        const uint64_t texels = std::min<uint64_t>(slab.size() / texel, e.info.limits.max_texel_buffer_elements);
        slab_texels.emplace_back(
            e.device, vk::BufferViewCreateInfo({}, *slab.buffer(), voxel_texel_format(config), 0, texels * texel));
      }
    });
    for (size_t a = 0; a < initial_args.size(); a += gpu::kDispatchArgsStride) {
      initial_args[a] = 0u;
      initial_args[a + gpu::kPersistentArgsOffset] = 0u;
    }
    vk_detail::vk_call("allocate the integration ring", [&] {
      const auto lists = static_cast<uint32_t>(list_count(layout));
      const uint32_t set_count = lists * ring_size;
      const auto sizes = vk_detail::descriptor_pool_sizes(kIntegrateBindings, set_count);
      descriptor_pool = vk::raii::DescriptorPool(
          e.device,
          vk::DescriptorPoolCreateInfo(vk::DescriptorPoolCreateFlagBits::eFreeDescriptorSet, set_count, sizes));
      command_pool = vk::raii::CommandPool(
          e.device, vk::CommandPoolCreateInfo(vk::CommandPoolCreateFlagBits::eResetCommandBuffer, e.queue_family));
      vk::raii::CommandBuffers buffers(
          e.device, vk::CommandBufferAllocateInfo(*command_pool, vk::CommandBufferLevel::ePrimary, ring_size));
      const std::vector<vk::DescriptorSetLayout> layouts(lists, *pipeline.set_layout());
      slots.reserve(ring_size);  // never reallocated: the descriptor sets stay where they are
      for (uint32_t r = 0; r < ring_size; ++r) {
        Slot& slot = slots.emplace_back(e);
        slot.sets = vk::raii::DescriptorSets(e.device, vk::DescriptorSetAllocateInfo(*descriptor_pool, layouts));
        slot.cmd = std::move(buffers[r]);
        slot.fence = vk::raii::Fence(e.device, vk::FenceCreateInfo());
      }
    });
  }

  /// Error{kDeviceLimit} for an image the depth texel buffer cannot hold (checked before a slot
  /// is taken: a refused frame changes nothing).
  void check_image(uint32_t width, uint32_t height) const {
    const uint64_t pixels = uint64_t{width} * height;
    // The tile buffer is read as texels too, and holds more than the image (the pyramids and the
    // "came" image): the tighter of the two limits.
    const uint64_t texels = tile_texels(width, height);
    if (texels > engine.info.limits.max_texel_buffer_elements) {
      throw Error("depth image of " + std::to_string(width) + "x" + std::to_string(height) + " needs " +
                      std::to_string(texels) + " tile texels, more than the device's maxTexelBufferElements (" +
                      std::to_string(engine.info.limits.max_texel_buffer_elements) + ")",
                  DeviceLimitInfo{"maxTexelBufferElements", engine.info.limits.max_texel_buffer_elements, texels,
                                  "tile texels"});
    }
    if (pixels > engine.info.limits.max_texel_buffer_elements) {
      throw Error(
          "depth image of " + std::to_string(width) + "x" + std::to_string(height) + " = " + std::to_string(pixels) +
              " pixels exceeds the device's maxTexelBufferElements (" +
              std::to_string(engine.info.limits.max_texel_buffer_elements) + ")",
          DeviceLimitInfo{"maxTexelBufferElements", engine.info.limits.max_texel_buffer_elements, pixels, "pixels"});
    }
  }

  /// (Re)creates a free slot's depth and pyramid buffers when the image size changes and points
  /// its sets at them and at the volume's slabs.
  void ensure_depth_buffer(Slot& slot, uint32_t slot_index, const TsdfVolume::Impl& volume, uint32_t width,
                           uint32_t height) {
    const uint64_t bytes = uint64_t{width} * height * sizeof(float);
    // The (max, min) pyramid of the depth, then the same over the free-to image (forgetting) and
    // over the hidden-from image (the hidden decay), then 1 − λ_h (integration_tile_floats).
    const uint64_t tile_bytes = tile_texels(width, height) * 2 * sizeof(float);
    if (slot.depth && slot.depth->size() == bytes && slot.tiles && slot.tiles->size() == tile_bytes) return;
    slot.depth_view = nullptr;
    slot.depth.reset();
    slot.tiles_view = nullptr;
    slot.tiles.reset();
    slot.depth.emplace(engine, bytes, vk::BufferUsageFlagBits::eUniformTexelBuffer, MemoryUse::kHostVisible);
    slot.depth_view = vk::raii::BufferView(
        engine.device, vk::BufferViewCreateInfo({}, *slot.depth->buffer(), vk::Format::eR32Sfloat, 0, VK_WHOLE_SIZE));
    slot.tiles.emplace(engine, tile_bytes,
                       vk::BufferUsageFlagBits::eStorageBuffer | vk::BufferUsageFlagBits::eUniformTexelBuffer,
                       MemoryUse::kHostVisible);
    slot.tiles_view = vk::raii::BufferView(
        engine.device,
        vk::BufferViewCreateInfo({}, *slot.tiles->buffer(), vk::Format::eR32G32Sfloat, 0, VK_WHOLE_SIZE));
    slot.pyramid_levels = pyramid_level_count(width, height);
    const uint64_t list_bytes = list_capacity * sizeof(uint32_t);
    auto type = [](uint32_t binding) { return vk_detail::descriptor_type(kIntegrateBindings, binding); };
    for (size_t l = 0; l < slot.sets.size(); ++l) {
      const size_t s = l / gpu::kListsPerSlab;
      const vk::DescriptorBufferInfo slab_info(*volume.slabs[s].buffer(), 0, VK_WHOLE_SIZE);
      const vk::DescriptorBufferInfo list_info(*block_lists.buffer(), l * list_bytes, list_bytes);
      const vk::DescriptorBufferInfo args_info(*dispatch_args.buffer(), 0, VK_WHOLE_SIZE);
      const std::array writes{vk::WriteDescriptorSet(*slot.sets[l], gpu::kIntegrateBindingDepth, 0,
                                                     type(gpu::kIntegrateBindingDepth), {}, {}, *slot.depth_view),
                              vk::WriteDescriptorSet(*slot.sets[l], gpu::kIntegrateBindingVoxels, 0,
                                                     type(gpu::kIntegrateBindingVoxels), {}, slab_info),
                              vk::WriteDescriptorSet(*slot.sets[l], gpu::kIntegrateBindingList, 0,
                                                     type(gpu::kIntegrateBindingList), {}, list_info),
                              vk::WriteDescriptorSet(*slot.sets[l], gpu::kIntegrateBindingVoxelTexels, 0,
                                                     type(gpu::kIntegrateBindingVoxelTexels), {}, {}, *slab_texels[s]),
                              vk::WriteDescriptorSet(*slot.sets[l], gpu::kIntegrateBindingArgs, 0,
                                                     type(gpu::kIntegrateBindingArgs), {}, args_info),
                              vk::WriteDescriptorSet(*slot.sets[l], gpu::kIntegrateBindingTiles, 0,
                                                     type(gpu::kIntegrateBindingTiles), {}, {}, *slot.tiles_view)};
      engine.device.updateDescriptorSets(writes, {});
    }
    culler.bind(slot_index, *slot.tiles, block_lists, dispatch_args);
  }

  /// Waits for a slot's fence (Error{kTimeout} past the engine's fence_timeout).
  void wait(const Slot& slot) const {
    const auto timeout_ns = static_cast<uint64_t>(
        std::chrono::duration_cast<std::chrono::nanoseconds>(engine.options.fence_timeout).count());
    const vk::Result r = vk_detail::vk_call(
        "wait for integration", [&] { return engine.device.waitForFences(*slot.fence, VK_TRUE, timeout_ns); });
    if (r == vk::Result::eTimeout) {
      throw Error(ErrorCode::kTimeout,
                  "integration did not finish within " + std::to_string(engine.options.fence_timeout.count()) + " ms");
    }
  }
};

ProjectiveIntegrator::ProjectiveIntegrator(Engine& engine, TsdfVolume& volume,
                                           const ProjectiveIntegratorOptions& options)
    : engine_(engine), volume_(volume), ring_size_(options.ring_size) {
  if (options.ring_size < 1 || options.ring_size > ProjectiveIntegratorOptions::kMaxRingSize) {
    throw Error(ErrorCode::kInvalidArgument, "ProjectiveIntegratorOptions::ring_size must be 1 … " +
                                                 std::to_string(ProjectiveIntegratorOptions::kMaxRingSize) + ", got " +
                                                 std::to_string(options.ring_size));
  }
  impl_ = std::make_unique<Impl>(engine.impl(), volume.config(), volume.layout(), volume.impl(), ring_size_,
                                 options.texel_voxel_loads);
  volume.impl().integrators.push_back(this);  // its read/write/reset wait for our frames
}

ProjectiveIntegrator::~ProjectiveIntegrator() {
  auto& bound = volume_.impl().integrators;
  bound.erase(std::remove(bound.begin(), bound.end(), this), bound.end());
  try {
    wait_idle();
  } catch (const std::exception& e) {
    // Destroying resources a pending command buffer uses is undefined; there is nothing better
    // to do than wait once more without a bound and say so.
    spdlog::error("ProjectiveIntegrator: {} (waiting without a timeout before releasing the ring)", e.what());
    for (int f = in_flight_; f > 0; --f) {
      const Slot& slot = impl_->slots[(next_slot_ + ring_size_ - static_cast<uint32_t>(f)) % ring_size_];
      try {
        (void)impl_->engine.device.waitForFences(*slot.fence, VK_TRUE, UINT64_MAX);
      } catch (const std::exception&) {  // device lost: nothing is pending any more
      }
    }
  }
}

void ProjectiveIntegrator::integrate(TsdfVolume& volume, const DepthImage& depth, const Intrinsics& K,
                                     const Eigen::Matrix4d& T_W_C, const IntegrationParams& params,
                                     const FrameStamp& stamp) {
  submit(volume, depth, K, T_W_C, params, stamp);
  wait_idle();
}

void ProjectiveIntegrator::retire_oldest() {
  Slot& slot = impl_->slots[(next_slot_ + ring_size_ - static_cast<uint32_t>(in_flight_)) % ring_size_];
  if (const std::optional<double> gpu_s = slot.timer.elapsed_s()) last_gpu_ms_ = *gpu_s * 1e3;
  --in_flight_;
  volume_.publish_frame(slot.stamp);  // after the fence: every voxel of the frame is written
}

int ProjectiveIntegrator::poll() {
  int retired = 0;
  while (in_flight_ > 0) {
    const Slot& oldest = impl_->slots[(next_slot_ + ring_size_ - static_cast<uint32_t>(in_flight_)) % ring_size_];
    if (vk_detail::vk_call("poll integration", [&] { return oldest.fence.getStatus(); }) != vk::Result::eSuccess) break;
    retire_oldest();
    ++retired;
  }
  return retired;
}

void ProjectiveIntegrator::wait_idle() {
  while (in_flight_ > 0) {
    impl_->wait(impl_->slots[(next_slot_ + ring_size_ - static_cast<uint32_t>(in_flight_)) % ring_size_]);
    retire_oldest();
  }
}

void ProjectiveIntegrator::submit(TsdfVolume& volume, const DepthImage& depth, const Intrinsics& K,
                                  const Eigen::Matrix4d& T_W_C, const IntegrationParams& params,
                                  const FrameStamp& stamp) {
  if (&volume != &volume_) {
    throw Error(ErrorCode::kInvalidArgument,
                "ProjectiveIntegrator::submit: not the volume this integrator was built for");
  }
  validate_frame(depth, K, T_W_C, params);
  if (stamp.camera_id < -1) {
    throw Error(ErrorCode::kInvalidArgument, "integrate: camera_id " + std::to_string(stamp.camera_id) +
                                                 " out of range: must be >= 0, or -1 for not given");
  }
  Impl& impl = *impl_;
  const auto width = static_cast<uint32_t>(K.width), height = static_cast<uint32_t>(K.height);
  impl.check_image(width, height);
  // The next slot in turn; in flight only when every slot is (the oldest frame): wait for it.
  poll();
  if (in_flight_ == static_cast<int>(ring_size_)) {
    impl.wait(impl.slots[next_slot_]);
    retire_oldest();
  }
  const uint32_t slot_index = next_slot_;
  Slot& slot = impl.slots[slot_index];
  const VolumeConfig& config = volume.config();
  const VolumeLayout& layout = volume.layout();
  impl.ensure_depth_buffer(slot, slot_index, volume.impl(), width, height);
  // Upload with every invalid depth (NaN, ±inf, ≤ min, > max) mapped to 0, so the shader needs a
  // single comparison and the CPU twins and the GPU agree on what is invalid. The slot's previous
  // frame is complete (its fence has signalled): nothing reads these buffers now.
  auto* dst = static_cast<float*>(slot.depth->mapped());
  auto* tiles = static_cast<float*>(slot.tiles->mapped());
  const ForgetFixedPoint forget = forget_fixed_point(params);
  const uint64_t tile_count = pyramid_tile_count(width, height);
  // Forgetting's evidence (confidently_free) reads the free-to pyramid after the depth's; the
  // hidden decay's cull (cull.comp keeps the blocks behind the robot) the hidden-from one after that.
  float* free_to = nullptr;
  float* hidden_from = nullptr;
  if (params.forget_rate > 0) {
    impl.free_to_scratch.resize(size_t{width} * height);
    free_to = impl.free_to_scratch.data();
  }
  if (forget.hidden_rate_q != 0) {
    impl.hidden_from_scratch.resize(size_t{width} * height);
    hidden_from = impl.hidden_from_scratch.data();
  }
  mask_invalid_depth(depth, params, dst, free_to, hidden_from);
  build_depth_pyramid(dst, width, height, tiles);
  if (free_to) build_depth_pyramid(free_to, width, height, tiles + 2 * tile_count);
  if (hidden_from) build_depth_pyramid(hidden_from, width, height, tiles + 4 * tile_count);
  tiles[6 * tile_count] = static_cast<float>(forget.hidden_keep());  // exact: (4096 − q)/4096
  tiles[6 * tile_count + 1] = 0.0f;
  const Eigen::Matrix4d T_C_W = T_W_C.inverse();
  // The "came" header and the camera's previous free-to image (shared_types.h, kCameHeaderFloats).
  {
    float* header = tiles + came_header_float_offset(width, height);
    std::fill(header, header + kCameHeaderFloats, 0.0f);
    uint32_t mode = gpu::kCameModeNever;
    if (forget.rate_q != 0 && params.forget_came == ForgetCame::kAlways) {
      mode = gpu::kCameModeAlways;
    } else if (forget.rate_q != 0) {
      const auto found = impl.came_references.find(stamp.camera_id);
      if (found != impl.came_references.end() && found->second.width_px == width && found->second.height_px == height) {
        const CameReference& reference = found->second;
        mode = gpu::kCameModeSeenThrough;
        const Eigen::Matrix4d T_R_C = reference.T_C_W * T_W_C;
        for (int r = 0; r < 3; ++r) {
          for (int c = 0; c < 4; ++c) header[4 * r + c] = static_cast<float>(T_R_C(r, c));
        }
        header[12] = static_cast<float>(reference.K.fx);
        header[13] = static_cast<float>(reference.K.fy);
        header[14] = static_cast<float>(reference.K.cx);
        header[15] = static_cast<float>(reference.K.cy);
        header[17] = static_cast<float>(kCameMarginVoxels * config.voxel_size_m);
        header[18] = static_cast<float>(came_camera_still(T_R_C) ? 0 : kCameWindowPx);
        std::copy(reference.free_to_m.begin(), reference.free_to_m.end(),
                  tiles + came_image_float_offset(width, height));
      }
    }
    header[16] = static_cast<float>(mode);
    if (forget.rate_q != 0) {
      // This frame becomes the camera's reference for its next one.
      CameReference& next = impl.came_references[stamp.camera_id];
      next.width_px = width;
      next.height_px = height;
      next.K = K;
      next.T_C_W = T_C_W;
      next.free_to_m.assign(free_to, free_to + size_t{width} * height);
    }
  }

  if (forget.hidden_rate_q != 0 && !impl.hidden_pipeline) {
    impl.hidden_pipeline.emplace(
        impl.engine, integrate_spirv(config, impl.engine.info), kIntegrateBindings, sizeof(gpu::IntegratePush),
        integrate_specialization(config, gpu::kListGeneral, impl.texel_loads_used, /*forget=*/true, /*hidden=*/true));
  }
  if (forget.rate_q != 0 && !impl.forget_pipeline) {
    impl.forget_pipeline.emplace(
        impl.engine, integrate_spirv(config, impl.engine.info), kIntegrateBindings, sizeof(gpu::IntegratePush),
        integrate_specialization(config, gpu::kListGeneral, impl.texel_loads_used, /*forget=*/true));
    impl.forget_free_pipeline.emplace(
        impl.engine, integrate_spirv(config, impl.engine.info), kIntegrateBindings, sizeof(gpu::IntegratePush),
        integrate_specialization(config, gpu::kListFree, impl.texel_loads_used, /*forget=*/true));
  }
  const gpu::CullPush cull =
      impl.culler.push(T_C_W, K, slot.pyramid_levels, static_cast<uint32_t>(layout.planes_per_slab),
                       static_cast<uint32_t>(impl.list_capacity), block_culling_, forget.hidden_rate_q != 0);
  gpu::IntegratePush push{};
  push.T_C_W_row0 = cull.T_C_W_row0;
  push.T_C_W_row1 = cull.T_C_W_row1;
  push.T_C_W_row2 = cull.T_C_W_row2;
  push.intrinsics = cull.intrinsics;
  push.min_corner_voxel = cull.min_corner_voxel;
  push.params = {float(config.truncation_distance_m), float(config.exp_n), float(config.max_weight),
                 std::exp(-float(config.exp_n))};
  // Forgetting (merge.glsl): the rate and the threshold in fixed point above the list index.
  static_assert(gpu::kForgetRateOne == 4096 && gpu::kForgetThresholdOne == 2048 && gpu::kForgetClearWeight == 1 &&
                    gpu::kForgetFieldMask == 4095 && gpu::kForgetFreeDivisor == 1024 &&
                    gpu::kFreeDiscTileSpan == kFreeDiscTileSpan && gpu::kCameHeaderFloats == kCameHeaderFloats,
                "the forgetting constants of shared_types.h and ForgetFixedPoint / cpu_projective_integrator.h");
  const uint32_t forget_bits =
      (forget.rate_q << gpu::kForgetRateShift) | (forget.threshold_q << gpu::kForgetThresholdShift);
  assert(gpu::kListsPerSlab * volume.impl().slabs.size() <= gpu::kForgetListMask);
  const auto ny = static_cast<uint32_t>(config.dims[1]);
  const auto nz = static_cast<uint32_t>(config.dims[2]);
  const size_t slab_count = volume.impl().slabs.size();
  const bool persistent =
      dispatch_ == Dispatch::kPersistent || (dispatch_ == Dispatch::kAuto && engine_.device().type == DeviceType::kCpu);

  vk_detail::vk_call("record and submit integration", [&] {
    const vk::raii::CommandBuffer& cmd = slot.cmd;
    cmd.reset();
    cmd.begin(vk::CommandBufferBeginInfo(vk::CommandBufferUsageFlagBits::eOneTimeSubmit));
    // Earlier work on this queue → this frame. Voxels: the previous frame's integration, a clear,
    // an upload (writes) or a readback (reads) → this pass's reads and writes. Work lists and
    // dispatch arguments, shared by the ring's slots: the previous frame's cull writes, its
    // integration's reads and its indirect dispatch's reads → the transfer writes that reset them
    // below (write-after-read: with frames in flight no fence wait orders them any more).
    vk_detail::memory_barrier(
        cmd,
        vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eTransfer |
            vk::PipelineStageFlagBits::eDrawIndirect,
        vk::AccessFlagBits::eShaderWrite | vk::AccessFlagBits::eTransferWrite | vk::AccessFlagBits::eTransferRead,
        vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eTransfer,
        vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite | vk::AccessFlagBits::eTransferWrite);
    slot.timer.begin(cmd);
    // Pass 1: classify the 8³ blocks (cull.comp); it appends the blocks to integrate to each
    // slab's work list and counts them in the slab's dispatch arguments, which start at (0, 1, 1).
    cmd.updateBuffer<uint32_t>(*impl.dispatch_args.buffer(), 0, impl.initial_args);
    cmd.fillBuffer(*impl.block_lists.buffer(), 0, VK_WHOLE_SIZE, gpu::kBlockEntryNone);
    // Argument reset → the shader's atomics.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite,
                              vk::PipelineStageFlagBits::eComputeShader,
                              vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite);
    impl.culler.record(cmd, slot_index, cull);
    // Work lists and counts written → read by the integration below and its indirect dispatch.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader, vk::AccessFlagBits::eShaderWrite,
                              vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eDrawIndirect,
                              vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eIndirectCommandRead);
    // Pass 2: integrate, one dispatch per work list: the general lists, then the free lists.
    for (const uint32_t kind : {gpu::kListGeneral, gpu::kListFree}) {
      const bool forgetting = forget.rate_q != 0;
      const auto& pipeline = kind == gpu::kListFree ? (forgetting ? *impl.forget_free_pipeline : impl.free_pipeline)
                             : forget.hidden_rate_q != 0 ? *impl.hidden_pipeline
                             : forgetting                ? *impl.forget_pipeline
                                                         : impl.pipeline;
      cmd.bindPipeline(vk::PipelineBindPoint::eCompute, *pipeline.pipeline());
      for (size_t s = 0; s < slab_count; ++s) {
        const int64_t first_i = static_cast<int64_t>(s) * layout.planes_per_slab;
        const int64_t planes = std::min(layout.planes_per_slab, config.dims[0] - first_i);
        const size_t list = gpu::kListsPerSlab * s + kind;
        push.dims_first_i = {static_cast<uint32_t>(config.dims[0]), ny, nz, static_cast<uint32_t>(first_i)};
        push.image_planes_merge = {width, height, static_cast<uint32_t>(planes),
                                   static_cast<uint32_t>(list) | forget_bits};
        cmd.bindDescriptorSets(vk::PipelineBindPoint::eCompute, *pipeline.layout(), 0, *slot.sets[list], {});
        cmd.pushConstants<gpu::IntegratePush>(*pipeline.layout(), vk::ShaderStageFlagBits::eCompute, 0, push);
        // A GPU: one workgroup per listed block. A CPU device: at most kIntegrateCpuGroups
        // workgroups that loop over the list, as starting a workgroup costs there (integrate.comp),
        // and none for an empty list (shared_types.h, kPersistentArgsOffset).
        const uint64_t args_word = list * gpu::kDispatchArgsStride + (persistent ? gpu::kPersistentArgsOffset : 0u);
        cmd.dispatchIndirect(*impl.dispatch_args.buffer(), args_word * sizeof(uint32_t));
      }
    }
    slot.timer.end(cmd);
    // Block classes → host reads (last_block_classes) of the mapped buffer on unified devices.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader, vk::AccessFlagBits::eShaderWrite,
                              vk::PipelineStageFlagBits::eHost, vk::AccessFlagBits::eHostRead);
    cmd.end();
    impl.engine.device.resetFences(*slot.fence);
    const vk::CommandBuffer raw = *cmd;
    std::lock_guard lock(impl.engine.queue_mutex);
    impl.engine.queue.submit(vk::SubmitInfo({}, {}, raw), *slot.fence);
  });
  slot.stamp = stamp;
  next_slot_ = (next_slot_ + 1) % ring_size_;
  ++in_flight_;
}

std::vector<BlockClass> ProjectiveIntegrator::last_block_classes() const {
  const uint32_t* classes = impl_->culler.mapped_classes();
  if (classes == nullptr || in_flight_ > 0 || volume_.frames_integrated() == 0) return {};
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
