// The force pass (shaders/force.comp) and its resources.
#include "forcefield/force_query.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "forcefield/camera.h"
#include "forcefield/error.h"
#include "gpu/force_contract.h"
#include "gpu/tsdf_volume_impl.h"
#include "shaders/force.spv.h"
#include "shaders/force_compact.spv.h"
#include "shared_types.h"
#include "vk/gpu_timer.h"
#include "vk/pipeline.h"

namespace forcefield {
namespace {

// Shared memory of force.comp: cell values, the observed mask, the reduction scratch and a count.
constexpr uint64_t kForceSharedBytes =
    gpu::kForceMaxCells * 4 + gpu::kForceMaskWords * 4 + gpu::kForceLocalSize * 16 + 4;
constexpr uint32_t kForceStorageBuffers = gpu::force_descriptor_count(vk::DescriptorType::eStorageBuffer);

// The pool sizes of one descriptor set of the force pipeline: one entry per descriptor type in
// gpu::kForceBindings.
std::vector<vk::DescriptorPoolSize> force_pool_sizes() {
  std::vector<vk::DescriptorPoolSize> sizes;
  for (const gpu::ForceBinding& b : gpu::kForceBindings) {
    const auto same = [&](const vk::DescriptorPoolSize& s) { return s.type == b.type; };
    if (std::none_of(sizes.begin(), sizes.end(), same)) {
      sizes.emplace_back(b.type, gpu::force_descriptor_count(b.type));
    }
  }
  return sizes;
}

// ForceParams and the volume's geometry → the push constants of force.comp (floats for the GPU).
gpu::ForcePush pack_push(const VolumeConfig& config, int64_t planes_per_slab, size_t points,
                         const ForceParams& params) {
  gpu::ForcePush push{};
  push.min_corner_voxel = {float(config.min_corner_m.x()), float(config.min_corner_m.y()),
                           float(config.min_corner_m.z()), float(config.voxel_size_m)};
  push.dims_planes = {uint32_t(config.dims[0]), uint32_t(config.dims[1]), uint32_t(config.dims[2]),
                      uint32_t(planes_per_slab)};
  push.n_step_count_cells = {uint32_t(params.n), uint32_t(params.step), uint32_t(points), min_observed_cells(params)};
  push.clamp_distance_fill_truncated = {uint32_t(params.clamp), uint32_t(params.distance), uint32_t(params.fill),
                                        params.truncated_as_unobserved ? 1u : 0u};
  push.params = {float(params.f_max), float(config.truncation_distance_m * (1.0 - kTruncatedRelativeTolerance)),
                 float(kMinGradientNorm), float(kPlaneFitRelativePivot)};
  // x: μ, the compact16 decode's scale; y: 1 = eq. 6's sign for d < 0 (InsideForce::kAsPrinted).
  push.codec = {float(config.truncation_distance_m), params.inside == InsideForce::kAsPrinted ? 1.0f : 0.0f, 0.0f,
                0.0f};
  return push;
}

// One result as force.comp wrote it → the public (double) result.
ForceResult unpack_result(const gpu::ForceResultGpu& g) {
  ForceResult r;
  r.force_W = Eigen::Vector3d(g.force_d.x, g.force_d.y, g.force_d.z);
  r.distance_m = g.force_d.w;
  r.gradient_W = Eigen::Vector3d(g.gradient_fraction.x, g.gradient_fraction.y, g.gradient_fraction.z);
  r.observed_fraction = g.gradient_fraction.w;
  r.status = g.status_filled_count.x;
  r.filled = g.status_filled_count.y;
  r.observed_count = g.status_filled_count.z;
  return r;
}

}  // namespace

struct ForceQuery::Impl {
  vk_detail::EngineImpl& engine;
  vk_detail::ComputePipeline pipeline;
  vk_detail::Buffer points;   // host-visible: the host writes control points
  vk_detail::Buffer results;  // host-visible: the shader writes results the host reads
  vk_detail::Buffer kernels;  // host-visible: k and dk
  vk::raii::DescriptorPool pool{nullptr};
  vk::raii::DescriptorSet set{nullptr};
  vk_detail::GpuTimer timer;
  vk_detail::CommandContext commands;
  ForceParams kernel_params{};  // the params `kernels` was last filled for
  bool kernels_valid = false;

