#pragma once
// Private: the GPU resources of a TsdfVolume, shared with the passes that bind the volume
// (ProjectiveIntegrator writes the slabs, ForceQuery reads them).
#include <vector>

#include "forcefield/tsdf_volume.h"
#include "vk/buffer.h"
#include "vk/commands.h"

namespace forcefield {

struct TsdfVolume::Impl {
  using Buffer = vk_detail::Buffer;
  vk_detail::EngineImpl& engine;
  std::vector<Buffer> slabs;           // slab s holds x-planes [s·planes_per_slab, …) (VolumeLayout)
  vk_detail::CommandContext commands;  // reset, read, write

  Impl(vk_detail::EngineImpl& e, const VolumeConfig& config, const VolumeLayout& layout);
};

}  // namespace forcefield
