#version 450
// Projective TSDF integration of one depth frame into one slab of the volume (paper §III-A).
// Each invocation owns one (j, k) column of the slab and walks its x-planes; the camera-frame
// position of the voxel centre advances by a constant vector per plane, so the per-voxel work is
// one fma, one projection, one depth read and the merge. cull.comp has classified every 8³ block
// beforehand (shared_types.h): skip blocks are stepped over without touching memory, free blocks
// merge the observation +μ without projecting, general blocks take the full per-voxel path.
// Compiled twice: as is (vec2 voxels) and with FF_VOXEL_COMPACT16 (voxel_codec.glsl).
#extension GL_GOOGLE_include_directive : require
#include "shared_types.h"

layout(local_size_x = kBlockEdge, local_size_y = kBlockEdge, local_size_z = 1) in;

#include "voxel_codec.glsl"

layout(set = 0, binding = kIntegrateBindingDepth, std430) readonly buffer DepthBuffer {
  float depth_m[];
};
layout(set = 0, binding = kIntegrateBindingVoxels, std430) buffer VoxelSlab {
  FF_VOXEL_TYPE voxels[];  // weight 0 = unobserved
};
layout(set = 0, binding = kIntegrateBindingBlocks, std430) readonly buffer Blocks {
  uint block_class[];
};
layout(set = 0, binding = kIntegrateBindingRanges, std430) readonly buffer Ranges {
  uvec2 column_range[];  // (min bx, ~max bx) of the non-skip blocks per block column
};
layout(push_constant, std430) uniform Push { IntegratePush pc; };

#include "merge.glsl"

