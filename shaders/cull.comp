#version 450
// Block classification before integration (see shared_types.h): one invocation per block of
// 8³ voxels decides, from its eight corner voxel centres and the frame's depth pyramid, whether
// integrate.comp may skip it, merge +μ into all of it without projecting, or must treat every
// voxel. Every test is conservative — it widens the footprint by a pixel and the depth bounds by
// a margin — so the classes never change a result, only how much work produces it; the parity
// tests compare the classes with CpuBlockCuller and the result with the CPU reference, which has
// no blocks. Every block that is not skipped is appended to the general or the free work list of
// each slab it overlaps; integrate.comp runs once per list. Host side: BlockCuller.
//
// Why a block's voxels are bounded by its corners: p_C is affine in the voxel index, so every
// voxel centre of the block lies in the convex hull of the corner centres; its camera z lies
// between the corners' extremes and, when every corner is in front of the camera, its projection
// lies in the convex hull of the projected corners.
#extension GL_GOOGLE_include_directive : require
#include "shared_types.h"
#include "camera.glsl"

layout(local_size_x = kCullLocalSize, local_size_y = 1, local_size_z = 1) in;

layout(set = 0, binding = kCullBindingTiles, std430) readonly buffer Tiles {
  vec2 tiles[];  // per level, row-major tiles: (max depth, min depth with invalid pixels as 0)
};
layout(set = 0, binding = kCullBindingBlocks, std430) writeonly buffer Blocks {
  uint block_class[];
};
layout(set = 0, binding = kCullBindingLists, std430) writeonly buffer Lists {
  uint block_list[];  // list l: entries [l · capacity, l · capacity + count_l)
};
layout(set = 0, binding = kCullBindingArgs, std430) buffer Args {
  // list l at kDispatchArgsStride · l: (count_l, 1, 1, min(count_l, kIntegrateCpuGroups), 1, 1),
  // the counts zeroed before
  uint dispatch_args[];
};
layout(push_constant, std430) uniform Push { CullPush pc; };

