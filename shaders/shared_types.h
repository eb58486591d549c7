// Structs and constants the GPU reads, compiled by both GLSL (glslangValidator) and C++.
// Every push-constant struct must stay ≤ 128 bytes (the Vulkan minimum for
// maxPushConstantsSize); the C++ side static_asserts it.
#ifndef FORCEFIELD_SHARED_TYPES_H
#define FORCEFIELD_SHARED_TYPES_H

#ifdef __cplusplus
#include <cstddef>
#include <cstdint>
namespace forcefield::gpu {
using uint = uint32_t;
// std430 aligns a vec4 / uvec4 member to 16 bytes; so does C++ with these.
struct alignas(16) vec4 {
  float x, y, z, w;
};
struct alignas(16) uvec4 {
  uint32_t x, y, z, w;
};
#define FF_CONST inline constexpr uint32_t
#else
#define FF_CONST const uint
#endif

// --- cull.comp + integrate.comp ----------------------------------------------------------------
// Integration runs in two passes. cull.comp classifies each block of kBlockEdge³ voxels against
// the frame (a min/max depth pyramid built on the host): skip (outside the frustum, no valid
// depth in its footprint, or more than μ behind the surface), free (wholly in the image, every
// footprint pixel valid, at least μ in front of the surface: every voxel's observation is +μ)
// or general. It appends every block that is not skipped to a work list of each slab the block
// overlaps — the slab's general list or its free list — and counts it in that list's indirect
// dispatch arguments. integrate.comp then runs once per list, specialised for it: skip blocks
// cost nothing, free blocks merge +μ without projecting, general blocks take the per-voxel
// projection. In a workgroup, invocation (quad, row, plane pair) owns kIntegrateQuad voxels
// consecutive along k — 16 bytes of compact16 storage — in kIntegratePlanesPerInvocation
// consecutive x-planes.
FF_CONST kBlockEdge = 8;   // voxels per block edge
FF_CONST kBlockShift = 3;  // log2(kBlockEdge)
FF_CONST kCullLocalSize = 64;
FF_CONST kIntegrateQuad = 4;  // voxels per invocation and plane, consecutive along k
FF_CONST kIntegrateQuadsPerRow = kBlockEdge / kIntegrateQuad;
FF_CONST kIntegrateLocalSize = 64;
FF_CONST kIntegratePlanesPerInvocation = kBlockEdge * kBlockEdge * kIntegrateQuadsPerRow / kIntegrateLocalSize;
FF_CONST kDepthTileBasePx = 8;  // pyramid level 0: 8 × 8 pixel tiles
FF_CONST kDepthTileBaseShift = 3;
// cull.comp reads the finest pyramid level whose tiles cover a block's footprint in at most
// (kCullTileSpan + 1)² tiles: one tile per footprint (span 1) lets a far larger area's minimum
// decide, which on wide views put a third more blocks on the per-voxel path (docs/architecture.md).
FF_CONST kCullTileSpan = 4;
FF_CONST kDepthPyramidMaxLevels = 12;
FF_CONST kBlockSkip = 0;
FF_CONST kBlockFree = 1;
FF_CONST kBlockGeneral = 2;
// A work-list entry: the block's coordinates, bx << 20 | by << 10 | bz (volumes are at most
// kMaxBlocksPerAxis blocks along each axis).
FF_CONST kBlockEntryShiftX = 20;
FF_CONST kBlockEntryShiftY = 10;
FF_CONST kBlockEntryMask = 0x3FFu;
FF_CONST kMaxBlocksPerAxis = 1024;
// Unused work-list slots hold this (the lists are filled with it before cull.comp).
FF_CONST kBlockEntryNone = 0xFFFFFFFFu;
// Work lists: two per slab, general (list 2s) and free (list 2s + 1).
FF_CONST kListsPerSlab = 2;
FF_CONST kListGeneral = 0;
FF_CONST kListFree = 1;
// On a CPU device integrate.comp runs this many workgroups per list, each looping over the list
// (a workgroup is costly to start there); on a GPU, one workgroup per entry (indirect dispatch).
FF_CONST kIntegrateCpuGroups = 256;
// Work-list capacity is a multiple of this many entries, so each list starts at a multiple of
// 256 bytes (every device's minStorageBufferOffsetAlignment).
FF_CONST kBlockListAlignEntries = 64;
// Indirect dispatch arguments: kDispatchArgsWords uints (x, y, z workgroups) per dispatch, two per
// list, kDispatchArgsStride words apart: (blocks listed, 1, 1), the one-workgroup-per-block launch
// of a GPU, then at kPersistentArgsOffset (min(blocks listed, kIntegrateCpuGroups), 1, 1), the
// persistent launch of a CPU device. cull.comp counts both: a workgroup costs about 0.7 µs to
// start on llvmpipe even with nothing to do, and a 512³ volume's 16 lists, most of them short or
// empty, paid 2.7 ms a frame for 256 workgroups each (docs/bench.md).
FF_CONST kDispatchArgsWords = 3;
FF_CONST kDispatchArgsStride = 6;
FF_CONST kPersistentArgsOffset = 3;
// integrate.comp's specialisation constants (constant_id): the merge scheme (kMerge*), whether
// nz is a multiple of kIntegrateQuad (rows 16-byte aligned), and which list it runs on.
FF_CONST kIntegrateSpecScheme = 0;
FF_CONST kIntegrateSpecAligned = 1;
FF_CONST kIntegrateSpecList = 2;
FF_CONST kIntegrateSpecTexelLoads = 3;  // kTexelLoads*: how voxels are read (kIntegrateBindingVoxelTexels)
FF_CONST kIntegrateSpecReadings = 4;    // kReading* bits: the paper-literal merge readings (VolumeConfig)
FF_CONST kIntegrateSpecHidden = 5;      // 1: the hidden decay's code (general lists, frames with it on)
// 1: forgetting's code (merge.glsl; frames with forgetting or the hidden decay on). With 0 the pass
// reads no forgetting rate and the compiler removes both rules: a CPU driver (llvmpipe) runs both
// sides of every branch, and without this the forgetting-off frame paid for them (docs/bench.md).
FF_CONST kIntegrateSpecForget = 6;
// Voxel loads in integrate.comp: through the storage buffer; through a texel view with one texel per
// voxel (R32_UINT compact16, R32G32_UINT float32); or, when rows are aligned (nz % kIntegrateQuad ==
// 0), one R32G32B32A32_UINT texel per quad (compact16) or per two voxels (float32).
FF_CONST kTexelLoadsNone = 0;
FF_CONST kTexelLoadsVoxel = 1;
FF_CONST kTexelLoadsQuad = 2;

FF_CONST kIntegrateBindingDepth = 0;   // uniform texel buffer, R32_SFLOAT depth (m), 0 = invalid
FF_CONST kIntegrateBindingVoxels = 1;  // one slab: vec2 (tsdf_m, weight) or uint (compact16)
FF_CONST kIntegrateBindingList = 2;    // the work list this dispatch runs on
// The same slab as kIntegrateBindingVoxels, seen as a uniform texel buffer for loads, the bits
// unchanged: R32G32B32A32_UINT on aligned rows (kTexelLoadsQuad), else one texel per voxel,
// R32G32_UINT (float32: tsdf and weight bits) or R32_UINT (compact16).
FF_CONST kIntegrateBindingVoxelTexels = 3;
FF_CONST kIntegrateBindingArgs = 4;  // every list's dispatch arguments (cull.comp's counts)
// The frame's tile buffer (depth_pyramid.h's integration_tile_floats): the depth pyramid (cull.comp's),
// the free-to pyramid (forgetting), the hidden-from pyramid (the hidden decay; its min channel: the
// nearest robot depth per tile, kNoRobotDepthM where none), then vec2(1 − λ_h, 0), then the
// "came" header (kCameHeaderFloats) and the camera's previous free-to image (forgetting).
FF_CONST kIntegrateBindingTiles = 5;
// The "came" rule's header (IntegrationParams::forget_came, depth_pyramid.h's CameReference): floats
// 0–11 T_R_C (the current camera → the same camera at its previous frame), row-major 3 × 4; 12–15
// that frame's intrinsics (fx, fy, cx, cy); 16 the mode (kCameMode*, as a float); 17 the depth
// margin (kCameMarginVoxels voxels, metres); 18 the window (± pixels, as a float: 0 for a camera
// that has not moved, else kCameWindowPx; depth_pyramid.h); 19 zero. The previous frame's
// free-to image follows (W·H floats, row-major, this frame's size).
FF_CONST kCameHeaderFloats = 20;
FF_CONST kCameModeNever = 0;        // no previous frame of this camera: no "came"
FF_CONST kCameModeAlways = 1;       // ForgetCame::kAlways
FF_CONST kCameModeSeenThrough = 2;  // ForgetCame::kSeenThrough with the previous frame's image

FF_CONST kCullBindingTiles = 0;   // vec2 (max depth, min depth with invalid = 0) per tile
FF_CONST kCullBindingBlocks = 1;  // uint class[] per block (ProjectiveIntegrator::last_block_classes)
FF_CONST kCullBindingLists = 2;   // every work list, list capacity entries each
FF_CONST kCullBindingArgs = 3;    // uint args[kDispatchArgsStride · lists]

// Mirror MergeScheme (volume_config.h); projective_integrator.cpp static_asserts they agree.
FF_CONST kMergeAverage = 0;
FF_CONST kMergeMinimum = 1;
FF_CONST kMergeExp = 2;
// Forgetting (docs/merging.md, "Forgetting"; IntegrationParams::forget_rate and
// forget_threshold_mu) travels in IntegratePush::image_planes_merge.w above the list index:
// bits 0–7 the list, bits 8–19 the rate λ as round(λ·kForgetRateOne) (0 = off, bit-identical to
// no forgetting), bits 20–31 the threshold δ/μ as round(δ/μ·kForgetThresholdOne). keep = 1 − λ =
// (kForgetRateOne − q)/kForgetRateOne is exact in float and double alike. A decayed weight below
// kForgetClearWeight drops the voxel's history.
FF_CONST kForgetListMask = 0xFFu;
FF_CONST kForgetRateShift = 8;
FF_CONST kForgetRateOne = 4096;  // 12 bits: λ ∈ [0, 4095/4096]
FF_CONST kForgetThresholdShift = 20;
FF_CONST kForgetThresholdOne = 2048;  // 12 bits: δ/μ ∈ [0, 4095/2048]
FF_CONST kForgetFieldMask = 0xFFFu;
FF_CONST kForgetClearWeight = 1;
FF_CONST kForgetFreeDivisor = 1024;  // free-only voxel: tsdf ≥ μ·(1 − 1/1024) (kForgetFreeFraction)
FF_CONST kFreeDiscTileSpan = 4;      // depth_pyramid.h's confidently_free()
// Bits of kIntegrateSpecReadings; projective_integrator.cpp maps VolumeConfig's fields onto them.
FF_CONST kReadingExpAsPrinted = 1;    // eq. 5 with the signed f: exp(−n·f/μ) (> 1 for f < 0)
FF_CONST kReadingFirstWeightOne = 2;  // eq. 3: the first observation of a voxel is stored with weight 1

struct IntegratePush {
  vec4 T_C_W_row0;  // rows of the world → camera transform (rotation | translation)
  vec4 T_C_W_row1;
  vec4 T_C_W_row2;
  vec4 intrinsics;           // fx, fy, cx, cy in pixels
  vec4 min_corner_voxel;     // xyz: world min corner of voxel [0,0,0] (m); w: voxel size (m)
  uvec4 dims_first_i;        // nx, ny, nz, first x-plane of this slab
  uvec4 image_planes_merge;  // width, height, x-planes in this slab, the list's index | forgetting
                             // (kForget* above; the merge scheme is a specialisation constant)
  vec4 params;               // μ (m), exp n, max weight (0 = none), exp(−n) (the free-space exp weight)
};

struct CullPush {
  vec4 T_C_W_row0;  // as IntegratePush
  vec4 T_C_W_row1;
  vec4 T_C_W_row2;
  vec4 intrinsics;
  vec4 min_corner_voxel;
  uvec4 dims_levels;  // nx, ny, nz, depth pyramid levels
  uvec4 image;        // width, height, planes per slab, work-list capacity per slab (entries)
  vec4 params;        // μ (m), safety margin (m), 1 = culling off (every block general), 1 = hidden decay on
};

#ifdef __cplusplus
// The std430 offsets GLSL gives each push-constant member, written out: a member added, removed
// or reordered on one side only (an #ifdef) or a changed type fails here, not on the device.
static_assert(offsetof(IntegratePush, T_C_W_row0) == 0 && offsetof(IntegratePush, T_C_W_row1) == 16 &&
                  offsetof(IntegratePush, T_C_W_row2) == 32 && offsetof(IntegratePush, intrinsics) == 48 &&
                  offsetof(IntegratePush, min_corner_voxel) == 64 && offsetof(IntegratePush, dims_first_i) == 80 &&
                  offsetof(IntegratePush, image_planes_merge) == 96 && offsetof(IntegratePush, params) == 112,
              "IntegratePush member offsets differ from its std430 layout");
static_assert(sizeof(IntegratePush) == 128, "IntegratePush has members beyond the listed ones");
static_assert(offsetof(CullPush, T_C_W_row0) == 0 && offsetof(CullPush, T_C_W_row1) == 16 &&
                  offsetof(CullPush, T_C_W_row2) == 32 && offsetof(CullPush, intrinsics) == 48 &&
                  offsetof(CullPush, min_corner_voxel) == 64 && offsetof(CullPush, dims_levels) == 80 &&
                  offsetof(CullPush, image) == 96 && offsetof(CullPush, params) == 112,
              "CullPush member offsets differ from its std430 layout");
static_assert(sizeof(CullPush) == 128, "CullPush has members beyond the listed ones");
#endif

// --- force.comp -------------------------------------------------------------------------------
// One workgroup per control point: its invocations gather the n³ neighbourhood into shared
// memory, complete it (wavefront fill or plane fit), reduce the gradient, and invocation 0
// writes the result. The constants mirror engine/include/forcefield/force.h; the C++ side asserts
// each mirror equal (engine/src/gpu/force_contract.h) and, below, the std430 offset of every
// field of ForcePush and ForceResultGpu, so a field added on one side only does not build.
FF_CONST kForceLocalSize = 64;
FF_CONST kForceMaxN = 15;                // kMaxNeighbourhoodSize
FF_CONST kForceMaxCells = 15 * 15 * 15;  // kMaxNeighbourhoodCells
FF_CONST kForceMaskWords = (kForceMaxCells + 31) / 32;
FF_CONST kForceMaxSlabs = 16;       // kMaxVolumeSlabs
FF_CONST kForceBindingPoints = 0;   // vec4 p_cp_W[] (xyz, metres)
FF_CONST kForceBindingResults = 1;  // ForceResultGpu results[]
FF_CONST kForceBindingKernels = 2;  // float k[kForceMaxN], dk[kForceMaxN] (eq. 11–12)
FF_CONST kForceBindingSlabs = 3;    // voxels[] per slab (voxel_codec.glsl), kForceMaxSlabs descriptors
// (Every binding is a storage buffer; force_contract.h's kForceBindings table says so for the host.)

FF_CONST kFillNearestSource = 0;
FF_CONST kFillMinArrival = 1;
FF_CONST kFillPlaneFit = 2;
FF_CONST kClampHard = 0;
FF_CONST kClampTanh = 1;
FF_CONST kDistanceTrilinear = 0;
FF_CONST kDistanceNearest = 1;

FF_CONST kStatusOk = 1u;
FF_CONST kStatusOutsideVolume = 2u;
FF_CONST kStatusInsufficientlyObserved = 4u;
FF_CONST kStatusInsideObject = 8u;
FF_CONST kStatusZeroGradient = 16u;
FF_CONST kStatusDistanceFallback = 32u;

struct ForcePush {
  vec4 min_corner_voxel;                // xyz: world min corner of voxel [0,0,0] (m); w: voxel size (m)
  uvec4 dims_planes;                    // nx, ny, nz, x-planes per slab
  uvec4 n_step_count_cells;             // n, step s, control points, observed cells needed (ceil(v·n³))
  uvec4 clamp_distance_fill_truncated;  // ForceClamp, DistanceSampling, FillRule, 0/1
  vec4 params;                          // F_max (1/m), truncation test |tsdf| ≥ this (m), min ‖∇C‖, pivot
  vec4 codec;                           // x: μ (m), to decode compact16 voxels; y: 1 = InsideForce::kAsPrinted
};

struct ForceResultGpu {
  vec4 force_d;               // F (1/m, world axes), d (m)
  vec4 gradient_fraction;     // ∇C (m/m, world axes), observed fraction
  uvec4 status_filled_count;  // status bits, fill ran, observed cells, 0
};

#ifdef __cplusplus
static_assert(sizeof(ForcePush) <= 128, "push constants must fit the Vulkan minimum");
// std430 offsets of the force pass's structs (every member is a 16-byte vec4/uvec4); the builtin
// is what offsetof expands to, without <cstddef> in a header GLSL also reads.
static_assert(__builtin_offsetof(ForcePush, min_corner_voxel) == 0 &&
                  __builtin_offsetof(ForcePush, dims_planes) == 16 &&
                  __builtin_offsetof(ForcePush, n_step_count_cells) == 32 &&
                  __builtin_offsetof(ForcePush, clamp_distance_fill_truncated) == 48 &&
                  __builtin_offsetof(ForcePush, params) == 64 && __builtin_offsetof(ForcePush, codec) == 80,
              "std430 layout of ForcePush");
static_assert(sizeof(ForcePush) == 96, "ForcePush: a field added on one side only");
static_assert(__builtin_offsetof(ForceResultGpu, force_d) == 0 &&
                  __builtin_offsetof(ForceResultGpu, gradient_fraction) == 16 &&
                  __builtin_offsetof(ForceResultGpu, status_filled_count) == 32,
              "std430 layout of ForceResultGpu");
static_assert(sizeof(ForceResultGpu) == 48, "ForceResultGpu: a field added on one side only");
static_assert(sizeof(IntegratePush) <= 128, "push constants must fit the Vulkan minimum");
static_assert(sizeof(CullPush) <= 128, "push constants must fit the Vulkan minimum");
}  // namespace forcefield::gpu
#endif

#undef FF_CONST
#endif  // FORCEFIELD_SHARED_TYPES_H
