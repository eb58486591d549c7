#pragma once
// Private: the block classification pass (shaders/cull.comp) — its pipeline, one descriptor set
// per ring slot of the integrator (each slot has its own depth pyramid) and the per-block class
// buffer. ProjectiveIntegrator owns the work lists and dispatch arguments it appends to and
// records it into its command buffers. CPU twin: CpuBlockCuller.
// Thread safety: not thread-safe; one thread at a time per object (its integrator's).
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "forcefield/block_class.h"
#include "forcefield/camera.h"
#include "forcefield/volume_config.h"
#include "shared_types.h"
#include "vk/buffer.h"
#include "vk/pipeline.h"

namespace forcefield {

class BlockCuller {
 public:
  /// `sets` descriptor sets, one per ring slot of the integrator.
  BlockCuller(vk_detail::EngineImpl& engine, const VolumeConfig& config, uint32_t sets);

  /// Points descriptor set `set` at a slot's depth pyramid (tiles) and the integrator's work
  /// lists and dispatch arguments (shared_types.h's kCullBinding*). The set must not be in use
  /// by a pending command buffer.
  void bind(uint32_t set, const vk_detail::Buffer& tiles, const vk_detail::Buffer& lists,
            const vk_detail::Buffer& args);

  /// cull.comp's push constants for a frame: T_C_W world → camera (metres), K (pixels), the
  /// pyramid's level count, the volume's planes per slab and the entries per work list;
  /// hidden_decay: keep the blocks behind the robot (the tile buffer's hidden-from pyramid).
  gpu::CullPush push(const Eigen::Matrix4d& T_C_W, const Intrinsics& K, uint32_t pyramid_levels,
                     uint32_t planes_per_slab, uint32_t list_capacity, bool enabled, bool hidden_decay) const;

  /// Records the pass. The caller resets the work lists and dispatch arguments before it and
  /// puts a barrier after it (the integrator reads both).
  void record(const vk::raii::CommandBuffer& cmd, uint32_t set, const gpu::CullPush& push) const;

  uint64_t block_count() const { return block_count_; }
  /// The last pass's class per block (kBlockSkip / kBlockFree / kBlockGeneral), or nullptr
  /// where the buffer is not host-visible.
  const uint32_t* mapped_classes() const { return static_cast<const uint32_t*>(blocks_.mapped()); }

 private:
  VolumeConfig config_;
  uint64_t block_count_;
  vk_detail::EngineImpl& engine_;
  vk_detail::Buffer blocks_;  // uint class per 8³ block, written by cull.comp
  vk_detail::ComputePipeline pipeline_;
  vk::raii::DescriptorPool pool_{nullptr};
  std::vector<vk::raii::DescriptorSet> sets_;  // after the pool: freed first
};

}  // namespace forcefield