  Impl(vk_detail::EngineImpl& e, const TsdfVolume::Impl& volume, VoxelStorage storage)
      : engine(e),
        // One pipeline per voxel layout: force_compact decodes compact16 words (voxel_codec.glsl).
        pipeline(e,
                 storage == VoxelStorage::kCompact16 ? std::span<const uint32_t>(force_compact_spv)
                                                     : std::span<const uint32_t>(force_spv),
                 gpu::kForceBindingCounts, sizeof(gpu::ForcePush), gpu::kForceBindingTypes),
        points(e, kMaxControlPoints * 16, vk::BufferUsageFlagBits::eStorageBuffer, vk_detail::MemoryUse::kHostVisible),
        results(e, kMaxControlPoints * sizeof(gpu::ForceResultGpu), vk::BufferUsageFlagBits::eStorageBuffer,
                vk_detail::MemoryUse::kHostVisible),
        kernels(e, 2 * gpu::kForceMaxN * sizeof(float), vk::BufferUsageFlagBits::eStorageBuffer,
                vk_detail::MemoryUse::kHostVisible),
        timer(e),
        // The force pass's own queue where the device has a second one (engine.h): a query then
        // never waits behind an integration.
        commands(e, vk_detail::QueueRole::kQuery) {
    vk_detail::vk_call("create force pass descriptors", [&] {
      const std::vector<vk::DescriptorPoolSize> sizes = force_pool_sizes();
      pool = vk::raii::DescriptorPool(
          e.device, vk::DescriptorPoolCreateInfo(vk::DescriptorPoolCreateFlagBits::eFreeDescriptorSet, 1, sizes));
      const vk::DescriptorSetLayout layout = *pipeline.set_layout();
      set = std::move(vk::raii::DescriptorSets(e.device, vk::DescriptorSetAllocateInfo(*pool, layout))[0]);
      const vk::DescriptorBufferInfo p(*points.buffer(), 0, VK_WHOLE_SIZE);
      const vk::DescriptorBufferInfo r(*results.buffer(), 0, VK_WHOLE_SIZE);
      const vk::DescriptorBufferInfo k(*kernels.buffer(), 0, VK_WHOLE_SIZE);
      // Every element of the slab array must be valid: unused ones repeat slab 0 (never read).
      std::vector<vk::DescriptorBufferInfo> slabs;
      for (uint32_t s = 0; s < gpu::kForceMaxSlabs; ++s) {
        const auto& buffer = volume.slabs[s < volume.slabs.size() ? s : 0].buffer();
        slabs.emplace_back(*buffer, 0, VK_WHOLE_SIZE);
      }
      using gpu::force_binding_type;
      const std::array writes{vk::WriteDescriptorSet(*set, gpu::kForceBindingPoints, 0,
                                                     force_binding_type(gpu::kForceBindingPoints), {}, p),
                              vk::WriteDescriptorSet(*set, gpu::kForceBindingResults, 0,
                                                     force_binding_type(gpu::kForceBindingResults), {}, r),
                              vk::WriteDescriptorSet(*set, gpu::kForceBindingKernels, 0,
                                                     force_binding_type(gpu::kForceBindingKernels), {}, k),
                              vk::WriteDescriptorSet(*set, gpu::kForceBindingSlabs, 0,
                                                     force_binding_type(gpu::kForceBindingSlabs), {}, slabs)};
      e.device.updateDescriptorSets(writes, {});
    });
  }
};

static void check_force_limits(const Engine& engine) {
  const auto& pd = engine.impl().physical_device;
  const auto limits = pd.getProperties().limits;
  if (limits.maxComputeSharedMemorySize < kForceSharedBytes) {
    throw Error(ErrorCode::kDeviceLimit, "the force pass needs " + std::to_string(kForceSharedBytes) +
                                             " bytes of shared memory, maxComputeSharedMemorySize is " +
                                             std::to_string(limits.maxComputeSharedMemorySize));
  }
  if (limits.maxPerStageDescriptorStorageBuffers < kForceStorageBuffers) {
    throw Error(ErrorCode::kDeviceLimit, "the force pass binds " + std::to_string(kForceStorageBuffers) +
                                             " storage buffers, maxPerStageDescriptorStorageBuffers is " +
                                             std::to_string(limits.maxPerStageDescriptorStorageBuffers));
  }
}

const char* to_string(ForceBackend backend) noexcept {
  switch (backend) {
    case ForceBackend::kAuto: return "auto";
    case ForceBackend::kDevice: return "device";
    case ForceBackend::kHost: return "host";
  }
  return "unknown";
}

ForceQuery::ForceQuery(Engine& engine, const TsdfVolume& volume, const ForceQueryOptions& options)
    : engine_(engine), volume_(volume) {
  const auto& slabs = const_cast<TsdfVolume&>(volume).impl().slabs;
  const bool host_readable =
      std::all_of(slabs.begin(), slabs.end(), [](const auto& b) { return b.mapped() != nullptr; });
  // The host path reads each voxel with one atomic load of its word while integration may write
  // it (voxel_sources.h); integrate.comp writes a float32 voxel as one 64-bit element only in its
  // shaderInt64 build (compact16 voxels are one 32-bit word in every build).
  const bool whole_voxel_writes = volume.config().storage == VoxelStorage::kCompact16 || engine.device().shader_int64;
  backend_ = options.backend;
  if (backend_ == ForceBackend::kAuto) {
    backend_ = host_readable && whole_voxel_writes && engine.device().type == DeviceType::kCpu ? ForceBackend::kHost
                                                                                               : ForceBackend::kDevice;
  }
  if (backend_ == ForceBackend::kHost) {
    if (!host_readable) {
      throw Error(ErrorCode::kDeviceLimit, "the host force path needs the volume in host-visible memory; " +
                                               engine.device().name + " keeps it in device-only memory");
    }
    if (!whole_voxel_writes) {
      throw Error(ErrorCode::kDeviceLimit,
                  "ForceQueryOptions::backend = host needs shaderInt64 for a float32 volume: the host path reads "
                  "each (tsdf, weight) pair as one 64-bit word, and only integrate.comp's shaderInt64 build writes "
                  "it as one; " +
                      engine.device().name +
                      " runs without shaderInt64 (absent, or EngineOptions::use_shader_int64 = false). Use "
                      "ForceBackend::kDevice or VoxelStorage::kCompact16");
    }
    for (const auto& b : slabs) host_slabs_.push_back(b.mapped());
    return;
  }
  check_force_limits(engine);
  impl_ = std::make_unique<Impl>(engine.impl(), const_cast<TsdfVolume&>(volume).impl(), volume.config().storage);
}

ForceQuery::~ForceQuery() = default;

std::vector<ForceResult> ForceQuery::compute(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params) {
  std::vector<ForceResult> out(p_cp_W.size());
  compute(p_cp_W, params, out);
  return out;
}

QueriedMap ForceQuery::compute(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params,
                               std::span<ForceResult> out) {
  validate(params);
  if (p_cp_W.size() > kMaxControlPoints) {
    throw Error(ErrorCode::kInvalidArgument,
                std::to_string(p_cp_W.size()) +
                    " control points exceed kMaxControlPoints = " + std::to_string(kMaxControlPoints));
  }
  for (size_t i = 0; i < p_cp_W.size(); ++i) {
    if (!p_cp_W[i].allFinite()) {
      throw Error(ErrorCode::kInvalidArgument, "control point " + std::to_string(i) + " is not finite");
    }
  }
  if (out.size() != p_cp_W.size()) {
    throw Error(ErrorCode::kInvalidArgument, "ForceQuery::compute: " + std::to_string(out.size()) + " results for " +
                                                 std::to_string(p_cp_W.size()) + " points");
  }
  // The map state before the first voxel is read; the generation again after the last one
  // (acquire fence: the voxel loads before it cannot move after it).
  QueriedMap seen;
  seen.state = volume_.map_state();
  const auto held = [&] {
    std::atomic_thread_fence(std::memory_order_acquire);
    seen.consistent = !seen.state.changing() && volume_.generation() == seen.state.generation;
    return seen;
  };
  if (p_cp_W.empty()) return held();
  if (backend_ == ForceBackend::kHost) {
    last_gpu_ms_ = -1.0;
    compute_forces_from_slabs(volume_.config(), host_slabs_, volume_.layout().planes_per_slab, p_cp_W, params, out,
                              host_workspace_);
    return held();
  }
  Impl& impl = *impl_;
  const VolumeConfig& config = volume_.config();

  // Upload: points, and the 1-D kernels (eq. 11–12) when n or σ changed.
  auto* points = static_cast<float*>(impl.points.mapped());
  for (size_t i = 0; i < p_cp_W.size(); ++i) {
    for (int a = 0; a < 3; ++a) points[4 * i + size_t(a)] = static_cast<float>(p_cp_W[i][a]);
    points[4 * i + 3] = 0.0f;
  }
  if (!impl.kernels_valid || impl.kernel_params.n != params.n ||
      impl.kernel_params.sigma_samples != params.sigma_samples) {
    const auto k = smoothing_kernel_1d(params.n, params.sigma_samples);
    const auto dk = derivative_kernel_1d(params.n, params.sigma_samples);
    auto* dst = static_cast<float*>(impl.kernels.mapped());
    std::memset(dst, 0, impl.kernels.size());
    for (size_t j = 0; j < k.size(); ++j) {
      dst[j] = static_cast<float>(k[j]);
      dst[gpu::kForceMaxN + j] = static_cast<float>(dk[j]);
    }
    impl.kernel_params = params;
    impl.kernels_valid = true;
  }

  const gpu::ForcePush push = pack_push(config, volume_.layout().planes_per_slab, p_cp_W.size(), params);

  impl.commands.run([&](const vk::raii::CommandBuffer& cmd) {
    // Integration/clear writes of the volume and host writes of points → this pass's reads.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eTransfer,
                              vk::AccessFlagBits::eShaderWrite | vk::AccessFlagBits::eTransferWrite,
                              vk::PipelineStageFlagBits::eComputeShader, vk::AccessFlagBits::eShaderRead);
    impl.timer.begin(cmd);
    cmd.bindPipeline(vk::PipelineBindPoint::eCompute, *impl.pipeline.pipeline());
    cmd.bindDescriptorSets(vk::PipelineBindPoint::eCompute, *impl.pipeline.layout(), 0, *impl.set, {});
    cmd.pushConstants<gpu::ForcePush>(*impl.pipeline.layout(), vk::ShaderStageFlagBits::eCompute, 0, push);
    cmd.dispatch(static_cast<uint32_t>(p_cp_W.size()), 1, 1);  // one workgroup per control point
    impl.timer.end(cmd);
    // Shader writes of the results → host reads of the mapped buffer.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader, vk::AccessFlagBits::eShaderWrite,
                              vk::PipelineStageFlagBits::eHost, vk::AccessFlagBits::eHostRead);
  });
  if (const std::optional<double> gpu_s = impl.timer.elapsed_s()) last_gpu_ms_ = *gpu_s * 1e3;

  const auto* gpu_results = static_cast<const gpu::ForceResultGpu*>(impl.results.mapped());
  for (size_t i = 0; i < out.size(); ++i) out[i] = unpack_result(gpu_results[i]);
  return held();
}

