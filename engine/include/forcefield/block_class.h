#pragma once
// The classes of 8³ voxel blocks that the block classification before integration assigns
// (shaders/cull.comp on the GPU, CpuBlockCuller on the CPU), and the constants both use.
// Thread safety: constants and a value type; any thread.

#include <cstdint>

namespace forcefield {

/// Voxels per block edge (shared_types.h's kBlockEdge; the GPU side static_asserts they agree).
inline constexpr int64_t kBlockEdgeVoxels = 8;

/// Safety margin of the block classes on camera depths (metres), far above float rounding of
/// metre-scale coordinates (~1e-7 m): a block is culled only when it is clear by this much.
inline constexpr double kCullMarginM = 1e-4;

/// Values equal shared_types.h's kBlockSkip / kBlockFree / kBlockGeneral (static_asserted).
enum class BlockClass : uint32_t {
  kSkip = 0,     // the frame cannot change any voxel of the block
  kFree = 1,     // every voxel is in the image, sees valid depth and is ≥ μ in front of it: f = +μ
  kGeneral = 2,  // every voxel takes the per-voxel projection
};

/// Blocks along an axis of dims_voxels voxels (the last one may be cut short by the volume edge).
inline int64_t blocks_along(int64_t dims_voxels) { return (dims_voxels + kBlockEdgeVoxels - 1) / kBlockEdgeVoxels; }

}  // namespace forcefield
