#version 450
// Projective TSDF integration of one depth frame into one slab of the volume (paper §III-A).
// It runs once per work list that cull.comp has filled (shared_types.h), specialised for it:
// on a free list it merges the observation +μ into every voxel of each block without projecting,
// on a general list it takes the per-voxel path. Skipped blocks are on no list, so the pass costs
// nothing where the frame cannot change the volume. The merge scheme and the row alignment are
// specialisation constants as well: a CPU driver (llvmpipe) executes both sides of every `if`
// under a lane mask, so code that a constant removes is time saved on every voxel.
//
// Invocation (quad, row, plane pair) owns kIntegrateQuad voxels consecutive along k — consecutive
// in memory — of one j row, in kIntegratePlanesPerInvocation consecutive x-planes. The camera-frame
// position of a voxel centre is affine in its index, so per voxel the work is one fma, one
// projection, one depth read and the merge. A quad is loaded and stored as one vector access
// (compact16: one uvec4; float32: one 32-byte u64vec4 in the FF_QUAD_INT64 build, for devices with
// shaderInt64, else two vec4): neighbouring invocations then touch neighbouring memory (coalesced
// on a GPU), and a CPU driver (llvmpipe), which runs each storage-buffer access as a loop over the
// SIMD lanes, runs that loop once per quad instead of once per voxel. When nz is not a multiple
// of 4 the rows are not 16-byte aligned and the quad's voxels are reached one by one. Depth is
// read through a texel buffer, which a CPU driver gathers in one vector operation and a GPU reads
// through its texture cache.
//
// Compiled three times: as is (vec2 voxels), with FF_QUAD_INT64 (the same, quads as u64vec4) and
// with FF_VOXEL_COMPACT16 (voxel_codec.glsl).
//
// Torn-free voxels for the host force path (ForceQuery kHost reads the slabs while this runs):
// in the FF_QUAD_INT64 build every float32 voxel is written as ONE 64-bit element — a component of
// the aligned path's u64vec4, or one uint64_t of `words` on the unaligned path — never as two
// 32-bit floats, so a host reader that loads the voxel as one aligned 8-byte word sees (tsdf,
// weight) of one frame. The compact16 build writes one uint per voxel (a uvec4 component or one
// uint). The plain build (no shaderInt64) stores vec2s, which a driver may split: the host path
// refuses float32 volumes there (force_query.h).
#extension GL_GOOGLE_include_directive : require
#ifdef FF_QUAD_INT64
#extension GL_ARB_gpu_shader_int64 : require
#endif
#include "shared_types.h"
#include "camera.glsl"

layout(local_size_x = kIntegrateLocalSize, local_size_y = 1, local_size_z = 1) in;
layout(constant_id = kIntegrateSpecScheme) const uint kScheme = kMergeAverage;
layout(constant_id = kIntegrateSpecAligned) const bool kAligned = true;  // nz % kIntegrateQuad == 0
layout(constant_id = kIntegrateSpecList) const uint kList = kListGeneral;
layout(constant_id = kIntegrateSpecTexelLoads) const uint kTexelLoadMode = kTexelLoadsNone;
const bool kTexelLoads = kTexelLoadMode != kTexelLoadsNone;
// One 16-byte texel per quad (compact16) or half-quad (float32), for aligned rows: a CPU driver
// (llvmpipe) runs each texel fetch as a call that loads every lane's texel, so one fetch per quad
// instead of four is a quarter of the calls (compact16 1.15-1.45x faster, docs/bench.md).
const bool kQuadTexels = kTexelLoadMode == kTexelLoadsQuad;
layout(constant_id = kIntegrateSpecReadings) const uint kReadings = 0u;  // kReading* bits (merge.glsl)
// The hidden decay's code, only in the pipeline the host uses for frames with it on: the others
// run without it (a CPU driver would pay for it on every voxel).
layout(constant_id = kIntegrateSpecHidden) const bool kHidden = false;
// Forgetting's code, only in the pipelines the host uses for frames with forgetting (or the hidden
// decay) on; without it the rate is 0 as a constant and both of merge.glsl's rules compile away.
layout(constant_id = kIntegrateSpecForget) const bool kForget = false;