QueriedMap ForceQuery::read_voxels(std::span<const std::array<int64_t, 3>> ijk, std::span<VoxelSample> out) {
  if (backend_ != ForceBackend::kHost) {
    throw Error(ErrorCode::kDeviceLimit,
                "ForceQuery::read_voxels reads the volume's memory in place: it needs the "
                "host backend (ForceBackend::kHost), this query runs on the device");
  }
  QueriedMap seen;
  seen.state = volume_.map_state();
  read_voxels_from_slabs(volume_.config(), host_slabs_, volume_.layout().planes_per_slab, ijk, out);
  std::atomic_thread_fence(std::memory_order_acquire);
  seen.consistent = !seen.state.changing() && volume_.generation() == seen.state.generation;
  return seen;
}

ForceQueryResult ForceQuery::query(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params,
                                   const Eigen::Matrix4d& T_W_R, double f_max) {
  // Validate the wrench inputs before running anything, so a bad pose or f_max changes nothing.
  validate_pose(T_W_R);
  if (!std::isfinite(f_max) || f_max <= 0) {
    throw Error(ErrorCode::kInvalidArgument, "wrench f_max must be finite and > 0");
  }
  ForceQueryResult r;
  r.points.resize(p_cp_W.size());
  const QueriedMap seen = compute(p_cp_W, params, r.points);
  r.wrench = combine_wrench(r.points, p_cp_W, T_W_R, f_max, params.wrench_mean);
  r.gpu_ms = last_gpu_ms_;
  r.map_state = seen.state;
  r.consistent = seen.consistent;
  return r;
}

}  // namespace forcefield
