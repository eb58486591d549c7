// Structs and constants the GPU reads, compiled by both GLSL (glslangValidator) and C++.
// Every push-constant struct must stay ≤ 128 bytes (the Vulkan minimum for
// maxPushConstantsSize); the C++ side static_asserts it.
#ifndef FORCEFIELD_SHARED_TYPES_H
#define FORCEFIELD_SHARED_TYPES_H

#ifdef __cplusplus
#include <cstdint>
namespace forcefield::gpu {
using uint = uint32_t;
struct vec4 { float x, y, z, w; };
struct uvec4 { uint32_t x, y, z, w; };
#define FF_CONST inline constexpr uint32_t
#else
#define FF_CONST const uint
#endif

// --- integrate.comp ---------------------------------------------------------------------------
// One invocation per (k, j) column of a slab, walking the slab's x-planes; local size along k so
// neighbouring invocations touch neighbouring voxels (k is the fastest-varying index).
FF_CONST kIntegrateLocalSizeX = 64;
FF_CONST kIntegrateBindingDepth = 0;   // float depth_m[width*height], 0 = invalid
FF_CONST kIntegrateBindingVoxels = 1;  // vec2 voxels[] of one slab: (tsdf_m, weight)

FF_CONST kMergeAverage = 0;
FF_CONST kMergeMinimum = 1;
FF_CONST kMergeExp = 2;

struct IntegratePush {
  vec4 T_C_W_row0;        // rows of the world → camera transform (rotation | translation)
  vec4 T_C_W_row1;
  vec4 T_C_W_row2;
  vec4 intrinsics;        // fx, fy, cx, cy in pixels
  vec4 min_corner_voxel;  // xyz: world min corner of voxel [0,0,0] (m); w: voxel size (m)
  uvec4 dims_first_i;     // nx, ny, nz, first x-plane of this slab
  uvec4 image_planes_merge;  // width, height, x-planes in this slab, merge scheme
  vec4 params;            // μ (m), exp n, max weight (0 = none), unused
};

#ifdef __cplusplus
static_assert(sizeof(IntegratePush) <= 128, "push constants must fit the Vulkan minimum");
}  // namespace forcefield::gpu
#endif

#undef FF_CONST
#endif  // FORCEFIELD_SHARED_TYPES_H
