// The self-filter pass (shaders/depth_mask.comp, host side engine/src/gpu/depth_masker.cpp):
// structs and constants compiled by both GLSL and C++, as shared_types.h (which defines vec4 /
// uvec4 for C++; kept apart from it so the two passes' contracts change independently).
//
// One invocation per pixel (kMaskLocalSizeX × kMaskLocalSizeY per workgroup, the dispatch covers
// the image): a valid depth d (> 0, finite) is back-projected with camera.glsl's ff_unproject and
// the pixel is written 0 when its squared distance to some capsule's segment is ≤ threshold², the
// threshold being radius + margin (metres, added on the host in double). Masked pixels are
// counted with one atomicAdd each.
#ifndef FORCEFIELD_DEPTH_MASK_TYPES_H
#define FORCEFIELD_DEPTH_MASK_TYPES_H

#include "shared_types.h"

#ifdef __cplusplus
namespace forcefield::gpu {
#define FF_MASK_CONST inline constexpr uint32_t
#else
#define FF_MASK_CONST const uint
#endif

FF_MASK_CONST kMaskLocalSizeX = 8;
FF_MASK_CONST kMaskLocalSizeY = 8;
FF_MASK_CONST kMaskMaxCapsules = 64;  // kMaxMaskCapsules (forcefield/depth_mask.h)
FF_MASK_CONST kMaskBindingDepthIn = 0;   // float depth_in[width · height], metres, row-major
FF_MASK_CONST kMaskBindingDepthOut = 1;  // float depth_out[width · height]
FF_MASK_CONST kMaskBindingCapsules = 2;  // MaskCapsuleGpu capsules[kMaskMaxCapsules]
FF_MASK_CONST kMaskBindingCount = 3;     // uint masked_pixels (zeroed by the host before the pass)

// One capsule in the camera frame (metres).
struct MaskCapsuleGpu {
  vec4 p0_threshold;  // xyz: segment end p0_C; w: radius + margin
  vec4 p1;            // xyz: segment end p1_C; w: unused (0)
};

struct DepthMaskPush {
  vec4 intrinsics;  // fx, fy, cx, cy (pixels)
  uvec4 image;      // width, height, capsule count, unused (0)
};

#ifdef __cplusplus
// std430 offsets (every member a 16-byte vec4/uvec4), as shared_types.h asserts its own.
static_assert(__builtin_offsetof(MaskCapsuleGpu, p0_threshold) == 0 && __builtin_offsetof(MaskCapsuleGpu, p1) == 16,
              "std430 layout of MaskCapsuleGpu");
static_assert(sizeof(MaskCapsuleGpu) == 32, "MaskCapsuleGpu has members beyond the listed ones");
static_assert(__builtin_offsetof(DepthMaskPush, intrinsics) == 0 && __builtin_offsetof(DepthMaskPush, image) == 16,
              "std430 layout of DepthMaskPush");
static_assert(sizeof(DepthMaskPush) == 32, "DepthMaskPush has members beyond the listed ones");
static_assert(sizeof(DepthMaskPush) <= 128, "push constants must fit the Vulkan minimum");
}  // namespace forcefield::gpu
#endif
#undef FF_MASK_CONST

#endif