#include "voxel_codec.glsl"

layout(set = 0, binding = kIntegrateBindingDepth) uniform samplerBuffer depth_m;  // 0 = invalid
// One slab, seen voxel by voxel and, aliased at the same binding, quad by quad.
layout(set = 0, binding = kIntegrateBindingVoxels, std430) buffer VoxelSlab {
  FF_VOXEL_TYPE voxels[];  // weight 0 = unobserved
};
#ifdef FF_QUAD_INT64
layout(set = 0, binding = kIntegrateBindingVoxels, std430) buffer VoxelSlabQuads {
  u64vec4 quads[];  // float32 only: one quad, (tsdf, weight) × 4 as 64-bit words
};
layout(set = 0, binding = kIntegrateBindingVoxels, std430) buffer VoxelSlabWords {
  uint64_t words[];  // float32 only: one voxel, tsdf in the low and weight in the high half
};
#else
layout(set = 0, binding = kIntegrateBindingVoxels, std430) buffer VoxelSlabQuads {
  FF_QUAD_TYPE quads[];
};
#endif
// The slab again, for loads: a texel fetch is one vector gather on a CPU driver (llvmpipe), where
// a storage-buffer load is a loop over the lanes with a branch per element (see the top).
layout(set = 0, binding = kIntegrateBindingVoxelTexels) uniform usamplerBuffer voxel_texels;
layout(set = 0, binding = kIntegrateBindingList, std430) readonly buffer BlockList {
  uint block_list[];  // cull.comp's entries, then kBlockEntryNone
};
layout(set = 0, binding = kIntegrateBindingArgs, std430) readonly buffer Args {
  uint dispatch_args[];  // cull.comp's (count, 1, 1, …) per list; this list's at kDispatchArgsStride · (image_planes_merge.w's list index)
};
// cull.comp's pyramid: per level, row-major tiles (max depth, min depth; invalid = 0); then, as many
// tiles again, the same over the free-to image that forgetting reads, and over the hidden-from
// image (cull.comp's); then vec2(1 − λ_h, 0), the "came" header and image (depth_pyramid.h,
// integration_tile_floats). Read as R32G32_SFLOAT texels, one per vec2: forgetting's checks read
// many tiles per voxel, and a texel fetch is one vector gather on a CPU driver (llvmpipe), where a
// storage-buffer load is a loop over the lanes (cull.comp binds the same buffer as storage).
layout(set = 0, binding = kIntegrateBindingTiles) uniform samplerBuffer tile_texels;
vec2 ff_tile(uint i) { return texelFetch(tile_texels, int(i)).xy; }
float ff_tile_float(uint i) { return texelFetch(tile_texels, int(i >> 1u))[i & 1u]; }
layout(push_constant, std430) uniform Push { IntegratePush pc; };

// Per invocation (main() sets them once, with forgetting's code only): the pyramid's level count
// and tile count, and the "came" header (below). Loops and loads a CPU driver would otherwise run
// for every voxel, under the lane mask.
uint g_levels = 0u, g_tile_count = 0u;
struct CameHeader {
  mat3x4 T_R_C;  // rows as columns
  vec4 K_R;
  float mode, margin_m;
  uint window_px;
};
CameHeader g_came;

// The pyramid's level count (pyramid_level_count()) and its tiles over every level
// (pyramid_tile_count()) for this frame's image.
uint ff_pyramid_levels() {
  const uint width = pc.image_planes_merge.x, height = pc.image_planes_merge.y;
  uint levels = 1u;
  while (levels < kDepthPyramidMaxLevels && (kDepthTileBasePx << (levels - 1u)) < max(width, height)) ++levels;
  return levels;
}
uint ff_pyramid_tiles(uint levels) {
  const uint width = pc.image_planes_merge.x, height = pc.image_planes_merge.y;
  uint count = 0u;
  for (uint l = 0u; l < levels; ++l) {
    const uvec2 t = (uvec2(width, height) + ((kDepthTileBasePx << l) - 1u)) >> (kDepthTileBaseShift + l);
    count += t.x * t.y;
  }
  return count;
}