void main() {
  const uvec3 dims = pc.dims_levels.xyz;
  const uvec3 blocks = (dims + (kBlockEdge - 1u)) >> kBlockShift;
  const uint block = gl_GlobalInvocationID.x;
  if (block >= blocks.x * blocks.y * blocks.z) return;
  const uint bz = block % blocks.z;
  const uint by = (block / blocks.z) % blocks.y;
  const uint bx = block / (blocks.z * blocks.y);

  const mat3x4 T_C_W = mat3x4(pc.T_C_W_row0, pc.T_C_W_row1, pc.T_C_W_row2);
  const vec4 K = pc.intrinsics;
  const float voxel_m = pc.min_corner_voxel.w;
  const float width = float(pc.image.x), height = float(pc.image.y);
  const float mu_m = pc.params.x, margin_m = pc.params.y;

  const uvec3 lo = uvec3(bx, by, bz) << kBlockShift;
  const uvec3 hi = min(lo + (kBlockEdge - 1u), dims - 1u);
  float z_min = 3.0e38, z_max = -3.0e38;
  vec2 uv_min = vec2(3.0e38), uv_max = vec2(-3.0e38);
  bool any_front = false;
  for (uint c = 0u; c < 8u; ++c) {
    const uvec3 idx = uvec3((c & 1u) != 0u ? hi.x : lo.x, (c & 2u) != 0u ? hi.y : lo.y, (c & 4u) != 0u ? hi.z : lo.z);
    const vec3 p_W = pc.min_corner_voxel.xyz + voxel_m * (vec3(idx) + 0.5);
    const vec3 p_C = ff_world_to_camera(T_C_W, p_W);
    z_min = min(z_min, p_C.z);
    z_max = max(z_max, p_C.z);
    any_front = any_front || p_C.z > 0.0;
    if (p_C.z > 0.0) {
      const vec2 uv = ff_project(K, p_C);
      uv_min = min(uv_min, uv);
      uv_max = max(uv_max, uv);
    }
  }
  uint cls = kBlockGeneral;
  if (pc.params.z != 0.0) {
    // Culling off (ProjectiveIntegrator::set_block_culling): every block takes the per-voxel path.
  } else if (!any_front) {
    cls = kBlockSkip;  // wholly behind the camera
  } else if (z_min > margin_m) {
    // Wholly in front: the voxels project inside the corners' bounding box.
    if (uv_max.x < -1.0 || uv_max.y < -1.0 || uv_min.x > width || uv_min.y > height) {
      cls = kBlockSkip;  // outside the image
    } else {
      // Pixels a voxel can read: nearest pixel of any point in the box, widened by one.
      const ivec2 px_lo = clamp(ivec2(floor(uv_min + 0.5)) - 1, ivec2(0), ivec2(pc.image.xy) - 1);
      const ivec2 px_hi = clamp(ivec2(floor(uv_max + 0.5)) + 1, ivec2(0), ivec2(pc.image.xy) - 1);
      const bool inside = uv_min.x >= 0.5 && uv_min.y >= 0.5 && uv_max.x <= width - 1.5 && uv_max.y <= height - 1.5;
      // The finest level whose kCullTileSpan tiles cover the extent: the box spans at most
      // (kCullTileSpan + 1)² tiles of it.
      const uint extent = uint(max(px_hi.x - px_lo.x, px_hi.y - px_lo.y)) + 1u;
      uint level = 0u, offset = 0u;
      uvec2 level_tiles = (pc.image.xy + (kDepthTileBasePx - 1u)) >> kDepthTileBaseShift;
      while (level + 1u < pc.dims_levels.w && (kDepthTileBasePx << level) * kCullTileSpan < extent) {
        offset += level_tiles.x * level_tiles.y;
        ++level;
        level_tiles = (pc.image.xy + ((kDepthTileBasePx << level) - 1u)) >> (kDepthTileBaseShift + level);
      }
      const uvec2 t_lo = uvec2(px_lo) >> (kDepthTileBaseShift + level);
      const uvec2 t_hi = uvec2(px_hi) >> (kDepthTileBaseShift + level);
      float d_max = 0.0, d_min = 3.0e38;
      for (uint ty = t_lo.y; ty <= t_hi.y; ++ty) {
        for (uint tx = t_lo.x; tx <= t_hi.x; ++tx) {
          const vec2 t = tiles[offset + ty * level_tiles.x + tx];
          d_max = max(d_max, t.x);
          d_min = min(d_min, t.y);
        }
      }
      // sdf = (d − z)·‖p‖/z with ‖p‖/z ≥ 1, so z − d > μ ⇒ sdf < −μ and d − z ≥ μ ⇒ sdf ≥ μ.
      if (!(d_max > 0.0)) {
        cls = kBlockSkip;  // no valid depth where the block projects
      } else if (z_min - d_max > mu_m + margin_m) {
        cls = kBlockSkip;  // every voxel more than μ behind the surface
      } else if (inside && d_min > 0.0 && d_min - z_max >= mu_m + margin_m) {
        cls = kBlockFree;  // every voxel sees valid depth at least μ beyond it
      }
      if (cls == kBlockSkip && pc.params.w != 0.0) {
        // The hidden decay (IntegrationParams::robot_hidden_decay_rate): a voxel behind a masked
        // pixel (camera z beyond the robot's depth there) must be visited. The hidden-from pyramid
        // (after the depth's and the free-to one's) holds the nearest robot depth per tile.
        uint tile_count = 0u;
        for (uint l = 0u; l < pc.dims_levels.w; ++l) {
          const uvec2 t = (pc.image.xy + ((kDepthTileBasePx << l) - 1u)) >> (kDepthTileBaseShift + l);
          tile_count += t.x * t.y;
        }
        float r_min = 3.0e38;
        for (uint ty = t_lo.y; ty <= t_hi.y; ++ty) {
          for (uint tx = t_lo.x; tx <= t_hi.x; ++tx) {
            r_min = min(r_min, tiles[2u * tile_count + offset + ty * level_tiles.x + tx].y);
          }
        }
        if (z_max + margin_m > r_min) cls = kBlockGeneral;
      }
    }
  }
  block_class[block] = cls;
  if (cls != kBlockSkip) {
    // Every slab whose planes the block overlaps (a block straddles two when the slab's plane
    // count is not a multiple of 8) integrates it, from its general or its free list.
    const uint planes_per_slab = pc.image.z, capacity = pc.image.w;
    const uint entry = (bx << kBlockEntryShiftX) | (by << kBlockEntryShiftY) | bz;
    const uint kind = cls == kBlockFree ? kListFree : kListGeneral;
    for (uint s = lo.x / planes_per_slab; s <= hi.x / planes_per_slab; ++s) {
      const uint list = kListsPerSlab * s + kind;
      const uint slot = atomicAdd(dispatch_args[kDispatchArgsStride * list], 1u);
      block_list[list * capacity + slot] = entry;
      // The persistent launch's workgroups: one per entry up to kIntegrateCpuGroups.
      if (slot < kIntegrateCpuGroups) atomicAdd(dispatch_args[kDispatchArgsStride * list + kPersistentArgsOffset], 1u);
    }
  }
}
