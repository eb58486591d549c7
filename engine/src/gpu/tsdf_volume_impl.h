#pragma once
// Private: the GPU resources of a TsdfVolume, shared with the passes that bind the volume
// (ProjectiveIntegrator writes the slabs, ForceQuery reads them).
#include <optional>
#include <vector>

#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "vk/buffer.h"
#include "vk/commands.h"

namespace forcefield {

struct TsdfVolume::Impl {
  using Buffer = vk_detail::Buffer;
  vk_detail::EngineImpl& engine;
  std::vector<Buffer> slabs;           // slab s holds x-planes [s·planes_per_slab, …) (VolumeLayout)
  vk_detail::CommandContext commands;  // reset, read, write
  /// read() and write()'s host-visible staging buffer, grown when a call needs more, else reused.
  std::optional<Buffer> staging;
  std::vector<vk::BufferCopy> regions;  // one copy's regions, reused
  /// The integrators bound to this volume (they register themselves): read, write and reset
  /// wait for their frames in flight first, so the volume's own copies and clears follow every
  /// submitted frame and the map state counts those frames before a reset clears it.
  std::vector<ProjectiveIntegrator*> integrators;
  /// Every slab is host-visible, coherent and mapped (a CPU device such as lavapipe, or a GPU with
  /// unified memory): read() then copies straight from the slabs, without a device copy into the
  /// staging buffer, and the constructor clears them on the host.
  bool host_mapped = false;

  Impl(vk_detail::EngineImpl& e, const VolumeConfig& config, const VolumeLayout& layout);
  void wait_for_integrators() const;
  /// The staging buffer, at least `bytes` large (grow-only).
  Buffer& staging_for(uint64_t bytes);
};

}  // namespace forcefield
