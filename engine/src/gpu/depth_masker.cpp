// The self-filter pass on the device (shaders/depth_mask.comp; CPU twin mask_depth_cpu).
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstring>
#include <optional>
#include <string>

#include "depth_mask_types.h"
#include "forcefield/depth_mask.h"
#include "forcefield/engine.h"
#include "forcefield/error.h"
#include "layout/depth_mask_layout.h"
#include "shaders/depth_mask.spv.h"
#include "vk/buffer.h"
#include "vk/commands.h"
#include "vk/gpu_timer.h"
#include "vk/pipeline.h"

namespace forcefield {
namespace {

using vk_detail::Buffer;
using vk_detail::DescriptorBinding;
using vk_detail::MemoryUse;

static_assert(gpu::kMaskMaxCapsules == kMaxMaskCapsules, "shader and host capsule bounds differ");
// The GLSL half of the contract (depth_mask_types.h asserts the C++ half): glslangValidator's
// reflection of depth_mask.comp (build/generated/layout/depth_mask_layout.h), as layout_check.cpp
// does for the other passes.
static_assert(offsetof(gpu::DepthMaskPush, intrinsics) == k_depth_mask_pc_intrinsics_offset &&
                  offsetof(gpu::DepthMaskPush, image) == k_depth_mask_pc_image_offset &&
                  sizeof(gpu::DepthMaskPush) == k_depth_mask_Push_size,
              "DepthMaskPush differs from depth_mask.comp's push block");
static_assert(offsetof(gpu::MaskCapsuleGpu, p0_threshold) == k_depth_mask_capsules_p0_threshold_offset &&
                  offsetof(gpu::MaskCapsuleGpu, p1) == k_depth_mask_capsules_p1_offset &&
                  sizeof(gpu::MaskCapsuleGpu) * gpu::kMaskMaxCapsules == k_depth_mask_Capsules_size,
              "MaskCapsuleGpu differs from depth_mask.comp's capsule buffer");

// depth_mask.comp's descriptor set: layout, pool sizes and write types all come from here.
constexpr std::array<DescriptorBinding, 4> kMaskBindings{{
    {gpu::kMaskBindingDepthIn, vk::DescriptorType::eStorageBuffer},
    {gpu::kMaskBindingDepthOut, vk::DescriptorType::eStorageBuffer},
    {gpu::kMaskBindingCapsules, vk::DescriptorType::eStorageBuffer},
    {gpu::kMaskBindingCount, vk::DescriptorType::eStorageBuffer},
}};

uint32_t div_up(uint32_t a, uint32_t b) { return (a + b - 1) / b; }

gpu::vec4 point(const Eigen::Vector3d& p, double w) {
  return gpu::vec4{float(p.x()), float(p.y()), float(p.z()), float(w)};
}

}  // namespace

struct DepthMasker::Impl {
  vk_detail::EngineImpl& engine;
  vk_detail::ComputePipeline pipeline;
  Buffer capsules;                            // host-visible: MaskCapsuleGpu[kMaxMaskCapsules]
  Buffer count;                               // host-visible: one uint
  std::optional<Buffer> depth_in, depth_out;  // host-visible, grown to the largest image seen
  vk::raii::DescriptorPool pool{nullptr};
  vk::raii::DescriptorSet set{nullptr};  // after the pool: freed first
  vk_detail::GpuTimer timer;
  vk_detail::CommandContext commands;
  uint64_t image_bytes = 0;  // capacity of depth_in / depth_out

  explicit Impl(vk_detail::EngineImpl& e)
      : engine(e),
        pipeline(e, depth_mask_spv, kMaskBindings, sizeof(gpu::DepthMaskPush)),
        capsules(e, kMaxMaskCapsules * sizeof(gpu::MaskCapsuleGpu), vk::BufferUsageFlagBits::eStorageBuffer,
                 MemoryUse::kHostVisible),
        count(e, sizeof(uint32_t), vk::BufferUsageFlagBits::eStorageBuffer, MemoryUse::kHostVisible),
        timer(e),
        commands(e) {
    vk_detail::vk_call("allocate depth mask descriptor set", [&] {
      const auto sizes = vk_detail::descriptor_pool_sizes(kMaskBindings, 1);
      pool = vk::raii::DescriptorPool(
          e.device, vk::DescriptorPoolCreateInfo(vk::DescriptorPoolCreateFlagBits::eFreeDescriptorSet, 1, sizes));
      const vk::DescriptorSetLayout layout = *pipeline.set_layout();
      set = std::move(vk::raii::DescriptorSets(e.device, vk::DescriptorSetAllocateInfo(*pool, layout))[0]);
    });
  }