// Twin of confidently_free() (depth_pyramid.h), for forgetting (merge.glsl): the pixel bounds of
// the sphere of radius δ around the voxel lie in the image and every ray in them is known free at
// least δ beyond the voxel — the minimum of the free-to pyramid (after the depth pyramid's tiles in
// `tiles`) over the tiles covering them, on the finest level where they span at most
// kFreeDiscTileSpan + 1 tiles per axis.
bool ff_confidently_free(vec2 uv, vec3 p_C, float delta_m) {
  const uint width = pc.image_planes_merge.x, height = pc.image_planes_merge.y;
  const float z_m = p_C.z;
  if (!(z_m > delta_m)) return false;  // the sphere reaches the camera's plane
  // The pixel bounds of the sphere's projection: its tangent planes through the camera's axes
  // (sphere_pixel_bounds, depth_pyramid.h).
  const float den = z_m * z_m - delta_m * delta_m;
  const vec2 s = sqrt(p_C.xy * p_C.xy + den);
  const vec2 t = p_C.xy / z_m;
  const vec2 lo = floor(uv + pc.intrinsics.xy * ((p_C.xy * z_m - delta_m * s) / den - t) + 0.5);
  const vec2 hi = floor(uv + pc.intrinsics.xy * ((p_C.xy * z_m + delta_m * s) / den - t) + 0.5);
  if (lo.x < 0.0 || lo.y < 0.0 || hi.x >= float(width) || hi.y >= float(height)) return false;
  const uvec2 lo_px = uvec2(lo), hi_px = uvec2(hi);
  const uint extent = max(hi_px.x - lo_px.x, hi_px.y - lo_px.y) + 1u;
  const uint levels = g_levels;
  uint offset = g_tile_count;  // the free-to pyramid's first tile
  uint level = 0u;
  uvec2 level_tiles = (uvec2(width, height) + (kDepthTileBasePx - 1u)) >> kDepthTileBaseShift;
  while (level + 1u < levels && (kDepthTileBasePx << level) * kFreeDiscTileSpan < extent) {
    offset += level_tiles.x * level_tiles.y;
    ++level;
    level_tiles = (uvec2(width, height) + ((kDepthTileBasePx << level) - 1u)) >> (kDepthTileBaseShift + level);
  }
  const uint shift = kDepthTileBaseShift + level;
  float d_min = 3.0e38;
  for (uint ty = lo_px.y >> shift; ty <= hi_px.y >> shift; ++ty) {
    for (uint tx = lo_px.x >> shift; tx <= hi_px.x >> shift; ++tx) d_min = min(d_min, ff_tile(offset + ty * level_tiles.x + tx).y);
  }
  return d_min >= z_m + delta_m;
}

