// The volume's GPU resources: layout planning, allocation, reset, readback and upload.
#include "forcefield/tsdf_volume.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <sstream>
#include <thread>

#include "forcefield/error.h"
#include "forcefield/host_memory.h"
#include "forcefield/parallel_for.h"
#include "forcefield/validation.h"
#include "forcefield/voxel_codec.h"
#include "gpu/tsdf_volume_impl.h"
#include "shared_types.h"

namespace forcefield {
namespace {

using vk_detail::Buffer;
using vk_detail::MemoryUse;

uint64_t bytes_per_voxel(VoxelStorage storage) {
  return storage == VoxelStorage::kCompact16 ? sizeof(uint32_t) : 2 * sizeof(float);
}

constexpr uint64_t kReadbackChunkBytes = 64ull << 20;  // staging buffer for readback: 64 MiB
constexpr uint64_t kMaxPlanesPerSlab = 4096;

std::string mib(uint64_t bytes) {
  std::ostringstream os;
  os.precision(1);
  os << std::fixed << static_cast<double>(bytes) / (1024.0 * 1024.0) << " MiB";
  return os.str();
}

}  // namespace

VolumeLayout plan_volume_layout(const VolumeConfig& config, const DeviceLimits& limits) {
  validate(config);
  for (int a = 0; a < 3; ++a) {
    // cull.comp's work-list entries hold each block coordinate in 10 bits (shared_types.h).
    if ((config.dims[a] + gpu::kBlockEdge - 1) / gpu::kBlockEdge > gpu::kMaxBlocksPerAxis) {
      throw Error("volume axis " + std::to_string(a) + " has " + std::to_string(config.dims[a]) +
                      " voxels; the GPU engine supports at most " +
                      std::to_string(gpu::kMaxBlocksPerAxis * gpu::kBlockEdge),
                  DeviceLimitInfo{"voxels per axis (work-list block coordinates)",
                                  uint64_t{gpu::kMaxBlocksPerAxis} * gpu::kBlockEdge,
                                  static_cast<uint64_t>(config.dims[a]), "voxels"});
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
      throw Error("volume dim " + std::to_string(config.dims[a]) + " exceeds 2^20 voxels",
                  DeviceLimitInfo{"voxels per axis (32-bit indices)", uint64_t{1} << 20,
                                  static_cast<uint64_t>(config.dims[a]), "voxels"});
    }
  }
  const uint64_t slab_limit =
      std::min({limits.max_storage_buffer_range, limits.max_memory_allocation_size, limits.max_buffer_size});
  if (layout.plane_bytes > slab_limit) {
    throw Error("one x-plane of " + std::to_string(ny) + "x" + std::to_string(nz) + " voxels needs " +
                    mib(layout.plane_bytes) + " but one storage-buffer binding/allocation may cover at most " +
                    mib(slab_limit) + " (maxStorageBufferRange " + mib(limits.max_storage_buffer_range) +
                    ", maxMemoryAllocationSize " + mib(limits.max_memory_allocation_size) + ")",
                DeviceLimitInfo{"maxStorageBufferRange", slab_limit, layout.plane_bytes, "bytes"});
  }
  // At most kMaxPlanesPerSlab planes: integrate.comp walks a slab's planes in one loop, and
  // llvmpipe silently stops loops after a fixed iteration count (see force.comp).
  layout.planes_per_slab =
      static_cast<int64_t>(std::min<uint64_t>({slab_limit / layout.plane_bytes, nx, kMaxPlanesPerSlab}));
  layout.slab_count = (config.dims[0] + layout.planes_per_slab - 1) / layout.planes_per_slab;
  layout.slab_bytes = static_cast<uint64_t>(layout.planes_per_slab) * layout.plane_bytes;
  if (layout.slab_count > kMaxVolumeSlabs) {
    throw Error("volume of " + mib(layout.total_bytes) + " needs " + std::to_string(layout.slab_count) +
                    " slabs of at most " + mib(slab_limit) + " (maxStorageBufferRange), more than the " +
                    std::to_string(kMaxVolumeSlabs) + " a pass can bind",
                DeviceLimitInfo{"slabs a pass can bind (kMaxVolumeSlabs)", uint64_t{kMaxVolumeSlabs},
                                static_cast<uint64_t>(layout.slab_count), "slabs"});
  }
  if (limits.device_local_heap_bytes > 0 && layout.total_bytes > limits.device_local_heap_bytes) {
    throw Error("volume needs " + mib(layout.total_bytes) + " but the largest device-local memory heap has " +
                    mib(limits.device_local_heap_bytes),
                DeviceLimitInfo{"device-local heap size", limits.device_local_heap_bytes, layout.total_bytes, "bytes"});
  }
  return layout;
}

TsdfVolume::Impl::Impl(vk_detail::EngineImpl& e, const VolumeConfig& config, const VolumeLayout& layout)
    : engine(e), commands(e) {
  const int64_t nx = config.dims[0];
  vk_detail::vk_call("allocate volume", [&] {
    for (int64_t s = 0; s < layout.slab_count; ++s) {
      const int64_t planes = std::min(layout.planes_per_slab, nx - s * layout.planes_per_slab);
      slabs.emplace_back(e, static_cast<uint64_t>(planes) * layout.plane_bytes,
                         vk::BufferUsageFlagBits::eStorageBuffer | vk::BufferUsageFlagBits::eUniformTexelBuffer |
                             vk::BufferUsageFlagBits::eTransferSrc | vk::BufferUsageFlagBits::eTransferDst,
                         MemoryUse::kDeviceLocal);
      // On a CPU device (lavapipe) the slab is host memory, mapped: huge pages make its first
      // touch (the clear below) 10-50x cheaper (host_memory.h). A GPU's mapping is not anonymous
      // memory, and the advice is then refused, harmlessly.
      if (e.info.type == DeviceType::kCpu && slabs.back().mapped() != nullptr) {
        (void)advise_huge_pages(slabs.back().mapped(), slabs.back().size());
      }
    }
  });
  host_mapped = std::all_of(slabs.begin(), slabs.end(), [](const Buffer& b) { return b.mapped() != nullptr; });
}

namespace {

/// Host threads for a copy of `bytes`: one below 16 MiB (starting threads costs more), else up to
/// 8. A first touch of fresh memory (page faults) and the copy itself both scale with them.
int copy_threads(uint64_t bytes) { return bytes < (uint64_t{16} << 20) ? 1 : parallel_threads(8); }

}  // namespace

void TsdfVolume::Impl::wait_for_integrators() const {
  for (ProjectiveIntegrator* integrator : integrators) integrator->wait_idle();
}

vk_detail::Buffer& TsdfVolume::Impl::staging_for(uint64_t bytes) {
  if (!staging || staging->size() < bytes) {
    staging.reset();
    staging.emplace(engine, bytes, vk::BufferUsageFlagBits::eTransferSrc | vk::BufferUsageFlagBits::eTransferDst,
                    MemoryUse::kHostVisible);
  }
  return *staging;
}

TsdfVolume::TsdfVolume(Engine& engine, const VolumeConfig& config)
    : config_(config), layout_(plan_volume_layout(config, engine.device().limits)) {
  impl_ = std::make_unique<Impl>(engine.impl(), config_, layout_);
  // generation 0: nobody can have read the volume yet. Host-mapped slabs are cleared by the host
  // on every core: the first touch of fresh memory is the cost here (host_memory.h), and a
  // device fill runs on one thread of a CPU driver. Host writes to coherent memory are visible to
  // every later submission (vkQueueSubmit's host-write ordering), so no barrier is needed.
  if (impl_->host_mapped) {
    const uint64_t chunk = uint64_t{16} << 20;
    std::vector<std::pair<void*, uint64_t>> pieces;
    for (const auto& slab : impl_->slabs) {
      for (uint64_t offset = 0; offset < slab.size(); offset += chunk) {
        pieces.emplace_back(static_cast<char*>(slab.mapped()) + offset, std::min(chunk, slab.size() - offset));
      }
    }
    parallel_for_chunks(0, static_cast<int64_t>(pieces.size()), copy_threads(layout_.total_bytes),
                        [&](int64_t begin, int64_t end, int) {
                          for (int64_t p = begin; p < end; ++p) {
                            std::memset(pieces[size_t(p)].first, 0, pieces[size_t(p)].second);
                          }
                        });
  } else {
    clear_slabs();
  }
}

TsdfVolume::~TsdfVolume() = default;

// The map state's seqlock. Writers: the owner thread only (frame completion, reset, write), so
// seq_ needs no read-modify-write. Write: seq odd, release fence, the fields, seq even (release).
// Read: seq (acquire), the fields, acquire fence, seq again; equal and even = a consistent copy.
namespace {
template <typename Fields>
void seqlock_write(std::atomic<uint64_t>& seq, Fields&& write_fields) {
  const uint64_t s = seq.load(std::memory_order_relaxed);
  seq.store(s + 1, std::memory_order_relaxed);
  std::atomic_thread_fence(std::memory_order_release);
  write_fields();
  seq.store(s + 2, std::memory_order_release);
}
}  // namespace

void TsdfVolume::publish_frame(const FrameStamp& stamp) {
  seqlock_write(seq_, [&] {
    frames_.store(frames_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
    newest_id_.store(stamp.id, std::memory_order_relaxed);
    newest_stamp_ns_.store(stamp.stamp_ns, std::memory_order_relaxed);
    newest_camera_id_.store(stamp.camera_id, std::memory_order_relaxed);
  });
}

void TsdfVolume::begin_change() {
  seqlock_write(seq_,
                [&] { generation_.store(generation_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed); });
  // The generation is odd before any voxel changes: the caller's submit hands the change to the
  // device through the driver's synchronisation (a release after this store), so a query that
  // reads a changed voxel and then the generation (acquire fence between) reads the odd or a later
  // one. The fence keeps this store ahead of everything this thread does next.
  std::atomic_thread_fence(std::memory_order_seq_cst);
}

void TsdfVolume::end_change(bool cleared) {
  seqlock_write(seq_, [&] {
    if (cleared) {
      frames_.store(0, std::memory_order_relaxed);
      newest_id_.store(-1, std::memory_order_relaxed);
      newest_stamp_ns_.store(-1, std::memory_order_relaxed);
      newest_camera_id_.store(-1, std::memory_order_relaxed);
    }
    generation_.store(generation_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
  });
}

MapState TsdfVolume::map_state() const {
  MapState state;
  for (int attempt = 0; attempt < kMapStateTries; ++attempt) {
    const uint64_t s0 = seq_.load(std::memory_order_acquire);
    state.frames = frames_.load(std::memory_order_relaxed);
    state.newest.id = newest_id_.load(std::memory_order_relaxed);
    state.newest.stamp_ns = newest_stamp_ns_.load(std::memory_order_relaxed);
    state.newest.camera_id = newest_camera_id_.load(std::memory_order_relaxed);
    state.generation = generation_.load(std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_acquire);
    if ((s0 & 1u) == 0 && seq_.load(std::memory_order_relaxed) == s0) return state;
    if (attempt >= 4) std::this_thread::yield();  // the writer was descheduled mid-update
  }
  state.generation |= 1u;  // no stable copy: report "changing" (see the header)
  return state;
}

void TsdfVolume::reset() {
  impl_->wait_for_integrators();  // frames in flight land (and are counted) before the clear
  begin_change();
  // Whatever happens below, the generation is even again afterwards (a failed clear leaves the
  // voxels undefined, and every query that overlapped it is flagged).
  struct EndChange {
    TsdfVolume& v;
    ~EndChange() { v.end_change(true); }
  } end{*this};
  clear_slabs();
}

void TsdfVolume::clear_slabs() {
  impl_->commands.run([&](const vk::raii::CommandBuffer& cmd) {
    // Earlier shader reads/writes and transfers of the volume → the fill below.
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eComputeShader | vk::PipelineStageFlagBits::eTransfer,
                              vk::AccessFlagBits::eShaderRead | vk::AccessFlagBits::eShaderWrite |
                                  vk::AccessFlagBits::eTransferRead | vk::AccessFlagBits::eTransferWrite,
                              vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite);
    // All-zero bits = (tsdf 0.0, weight 0.0): weight 0 marks unobserved; tsdf is ignored there.
    for (const auto& slab : impl_->slabs) cmd.fillBuffer(*slab.buffer(), 0, VK_WHOLE_SIZE, 0u);
    // The fill → host reads of mapped slabs (read(), the host force path).
    vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite,
                              vk::PipelineStageFlagBits::eHost, vk::AccessFlagBits::eHostRead);
  });
}

VolumeData TsdfVolume::read(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims) const {
  validate_box(config_, origin, dims);
  Impl& impl = *impl_;
  VolumeData out = VolumeData::box(origin, dims);
  const uint64_t voxel_bytes = layout_.bytes_per_voxel;
  const uint64_t row_bytes = static_cast<uint64_t>(dims[2]) * voxel_bytes;  // contiguous along k
  const uint64_t box_plane_bytes = row_bytes * static_cast<uint64_t>(dims[1]);
  const uint64_t chunk_bytes = std::max(kReadbackChunkBytes, box_plane_bytes);
  impl.wait_for_integrators();  // the readback shows every submitted frame
  const float mu_m = static_cast<float>(config_.truncation_distance_m);
  if (impl.host_mapped) {
    // Straight from the mapped slabs: every write to them (integration, fill, upload) ended with
    // a barrier to host reads before its fence, which has been waited for. Plane by plane, rows
    // contiguous along k, on several threads (a 512³ volume is 1 GiB).
    parallel_for_chunks(
        0, dims[0], copy_threads(box_plane_bytes * static_cast<uint64_t>(dims[0])),
        [&](int64_t begin, int64_t end, int) {
          for (int64_t p = begin; p < end; ++p) {
            const int64_t i = origin[0] + p;
            const auto slab = static_cast<size_t>(i / layout_.planes_per_slab);
            const int64_t local_i = i - static_cast<int64_t>(slab) * layout_.planes_per_slab;
            const char* base = static_cast<const char*>(impl.slabs[slab].mapped());
            for (int64_t j = 0; j < dims[1]; ++j) {
              const int64_t first = (local_i * config_.dims[1] + origin[1] + j) * config_.dims[2] + origin[2];
              const size_t dst = static_cast<size_t>((p * dims[1] + j) * dims[2]);
              const char* row = base + static_cast<uint64_t>(first) * voxel_bytes;
              if (config_.storage == VoxelStorage::kCompact16) {
                const auto* src = reinterpret_cast<const uint32_t*>(row);
                for (int64_t k = 0; k < dims[2]; ++k) {
                  codec::decode_voxel16(src[k], mu_m, out.tsdf_m[dst + size_t(k)], out.weight[dst + size_t(k)]);
                }
              } else {
                const auto* src = reinterpret_cast<const float*>(row);
                for (int64_t k = 0; k < dims[2]; ++k) {
                  const float weight = src[2 * k + 1];
                  out.tsdf_m[dst + size_t(k)] = weight > 0.0f ? src[2 * k] : mu_m;
                  out.weight[dst + size_t(k)] = weight;
                }
              }
            }
          }
        });
    return out;
  }
  const uint64_t staging_bytes = std::min<uint64_t>(chunk_bytes, box_plane_bytes * static_cast<uint64_t>(dims[0]));
  const Buffer& staging = impl.staging_for(staging_bytes);
  const int64_t planes_per_chunk = static_cast<int64_t>(staging_bytes / box_plane_bytes);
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
        std::vector<vk::BufferCopy>& regions = impl.regions;
        regions.clear();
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
  impl_->wait_for_integrators();  // the upload lands after every submitted frame
  begin_change();
  struct EndChange {
    TsdfVolume& v;
    ~EndChange() { v.end_change(false); }
  } end{*this};
  Impl& impl = *impl_;
  const uint64_t voxel_bytes = layout_.bytes_per_voxel;
  const uint64_t row_bytes = static_cast<uint64_t>(data.dims[2]) * voxel_bytes;
  const uint64_t box_plane_bytes = row_bytes * static_cast<uint64_t>(data.dims[1]);
  const uint64_t staging_bytes = std::min<uint64_t>(std::max(kReadbackChunkBytes, box_plane_bytes),
                                                    box_plane_bytes * static_cast<uint64_t>(data.dims[0]));
  const Buffer& staging = impl.staging_for(staging_bytes);
  const int64_t planes_per_chunk = static_cast<int64_t>(staging_bytes / box_plane_bytes);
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
        std::vector<vk::BufferCopy>& regions = impl.regions;
        regions.clear();
        for (int64_t j = 0; j < data.dims[1]; ++j) {
          const int64_t first = (local_i * config_.dims[1] + data.origin[1] + j) * config_.dims[2] + data.origin[2];
          regions.emplace_back(src_offset + static_cast<uint64_t>(j) * row_bytes,
                               static_cast<uint64_t>(first) * voxel_bytes, row_bytes);
        }
        cmd.copyBuffer(*staging.buffer(), *impl.slabs[slab].buffer(), regions);
        src_offset += box_plane_bytes;
      }
      // The upload → host reads of mapped slabs (read(), the host force path).
      vk_detail::memory_barrier(cmd, vk::PipelineStageFlagBits::eTransfer, vk::AccessFlagBits::eTransferWrite,
                                vk::PipelineStageFlagBits::eHost, vk::AccessFlagBits::eHostRead);
    });
  }
}

VolumeData TsdfVolume::read_all() const { return read({0, 0, 0}, config_.dims); }

}  // namespace forcefield