  // (Re)creates the image buffers when `bytes` exceeds their capacity and points the set at them.
  // Only between passes: mask() waits for each pass, so no command buffer uses the old ones.
  void reserve(uint64_t bytes) {
    if (bytes <= image_bytes) return;
    depth_in.reset();
    depth_out.reset();
    image_bytes = 0;
    depth_in.emplace(engine, bytes, vk::BufferUsageFlagBits::eStorageBuffer, MemoryUse::kHostVisible);
    depth_out.emplace(engine, bytes, vk::BufferUsageFlagBits::eStorageBuffer, MemoryUse::kHostVisible);
    image_bytes = bytes;
    const vk::DescriptorBufferInfo in_info(*depth_in->buffer(), 0, VK_WHOLE_SIZE);
    const vk::DescriptorBufferInfo out_info(*depth_out->buffer(), 0, VK_WHOLE_SIZE);
    const vk::DescriptorBufferInfo capsules_info(*capsules.buffer(), 0, VK_WHOLE_SIZE);
    const vk::DescriptorBufferInfo count_info(*count.buffer(), 0, VK_WHOLE_SIZE);
    auto write = [&](uint32_t binding, const vk::DescriptorBufferInfo& info) {
      return vk::WriteDescriptorSet(*set, binding, 0, vk_detail::descriptor_type(kMaskBindings, binding), {}, info);
    };
    const std::array writes{write(gpu::kMaskBindingDepthIn, in_info), write(gpu::kMaskBindingDepthOut, out_info),
                            write(gpu::kMaskBindingCapsules, capsules_info), write(gpu::kMaskBindingCount, count_info)};
    engine.device.updateDescriptorSets(writes, {});
  }
};

DepthMasker::DepthMasker(Engine& engine) : engine_(engine), impl_(std::make_unique<Impl>(engine.impl())) {}

DepthMasker::~DepthMasker() = default;

DepthMaskResult DepthMasker::mask(const DepthImage& depth, const Intrinsics& K, std::span<const MaskCapsule> capsules_C,
                                  double margin_m) {
  validate_depth_mask(depth, K, capsules_C, margin_m);
  const uint64_t pixels = static_cast<uint64_t>(K.width) * static_cast<uint64_t>(K.height);
  const uint64_t bytes = pixels * sizeof(float);
  const DeviceLimits& limits = engine_.device().limits;
  if (bytes > limits.max_storage_buffer_range) {
    throw Error("depth mask: a " + std::to_string(K.width) + "x" + std::to_string(K.height) + " image needs " +
                    std::to_string(bytes) + " bytes in one storage buffer, maxStorageBufferRange is " +
                    std::to_string(limits.max_storage_buffer_range),
                DeviceLimitInfo{"maxStorageBufferRange", limits.max_storage_buffer_range, bytes, "bytes"});
  }
  const uint32_t groups_x = div_up(static_cast<uint32_t>(K.width), gpu::kMaskLocalSizeX);
  const uint32_t groups_y = div_up(static_cast<uint32_t>(K.height), gpu::kMaskLocalSizeY);
  const auto group_limit = engine_.impl().physical_device.getProperties().limits.maxComputeWorkGroupCount;
  if (groups_x > group_limit[0] || groups_y > group_limit[1]) {
    throw Error("depth mask: a " + std::to_string(K.width) + "x" + std::to_string(K.height) + " image needs " +
                    std::to_string(groups_x) + "x" + std::to_string(groups_y) +
                    " workgroups, maxComputeWorkGroupCount is " + std::to_string(group_limit[0]) + "x" +
                    std::to_string(group_limit[1]),
                DeviceLimitInfo{"maxComputeWorkGroupCount", std::min(group_limit[0], group_limit[1]),
                                std::max(groups_x, groups_y), "workgroups"});
  }

  DepthMaskResult out;
  out.depth.width = depth.width;
  out.depth.height = depth.height;
  if (capsules_C.empty() || pixels == 0) {  // nothing to mask: no device work
    out.depth.depth_m = depth.depth_m;
    return out;
  }
  Impl& impl = *impl_;
  impl.reserve(bytes);
  std::memcpy(impl.depth_in->mapped(), depth.depth_m.data(), bytes);
  auto* gpu_capsules = static_cast<gpu::MaskCapsuleGpu*>(impl.capsules.mapped());
  std::memset(gpu_capsules, 0, impl.capsules.size());
  for (size_t i = 0; i < capsules_C.size(); ++i) {
    const MaskCapsule& c = capsules_C[i];
    gpu_capsules[i] = gpu::MaskCapsuleGpu{point(c.p0_C_m, c.radius_m + margin_m), point(c.p1_C_m, 0.0)};
  }
  *static_cast<uint32_t*>(impl.count.mapped()) = 0;

  gpu::DepthMaskPush push{};
  push.intrinsics = {float(K.fx), float(K.fy), float(K.cx), float(K.cy)};
  push.image = {static_cast<uint32_t>(K.width), static_cast<uint32_t>(K.height),
                static_cast<uint32_t>(capsules_C.size()), 0u};

  impl.commands.run([&](const vk::raii::CommandBuffer& cmd) {
    // Host writes of the image, the capsules and the zeroed count → the shader's reads.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eHost, vk::AccessFlagBits::eHostWrite,
                              vk::PipelineStageFlagBits::eComputeShader,
                              vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite);
    impl.timer.begin(cmd);
    cmd.bindPipeline(vk::PipelineBindPoint::eCompute, *impl.pipeline.pipeline());
    cmd.bindDescriptorSets(vk::PipelineBindPoint::eCompute, *impl.pipeline.layout(), 0, *impl.set, {});
    cmd.pushConstants<gpu::DepthMaskPush>(*impl.pipeline.layout(), vk::ShaderStageFlagBits::eCompute, 0, push);
    cmd.dispatch(groups_x, groups_y, 1);
    impl.timer.end(cmd);
    // The shader's writes of the image and the count → host reads of the mapped buffers.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader, vk::AccessFlagBits::eShaderWrite,
                              vk::PipelineStageFlagBits::eHost, vk::AccessFlagBits::eHostRead);
  });
  if (const std::optional<double> gpu_s = impl.timer.elapsed_s()) {
    last_gpu_ms_ = *gpu_s * 1e3;
  } else {
    last_gpu_ms_ = -1.0;
  }
  out.depth.depth_m.resize(pixels);
  std::memcpy(out.depth.depth_m.data(), impl.depth_out->mapped(), bytes);
  out.masked_pixels = *static_cast<const uint32_t*>(impl.count.mapped());
  return out;
}

}  // namespace forcefield