// Forgetting's "came" rule (IntegrationParams::forget_came, merge.glsl): may a surface f_m beyond
// the voxel at p_C, seen in a voxel that has seen only free space, become its first observation?
// kCameModeAlways: yes; kCameModeSeenThrough: where the camera's previous frame saw free space at
// the surface point p_C + f·p_C/‖p_C‖ — every pixel within the header's window of its nearest pixel
// free at least the header's margin beyond it (twin of seen_through(), depth_pyramid.h);
// kCameModeNever: no. The header and the previous free-to image follow 1 − λ_h (shared_types.h).
uint ff_came_header_texel() { return 3u * g_tile_count + 1u; }  // vec2 index: floats 6T + 2 …
void ff_load_came_header() {
  const uint header = ff_came_header_texel();
  g_came.mode = ff_tile(header + 8u).x;
  g_came.T_R_C = mat3x4(vec4(ff_tile(header), ff_tile(header + 1u)), vec4(ff_tile(header + 2u), ff_tile(header + 3u)),
                        vec4(ff_tile(header + 4u), ff_tile(header + 5u)));  // rows as columns
  g_came.K_R = vec4(ff_tile(header + 6u), ff_tile(header + 7u));
  g_came.margin_m = ff_tile(header + 8u).y;
  g_came.window_px = uint(ff_tile(header + 9u).x);
}
bool ff_came(vec3 p_C, float f_m) {
  if (g_came.mode < 0.5) return false;
  if (g_came.mode < 1.5) return true;
  const vec3 p_hit_C = p_C + f_m * normalize(p_C);
  const vec3 p_R = vec4(p_hit_C, 1.0) * g_came.T_R_C;
  if (!(p_R.z > 0.0)) return false;
  const uint width = pc.image_planes_merge.x, height = pc.image_planes_merge.y;
  uvec2 px;
  if (!ff_nearest_pixel(ff_project(g_came.K_R, p_R), uvec2(width, height), px)) return false;
  const uint r = g_came.window_px;  // the window, ± pixels
  if (px.x < r || px.y < r || px.x + r >= width || px.y + r >= height) return false;
  const float needed = p_R.z + g_came.margin_m;
  const uint image = 2u * (ff_came_header_texel() + kCameHeaderFloats / 2u);  // float index of the image
  if (r == 0u) {
    // A camera that has not moved: only a previous reading of a surface at or before the point
    // denies it, a pixel without a reading does not (seen_through()).
    const float d = ff_tile_float(image + px.y * width + px.x);
    return !(d > 0.0) || d >= needed;
  }
  for (uint y = px.y - r; y <= px.y + r; ++y) {
    for (uint x = px.x - r; x <= px.x + r; ++x) {
      if (!(ff_tile_float(image + y * width + x) >= needed)) return false;
    }
  }
  return true;
}

// 1 − λ_h of the hidden decay (IntegrationParams::robot_hidden_decay_rate), after the three
// pyramids. Read only where a voxel is hidden, which only happens when the decay is on (the host
// keeps masked pixels negative only then).
float ff_hidden_keep() { return ff_tile(3u * g_tile_count).x; }

#include "merge.glsl"