void main() {
  const uint k = gl_GlobalInvocationID.x;
  const uint j = gl_GlobalInvocationID.y;
  const uint ny = pc.dims_first_i.y, nz = pc.dims_first_i.z;
  if (k >= nz || j >= ny) return;
  const uint first_i = pc.dims_first_i.w;
  const uint planes = pc.image_planes_merge.z;
  const uint width = pc.image_planes_merge.x, height = pc.image_planes_merge.y;
  const uint scheme = pc.image_planes_merge.w;
  const float mu_m = pc.params.x;
  const float voxel_m = pc.min_corner_voxel.w;

  // voxel → metres (world) for the column's first plane, then world → camera.
  const vec3 p0_W = pc.min_corner_voxel.xyz + voxel_m * (vec3(float(first_i), float(j), float(k)) + 0.5);
  const mat3x4 T_C_W = mat3x4(pc.T_C_W_row0, pc.T_C_W_row1, pc.T_C_W_row2);  // rows as columns
  const vec3 p0_C = vec4(p0_W, 1.0) * T_C_W;
  // One step along +x in the world is the rotation's first column times the voxel size.
  const vec3 dx_C = voxel_m * vec3(pc.T_C_W_row0.x, pc.T_C_W_row1.x, pc.T_C_W_row2.x);

  const vec4 K = pc.intrinsics;  // fx, fy, cx, cy
  const float w_free = exp(-pc.params.y);  // eq. 5 weight at f = μ (see merge.glsl)
  // Along the column p_C is linear in the plane index li, so "in front of the camera" and
  // "inside the image" are each a half-line in li. Their intersection, widened by one plane
  // against rounding, bounds the loop; the per-voxel tests below still decide exactly.
  float lo = 0.0, hi = float(planes) - 1.0;
  // Each constraint: a + b·li ≥ 0.
  const vec2 constraints[5] = vec2[5](
      vec2(p0_C.z, dx_C.z),                                                            // z > 0
      vec2(K.x * p0_C.x + (K.z + 0.5) * p0_C.z, K.x * dx_C.x + (K.z + 0.5) * dx_C.z),  // u ≥ −½
      vec2((float(width) - 0.5 - K.z) * p0_C.z - K.x * p0_C.x,
           (float(width) - 0.5 - K.z) * dx_C.z - K.x * dx_C.x),                        // u < W − ½
      vec2(K.y * p0_C.y + (K.w + 0.5) * p0_C.z, K.y * dx_C.y + (K.w + 0.5) * dx_C.z),  // v ≥ −½
      vec2((float(height) - 0.5 - K.w) * p0_C.z - K.y * p0_C.y,
           (float(height) - 0.5 - K.w) * dx_C.z - K.y * dx_C.y));                      // v < H − ½
  for (int c = 0; c < 5; ++c) {
    const float a = constraints[c].x, b = constraints[c].y;
    if (b > 0.0) {
      lo = max(lo, floor(-a / b) - 1.0);
    } else if (b < 0.0) {
      hi = min(hi, ceil(-a / b) + 1.0);
    } else if (a < 0.0) {
      hi = -1.0;  // never satisfied along this column
    }
  }
  // The block row this column crosses: blocks (bx, j >> 3, k >> 3) for every bx; cull.comp has
  // recorded the first and last of them that is not skipped.
  const uint nby = (ny + (kBlockEdge - 1u)) >> kBlockShift;
  const uint nbz = (nz + (kBlockEdge - 1u)) >> kBlockShift;
  const uint block_row = (j >> kBlockShift) * nbz + (k >> kBlockShift);
  const uvec2 range = column_range[block_row];
  const uint bx_first = range.x, bx_last = ~range.y;
  if (bx_first > bx_last) return;
  // Global planes [bx_first·8, bx_last·8 + 7] in this slab's plane indices.
  lo = max(lo, float(int(bx_first << kBlockShift) - int(first_i)));
  hi = min(hi, float(int((bx_last << kBlockShift) + (kBlockEdge - 1u)) - int(first_i)));
  if (hi < lo) return;
  const uint first = uint(max(lo, 0.0));
  const uint last = uint(min(hi, float(planes) - 1.0));
  const uint block_stride_x = nby * nbz;

  uint li = first;
  while (li <= last) {
    const uint gi = first_i + li;
    const uint block_end = min(last, (gi | (kBlockEdge - 1u)) - first_i);  // last plane of this block
    const uint cls = block_class[(gi >> kBlockShift) * block_stride_x + block_row];
    if (cls == kBlockFree) {
      // Every voxel here is in the image, sees valid depth and is ≥ μ in front of it: f = +μ.
      for (; li <= block_end; ++li) {
        const uint index = (li * ny + j) * nz + k;
        const vec2 merged = ff_merge(ff_load_voxel(voxels, index, mu_m), mu_m, scheme, mu_m, pc.params.y,
                                     pc.params.z, w_free);
        ff_store_voxel(voxels, index, merged, mu_m);
      }
    } else if (cls == kBlockGeneral) {
      for (; li <= block_end; ++li) {
        const vec3 p_C = p0_C + float(li) * dx_C;
        if (p_C.z <= 0.0) continue;  // behind the camera
        // camera → pixel, nearest pixel with centres at integer coordinates.
        const float inv_z = 1.0 / p_C.z;
        const float u_px = K.x * p_C.x * inv_z + K.z;
        const float v_px = K.y * p_C.y * inv_z + K.w;
        if (!(u_px >= -0.5 && u_px < float(width) - 0.5 && v_px >= -0.5 && v_px < float(height) - 0.5)) continue;
        const uint u = uint(u_px + 0.5);
        const uint v = uint(v_px + 0.5);
        const float d_m = depth_m[v * width + u];
        if (!(d_m > 0.0)) continue;  // invalid pixel (the host maps every invalid depth to 0)
        // Projective signed distance along the ray through the voxel centre.
        const float sdf_m = (d_m - p_C.z) * length(p_C) * inv_z;
        if (sdf_m < -mu_m) continue;  // more than μ behind the surface: unchanged
        const uint index = (li * ny + j) * nz + k;
        const vec2 merged = ff_merge(ff_load_voxel(voxels, index, mu_m), min(sdf_m, mu_m), scheme, mu_m,
                                     pc.params.y, pc.params.z, w_free);
        ff_store_voxel(voxels, index, merged, mu_m);
      }
    } else {
      li = block_end + 1u;  // skip: nothing in this block can change
    }
  }
}