// The raw quad as stored; voxel q is decoded and encoded in place, so a voxel the frame does not
// change is written back bit for bit.
#ifdef FF_VOXEL_COMPACT16
struct Quad {
  uvec4 raw;
};
vec2 quad_get(Quad qd, uint q, float mu_m) { return ff_decode_voxel(qd.raw[q], mu_m); }
void quad_set(inout Quad qd, uint q, vec2 voxel, float mu_m) { qd.raw[q] = ff_encode_voxel(voxel, mu_m); }
Quad load_quad(uint index, uint count) {
  Quad qd;
  if (kQuadTexels) {
    qd.raw = texelFetch(voxel_texels, int(index >> 2));  // index % 4 == 0 (aligned rows)
  } else if (kTexelLoads) {
    for (uint q = 0u; q < kIntegrateQuad; ++q) qd.raw[q] = q < count ? texelFetch(voxel_texels, int(index + q)).x : 0u;
  } else if (kAligned) {
    qd.raw = quads[index >> 2];
  } else {
    qd.raw = uvec4(0u);
    for (uint q = 0u; q < kIntegrateQuad; ++q) {
      if (q < count) qd.raw[q] = voxels[index + q];
    }
  }
  return qd;
}
void store_quad(uint index, uint count, Quad qd) {
  if (kAligned) {
    quads[index >> 2] = qd.raw;
  } else {
    for (uint q = 0u; q < kIntegrateQuad; ++q) {
      if (q < count) voxels[index + q] = qd.raw[q];
    }
  }
}
#else
struct Quad {
  vec4 lo;  // (tsdf_m, weight) of voxels 0 and 1
  vec4 hi;  // of voxels 2 and 3
};
vec2 quad_get(Quad qd, uint q, float mu_m) {
  const vec4 pair = q < 2u ? qd.lo : qd.hi;
  return (q & 1u) == 0u ? pair.xy : pair.zw;
}
void quad_set(inout Quad qd, uint q, vec2 voxel, float mu_m) {
  if (q == 0u) qd.lo.xy = voxel;
  else if (q == 1u) qd.lo.zw = voxel;
  else if (q == 2u) qd.hi.xy = voxel;
  else qd.hi.zw = voxel;
}
Quad load_quad(uint index, uint count) {
  Quad qd;
  if (kQuadTexels) {  // two voxels per texel; index % 4 == 0 (aligned rows)
    qd.lo = uintBitsToFloat(texelFetch(voxel_texels, int(index >> 1)));
    qd.hi = uintBitsToFloat(texelFetch(voxel_texels, int((index >> 1) + 1u)));
  } else if (kTexelLoads) {
    uvec2 t[kIntegrateQuad];
    for (uint q = 0u; q < kIntegrateQuad; ++q) t[q] = q < count ? texelFetch(voxel_texels, int(index + q)).xy : uvec2(0u);
    qd.lo = uintBitsToFloat(uvec4(t[0], t[1]));
    qd.hi = uintBitsToFloat(uvec4(t[2], t[3]));
  } else if (kAligned) {
#ifdef FF_QUAD_INT64
    const u64vec4 w = quads[index >> 2];
    qd.lo = uintBitsToFloat(uvec4(unpackUint2x32(w.x), unpackUint2x32(w.y)));
    qd.hi = uintBitsToFloat(uvec4(unpackUint2x32(w.z), unpackUint2x32(w.w)));
#else
    qd.lo = quads[index >> 1];
    qd.hi = quads[(index >> 1) + 1u];
#endif
  } else {
    vec2 v[kIntegrateQuad];
    for (uint q = 0u; q < kIntegrateQuad; ++q) v[q] = q < count ? voxels[index + q] : vec2(0.0);
    qd.lo = vec4(v[0], v[1]);
    qd.hi = vec4(v[2], v[3]);
  }
  return qd;
}
void store_quad(uint index, uint count, Quad qd) {
  if (kAligned) {
#ifdef FF_QUAD_INT64
    const uvec4 lo = floatBitsToUint(qd.lo), hi = floatBitsToUint(qd.hi);
    quads[index >> 2] = u64vec4(packUint2x32(lo.xy), packUint2x32(lo.zw), packUint2x32(hi.xy), packUint2x32(hi.zw));
#else
    quads[index >> 1] = qd.lo;
    quads[(index >> 1) + 1u] = qd.hi;
#endif
  } else {
    for (uint q = 0u; q < kIntegrateQuad; ++q) {
#ifdef FF_QUAD_INT64
      // One 64-bit store per voxel (see the top of this file), not a vec2 a driver may split.
      if (q < count) words[index + q] = packUint2x32(floatBitsToUint(quad_get(qd, q, 0.0)));
#else
      if (q < count) voxels[index + q] = quad_get(qd, q, 0.0);
#endif
    }
  }
}
#endif

void integrate_block(uint entry) {
  const uvec3 dims = pc.dims_first_i.xyz;
  const uvec3 b = uvec3(entry >> kBlockEntryShiftX, (entry >> kBlockEntryShiftY) & kBlockEntryMask, entry & kBlockEntryMask);

  // lane → (quad along k, row j, plane pair): the 8 lanes of a SIMD vector / the low lanes of a
  // GPU subgroup cover two whole rows' quads, i.e. contiguous memory per row.
  const uint lane = gl_LocalInvocationID.x;
  const uint k0 = (b.z << kBlockShift) + (lane % kIntegrateQuadsPerRow) * kIntegrateQuad;
  const uint j = (b.y << kBlockShift) + (lane / kIntegrateQuadsPerRow) % kBlockEdge;
  const uint gi0 = (b.x << kBlockShift) + (lane / (kIntegrateQuadsPerRow * kBlockEdge)) * kIntegratePlanesPerInvocation;
  const uint first_i = pc.dims_first_i.w;
  const uint planes = pc.image_planes_merge.z;
  if (k0 >= dims.z || j >= dims.y) return;
  const uint count = kAligned ? kIntegrateQuad : min(kIntegrateQuad, dims.z - k0);  // voxels inside the volume
  const uint width = pc.image_planes_merge.x, height = pc.image_planes_merge.y;
  const float mu_m = pc.params.x;
  const float voxel_m = pc.min_corner_voxel.w;
  const vec4 K = pc.intrinsics;  // fx, fy, cx, cy
  const float w_free = pc.params.w;  // eq. 5 weight at f = μ, exp(−n) (see merge.glsl)
  const float hidden_keep = kHidden ? ff_hidden_keep() : 1.0;  // 1 − λ_h, once per invocation
  // Forgetting (merge.glsl, shared_types.h): the rate λ and the threshold δ = μ·(δ/μ).
  const uint forget_q = kForget ? (pc.image_planes_merge.w >> kForgetRateShift) & kForgetFieldMask : 0u;
  const float forget_delta_m =
      mu_m * (float((pc.image_planes_merge.w >> kForgetThresholdShift) & kForgetFieldMask) * (1.0 / float(kForgetThresholdOne)));

  const mat3x4 T_C_W = mat3x4(pc.T_C_W_row0, pc.T_C_W_row1, pc.T_C_W_row2);  // rows as columns
  // One step along +x / +z in the world is the rotation's first / third column times the voxel size.
  const vec3 dx_C = voxel_m * vec3(pc.T_C_W_row0.x, pc.T_C_W_row1.x, pc.T_C_W_row2.x);
  const vec3 dz_C = voxel_m * vec3(pc.T_C_W_row0.z, pc.T_C_W_row1.z, pc.T_C_W_row2.z);
  // voxel → metres (world) for the quad's first voxel in the first plane, then world → camera.
  const vec3 p0_W = pc.min_corner_voxel.xyz + voxel_m * (vec3(float(gi0), float(j), float(k0)) + 0.5);
  const vec3 p0_C = ff_world_to_camera(T_C_W, p0_W);

  if (kList == kListFree) {
    // Every voxel here is in the image, sees valid depth and is ≥ μ in front of it: f = +μ.
    // The invocation's quads are all loaded, then merged and stored (no projection, no depth).
    Quad qd[kIntegratePlanesPerInvocation];
    bool in_slab[kIntegratePlanesPerInvocation];
    uint index[kIntegratePlanesPerInvocation];
    for (uint p = 0u; p < kIntegratePlanesPerInvocation; ++p) {
      const uint gi = gi0 + p;
      in_slab[p] = gi >= first_i && gi < first_i + planes;
      index[p] = in_slab[p] ? ((gi - first_i) * dims.y + j) * dims.z + k0 : 0u;
      if (in_slab[p]) qd[p] = load_quad(index[p], count);
    }
    for (uint p = 0u; p < kIntegratePlanesPerInvocation; ++p) {
      if (!in_slab[p]) continue;
      for (uint q = 0u; q < kIntegrateQuad; ++q) {
        const vec2 voxel = quad_get(qd[p], q, mu_m);
        bool free_around = false;
        if (forget_q != 0u && voxel.y > 0.0 && voxel.x < ff_forget_free_m(mu_m)) {  // evidence (merge.glsl)
          const vec3 p_C = p0_C + float(p) * dx_C + float(q) * dz_C;
          free_around = ff_confidently_free(ff_project(K, p_C), p_C, max(forget_delta_m, voxel.x));
        }
        quad_set(qd[p], q, ff_merge(voxel, mu_m, kScheme, kReadings, mu_m, pc.params.y, pc.params.z, w_free, forget_q, forget_delta_m, free_around, false),
                 mu_m);
      }
      store_quad(index[p], count, qd[p]);
    }
    return;
  }
  for (uint p = 0u; p < kIntegratePlanesPerInvocation; ++p) {
    const uint gi = gi0 + p;
    // Planes of another slab (a block straddling two) or past the volume's end.
    if (gi < first_i || gi >= first_i + planes) continue;
    const uint index = ((gi - first_i) * dims.y + j) * dims.z + k0;
    // The truncated observation of each voxel of the quad, or "unchanged", or hidden by the robot.
    bool update[kIntegrateQuad], hidden[kIntegrateQuad];
    float f_m[kIntegrateQuad];
    vec2 uv_q[kIntegrateQuad];  // the voxel's pixel coordinates, for forgetting's evidence
    for (uint q = 0u; q < kIntegrateQuad; ++q) {
      update[q] = false;
      hidden[q] = false;
      f_m[q] = 0.0;
      uv_q[q] = vec2(0.0);
      const vec3 p_C = p0_C + float(p) * dx_C + float(q) * dz_C;
      if (q >= count || p_C.z <= 0.0) continue;  // outside the volume / behind the camera
      // camera → pixel, nearest pixel with centres at integer coordinates.
      const float inv_z = 1.0 / p_C.z;
      uvec2 px;
      const vec2 uv = ff_project_inv_z(K, p_C, inv_z);
      uv_q[q] = uv;
      if (!ff_nearest_pixel(uv, uvec2(width, height), px)) continue;
      const float d_m = texelFetch(depth_m, int(px.y * width + px.x)).x;
      if (!(d_m > 0.0)) {
        // Invalid (the host maps every invalid depth to 0), or with the hidden decay on a pixel the
        // self-filter masked, −(the robot's depth): the voxel is hidden if it lies behind the robot.
        hidden[q] = kHidden && d_m < 0.0 && p_C.z > -d_m;
        continue;
      }
      // Projective signed distance along the ray through the voxel centre.
      const float sdf_m = (d_m - p_C.z) * length(p_C) * inv_z;
      if (sdf_m < -mu_m) continue;  // more than μ behind the surface: unchanged
      update[q] = true;
      f_m[q] = min(sdf_m, mu_m);
    }
    if (!(update[0] || update[1] || update[2] || update[3] ||
          (kHidden && (hidden[0] || hidden[1] || hidden[2] || hidden[3])))) {
      continue;
    }
    Quad qd = load_quad(index, count);
    for (uint q = 0u; q < kIntegrateQuad; ++q) {
      if (update[q]) {
        const vec2 voxel = quad_get(qd, q, mu_m);
        bool free_around = false, came = false;
        if (forget_q != 0u && voxel.y > 0.0) {
          const vec3 p_C = p0_C + float(p) * dx_C + float(q) * dz_C;
          const float free_m = ff_forget_free_m(mu_m);
          if (f_m[q] >= mu_m && voxel.x < free_m) {
            free_around = ff_confidently_free(uv_q[q], p_C, max(forget_delta_m, voxel.x));
          } else if (f_m[q] < free_m && voxel.x >= free_m) {
            came = ff_came(p_C, f_m[q]);
          }
        }
        quad_set(qd, q, ff_merge(voxel, f_m[q], kScheme, kReadings, mu_m, pc.params.y, pc.params.z, w_free, forget_q, forget_delta_m, free_around, came),
                 mu_m);
      } else if (kHidden && hidden[q]) {
        const vec2 voxel = quad_get(qd, q, mu_m);
        if (voxel.y > 0.0 && voxel.x < ff_forget_free_m(mu_m)) quad_set(qd, q, ff_hidden_decay(voxel, hidden_keep), mu_m);
      }
    }
    store_quad(index, count, qd);
  }
}

void main() {
  // Workgroup g integrates entries [g·chunk, (g + 1)·chunk) of the list, chunk = ⌈count / groups⌉:
  // one entry per workgroup in the indirect launch (groups = count), a contiguous run of the list
  // per workgroup in the persistent one. The cull pass lists a slab's blocks roughly in index
  // order, bz fastest, so a run is mostly rows of neighbouring blocks whose voxel rows continue one
  // another in memory: on a CPU device one thread then walks memory forwards, which its hardware
  // prefetcher follows, where a stride of `groups` entries made every block a cold start (the
  // pass waits on memory: docs/merging.md measures 1.2-2.9x).
  if (kForget || kHidden) {
    g_levels = ff_pyramid_levels();
    g_tile_count = ff_pyramid_tiles(g_levels);
  }
  if (kForget) ff_load_came_header();
  const uint count = min(dispatch_args[kDispatchArgsStride * (pc.image_planes_merge.w & kForgetListMask)], block_list.length());
  const uint groups = gl_NumWorkGroups.x;
  const uint chunk = (count + groups - 1u) / groups;
  const uint begin = gl_WorkGroupID.x * chunk;
  const uint end = min(begin + chunk, count);
  for (uint e = begin; e < end; ++e) integrate_block(block_list[e]);
}
