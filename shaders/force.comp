#version 450
// Force vectors at control points (paper §III-A.3, §III-B, eq. 6–15). One workgroup per control
// point; twin of engine/src/forces/force.cpp (docs/forces.md explains every reading):
//   1. gather the n³ cells at offsets (a − h, b − h, c − h)·s around the voxel holding p,
//   2. count the observed ones; below ceil(v·n³) stop (insufficiently observed),
//   3. complete the unobserved cells (wavefront fill, or the Gaussian-weighted plane fit),
//   4. ∇C = Σ K·C (eq. 7–8, K_x = dk ⊗ k ⊗ k …) per sample → per metre,
//   5. d at p (trilinear or nearest), F = Ψ(1/d)·∇C/‖∇C‖ (eq. 6).
#extension GL_GOOGLE_include_directive : require
#include "shared_types.h"

layout(local_size_x = kForceLocalSize, local_size_y = 1, local_size_z = 1) in;

layout(set = 0, binding = kForceBindingPoints, std430) readonly buffer Points { vec4 p_cp_W[]; };
layout(set = 0, binding = kForceBindingResults, std430) writeonly buffer Results { ForceResultGpu results[]; };
layout(set = 0, binding = kForceBindingKernels, std430) readonly buffer Kernels {
  float k_smooth[kForceMaxN];  // eq. 11, sums to 1
  float k_deriv[kForceMaxN];   // eq. 12 as correlation weights: a unit ramp gives +1
};
#include "voxel_codec.glsl"
layout(set = 0, binding = kForceBindingSlabs, std430) readonly buffer Slab { FF_VOXEL_TYPE voxels[]; } slabs[kForceMaxSlabs];
layout(push_constant, std430) uniform Push { ForcePush pc; };

shared float cell_value[kForceMaxCells];    // metres; completed in place by the fill
shared uint cell_observed[kForceMaskWords];  // bit per cell: observed before the fill
shared uint observed_count;
shared vec4 reduction[kForceLocalSize];

// Constant indices only (no descriptor-indexing feature needed): slab → its binding.
vec2 load_slab(uint slab, uint index) {
  const float mu_m = pc.codec.x;  // only the compact16 decode uses it
  switch (slab) {
    case 0: return ff_load_voxel(slabs[0].voxels, index, mu_m);
    case 1: return ff_load_voxel(slabs[1].voxels, index, mu_m);
    case 2: return ff_load_voxel(slabs[2].voxels, index, mu_m);
    case 3: return ff_load_voxel(slabs[3].voxels, index, mu_m);
    case 4: return ff_load_voxel(slabs[4].voxels, index, mu_m);
    case 5: return ff_load_voxel(slabs[5].voxels, index, mu_m);
    case 6: return ff_load_voxel(slabs[6].voxels, index, mu_m);
    case 7: return ff_load_voxel(slabs[7].voxels, index, mu_m);
    case 8: return ff_load_voxel(slabs[8].voxels, index, mu_m);
    case 9: return ff_load_voxel(slabs[9].voxels, index, mu_m);
    case 10: return ff_load_voxel(slabs[10].voxels, index, mu_m);
    case 11: return ff_load_voxel(slabs[11].voxels, index, mu_m);
    case 12: return ff_load_voxel(slabs[12].voxels, index, mu_m);
    case 13: return ff_load_voxel(slabs[13].voxels, index, mu_m);
    case 14: return ff_load_voxel(slabs[14].voxels, index, mu_m);
    case 15: return ff_load_voxel(slabs[15].voxels, index, mu_m);
  }
  return vec2(0.0);
}

// A voxel is usable when inside the volume, observed (weight > 0) with a finite value and, if
// asked, not truncated at ±μ.
bool usable(ivec3 ijk, out float tsdf_m) {
  tsdf_m = 0.0;
  const ivec3 dims = ivec3(pc.dims_planes.xyz);
  if (any(lessThan(ijk, ivec3(0))) || any(greaterThanEqual(ijk, dims))) return false;
  const uint planes = pc.dims_planes.w;
  const uint slab = uint(ijk.x) / planes;
  const uint local_i = uint(ijk.x) - slab * planes;
  const vec2 voxel = load_slab(slab, (local_i * uint(dims.y) + uint(ijk.y)) * uint(dims.z) + uint(ijk.z));
  tsdf_m = voxel.x;
  if (!(voxel.y > 0.0) || isnan(voxel.x) || isinf(voxel.x)) return false;
  return !(pc.clamp_distance_fill_truncated.w != 0u && abs(voxel.x) >= pc.params.y);
}

bool is_observed(uint cell) { return (cell_observed[cell >> 5] & (1u << (cell & 31u))) != 0u; }

ivec3 cell_offset(uint cell, uint n) { return ivec3(int(cell / (n * n)), int((cell / n) % n), int(cell % n)); }

// Sum of v over the workgroup; every invocation gets the total. Call in uniform control flow.
vec4 workgroup_sum(vec4 v) {
  const uint tid = gl_LocalInvocationID.x;
  reduction[tid] = v;
  barrier();
  for (uint stride = kForceLocalSize / 2u; stride > 0u; stride >>= 1u) {
    if (tid < stride) reduction[tid] += reduction[tid + stride];
    barrier();
  }
  const vec4 total = reduction[0];
  barrier();
  return total;
}

// §III-A.3 brute-force fill: each unobserved cell takes (distance to its source) + (source
// value); the source is the nearest observed cell (the paper) or the one minimising
// value + distance (first arrival); ties → lowest index, as on the CPU.
//
// llvmpipe (lavapipe) stops a loop after a fixed number of iterations counted over the whole
// invocation (found at n = 13: 35 cells × 2197 sources per invocation silently truncated the
// fill). The source loop therefore tests kFillUnroll sources per iteration, which keeps every
// loop of this shader far below that limit up to n = 15 (53 × 211 ≈ 11 k iterations).
#define kFillUnroll 16u
void consider_source(uint o, uint cells, ivec3 cu, float spacing_m, uint rule, inout int best_d2,
                     inout float best_key, inout uint best) {
  if (o >= cells || !is_observed(o)) return;
  const ivec3 d = cu - cell_offset(o, pc.n_step_count_cells.x);
  const int d2 = d.x * d.x + d.y * d.y + d.z * d.z;
  if (rule == kFillNearestSource) {
    if (d2 < best_d2) { best_d2 = d2; best = o; }
  } else {
    const float key = cell_value[o] + spacing_m * sqrt(float(d2));
    if (key < best_key) { best_key = key; best_d2 = d2; best = o; }
  }
}

#define FF_CONSIDER(q) consider_source(o0 + (q), cells, cu, spacing_m, rule, best_d2, best_key, best)

void wavefront_fill(uint n, uint cells, float spacing_m, uint rule) {
  for (uint u = gl_LocalInvocationID.x; u < cells; u += kForceLocalSize) {
    if (is_observed(u)) continue;
    const ivec3 cu = cell_offset(u, n);
    int best_d2 = 0x7fffffff;
    float best_key = 3.0e38;
    uint best = 0u;
    for (uint o0 = 0u; o0 < cells; o0 += kFillUnroll) {  // sources in ascending index order
      FF_CONSIDER(0u); FF_CONSIDER(1u); FF_CONSIDER(2u); FF_CONSIDER(3u);
      FF_CONSIDER(4u); FF_CONSIDER(5u); FF_CONSIDER(6u); FF_CONSIDER(7u);
      FF_CONSIDER(8u); FF_CONSIDER(9u); FF_CONSIDER(10u); FF_CONSIDER(11u);
      FF_CONSIDER(12u); FF_CONSIDER(13u); FF_CONSIDER(14u); FF_CONSIDER(15u);
    }
    cell_value[u] = spacing_m * sqrt(float(best_d2)) + cell_value[best];
  }
}

// kFillPlaneFit: weighted least squares C ≈ c0 + g·x over the observed cells (weights k⊗k⊗k, x in
// samples) by Cholesky of the 4×4 normal equations; every invocation solves the same system.
bool plane_fit(uint n, uint cells, out vec4 coeffs) {
  const int h = int(n - 1u) / 2;
  vec4 s0 = vec4(0), s1 = vec4(0), s2 = vec4(0), s3 = vec4(0);
  for (uint cell = gl_LocalInvocationID.x; cell < cells; cell += kForceLocalSize) {
    if (!is_observed(cell)) continue;
    const ivec3 abc = cell_offset(cell, n);
    const float w = k_smooth[abc.x] * k_smooth[abc.y] * k_smooth[abc.z];
    const vec3 x = vec3(abc - ivec3(h));
    const float c = cell_value[cell];
    s0 += w * vec4(1.0, x.x, x.y, x.z);                  // A[0][0..3]
    s1 += w * vec4(x.x * x.x, x.y * x.x, x.y * x.y, x.z * x.x);  // A11 A21 A22 A31
    s2 += w * vec4(x.z * x.y, x.z * x.z, c, c * x.x);            // A32 A33 rhs0 rhs1
    s3 += w * vec4(c * x.y, c * x.z, 0.0, 0.0);                  // rhs2 rhs3
  }
  s0 = workgroup_sum(s0);
  s1 = workgroup_sum(s1);
  s2 = workgroup_sum(s2);
  s3 = workgroup_sum(s3);
  float A[4][4];
  A[0][0] = s0.x; A[1][0] = s0.y; A[2][0] = s0.z; A[3][0] = s0.w;
  A[1][1] = s1.x; A[2][1] = s1.y; A[2][2] = s1.z; A[3][1] = s1.w;
  A[3][2] = s2.x; A[3][3] = s2.y;
  const float rhs[4] = float[4](s2.z, s2.w, s3.x, s3.y);
  float L[4][4];
  for (int j = 0; j < 4; ++j) {
    float pivot = A[j][j];
    for (int k = 0; k < j; ++k) pivot -= L[j][k] * L[j][k];
    if (!(pivot > pc.params.w * A[j][j])) { coeffs = vec4(0); return false; }
    L[j][j] = sqrt(pivot);
    for (int i = j + 1; i < 4; ++i) {
      float v = A[i][j];
      for (int k = 0; k < j; ++k) v -= L[i][k] * L[j][k];
      L[i][j] = v / L[j][j];
    }
  }
  float y[4], x[4];
  for (int i = 0; i < 4; ++i) {
    y[i] = rhs[i];
    for (int k = 0; k < i; ++k) y[i] -= L[i][k] * y[k];
    y[i] /= L[i][i];
  }
  for (int i = 3; i >= 0; --i) {
    x[i] = y[i];
    for (int k = i + 1; k < 4; ++k) x[i] -= L[k][i] * x[k];
    x[i] /= L[i][i];
  }
  coeffs = vec4(x[0], x[1], x[2], x[3]);
  return true;
}

// Trilinear d over the 8 voxel centres around p (u in voxel units); false when a corner with
// non-zero weight is unusable.
bool trilinear(vec3 u, out float d_m) {
  const vec3 t = u - 0.5;
  const vec3 fl = floor(t);
  const ivec3 i0 = ivec3(fl);
  const vec3 f = t - fl;
  float sum = 0.0;
  d_m = 0.0;
  for (int corner = 0; corner < 8; ++corner) {
    const ivec3 bit = ivec3((corner >> 2) & 1, (corner >> 1) & 1, corner & 1);
    const vec3 w3 = mix(1.0 - f, f, vec3(bit));
    const float w = w3.x * w3.y * w3.z;
    if (w == 0.0) continue;
    float v;
    if (!usable(i0 + bit, v)) return false;
    sum += w * v;
  }
  d_m = sum;
  return true;
}

float clamp_force(float d_m, uint shape, float f_max) {
  if (shape == kClampHard) return d_m <= 1.0 / f_max ? f_max : 1.0 / d_m;
  if (d_m <= 0.0) return f_max;
  return f_max * tanh(min(1.0 / (d_m * f_max), 20.0));
}

void write_result(uint point, vec3 force, float d, vec3 g, float fraction, uint status, uint filled, uint count) {
  if (gl_LocalInvocationID.x != 0u) return;
  results[point].force_d = vec4(force, d);
  results[point].gradient_fraction = vec4(g, fraction);
  results[point].status_filled_count = uvec4(status, filled, count, 0u);
}

void main() {
  const uint point = gl_WorkGroupID.x;
  const uint tid = gl_LocalInvocationID.x;
  const uint n = pc.n_step_count_cells.x;
  const int step = int(pc.n_step_count_cells.y);
  const uint cells = n * n * n;
  const int h = int(n - 1u) / 2;
  const float voxel_m = pc.min_corner_voxel.w;
  const vec3 p_W = p_cp_W[point].xyz;
  // Voxel coordinates: voxel i spans [i, i + 1) and has its centre at i + ½.
  const vec3 u = (p_W - pc.min_corner_voxel.xyz) / voxel_m;
  const vec3 dims = vec3(pc.dims_planes.xyz);
  if (any(lessThan(u, vec3(0.0))) || any(greaterThanEqual(u, dims))) {
    write_result(point, vec3(0), 0.0, vec3(0), 0.0, kStatusOutsideVolume, 0u, 0u);
    return;  // uniform across the workgroup
  }
  const ivec3 centre = ivec3(floor(u));

  // 1–2. Gather with step s; count observed cells.
  for (uint w = tid; w < kForceMaskWords; w += kForceLocalSize) cell_observed[w] = 0u;
  if (tid == 0u) observed_count = 0u;
  barrier();
  for (uint cell = tid; cell < cells; cell += kForceLocalSize) {
    float v;
    const bool ok = usable(centre + step * (cell_offset(cell, n) - ivec3(h)), v);
    cell_value[cell] = ok ? v : 0.0;
    if (ok) {
      atomicOr(cell_observed[cell >> 5], 1u << (cell & 31u));
      atomicAdd(observed_count, 1u);
    }
  }
  barrier();
  const uint count = observed_count;
  const float fraction = float(count) / float(cells);
  if (count < pc.n_step_count_cells.w) {  // §III-A.3: below v the fill does not run
    write_result(point, vec3(0), 0.0, vec3(0), fraction, kStatusInsufficientlyObserved, 0u, count);
    return;
  }

  // 3. Complete the unobserved cells.
  const float spacing_m = float(step) * voxel_m;
  const uint fill = pc.clamp_distance_fill_truncated.z;
  const uint filled = count < cells ? 1u : 0u;
  // The plane fit's slope is the gradient when it ran; a failed fit (coplanar observed cells,
  // only possible for v < ½) leaves no direction, as on the CPU.
  const bool convolve = filled == 0u || fill != kFillPlaneFit;
  vec3 g = vec3(0);
  if (filled != 0u) {
    bool fill_by_wavefront = fill != kFillPlaneFit;
    if (fill == kFillPlaneFit) {
      vec4 coeffs;
      if (plane_fit(n, cells, coeffs)) {
        g = coeffs.yzw / spacing_m;
        for (uint cell = tid; cell < cells; cell += kForceLocalSize) {
          if (is_observed(cell)) continue;
          const vec3 x = vec3(cell_offset(cell, n) - ivec3(h));
          cell_value[cell] = coeffs.x + dot(coeffs.yzw, x);
        }
      } else {
        fill_by_wavefront = true;  // degenerate layout: nearest-source fill, d still read
      }
    }
    if (fill_by_wavefront) wavefront_fill(n, cells, spacing_m, fill == kFillMinArrival ? kFillMinArrival : kFillNearestSource);
    barrier();
  }

  // 4. eq. 7–8: ∇C = Σ (K_x, K_y, K_z)·C at the centre, K_x[a,b,c] = dk[a]·k[b]·k[c] …
  if (convolve) {
    vec4 partial = vec4(0);
    for (uint cell = tid; cell < cells; cell += kForceLocalSize) {
      const ivec3 abc = cell_offset(cell, n);
      const vec3 k = vec3(k_smooth[abc.x], k_smooth[abc.y], k_smooth[abc.z]);
      const vec3 dk = vec3(k_deriv[abc.x], k_deriv[abc.y], k_deriv[abc.z]);
      partial.xyz += cell_value[cell] * vec3(dk.x * k.y * k.z, k.x * dk.y * k.z, k.x * k.y * dk.z);
    }
    g = workgroup_sum(partial).xyz / spacing_m;
  }
  if (tid != 0u) return;

  // 5. d and eq. 6.
  uint status = 0u;
  float d_m = cell_value[cells / 2u];
  if (pc.clamp_distance_fill_truncated.y == kDistanceTrilinear) {
    float tri;
    if (trilinear(u, tri)) {
      d_m = tri;
    } else {
      status |= kStatusDistanceFallback;
    }
  }
  const float g_norm = length(g);
  if (!(g_norm >= pc.params.z)) {  // flat neighbourhood: no direction, zero force
    status |= kStatusZeroGradient;
    if (d_m <= 0.0) status |= kStatusInsideObject;
    write_result(point, vec3(0), d_m, g, fraction, status, filled, count);
    return;
  }
  // eq. 6: Ψ(1/d) along ĝ; d ≤ 0 pushes out at F_max, or with codec.y = 1 (eq. 6 as printed,
  // InsideForce::kAsPrinted) d < 0 gives −Ψ(1/|d|)·ĝ.
  const bool as_printed = pc.codec.y != 0.0 && d_m < 0.0;
  const vec3 force = (as_printed ? -1.0 : 1.0) *
                     clamp_force(as_printed ? -d_m : d_m, pc.clamp_distance_fill_truncated.x, pc.params.x) *
                     (g / g_norm);
  status |= kStatusOk;
  if (d_m <= 0.0) status |= kStatusInsideObject;
  write_result(point, force, d_m, g, fraction, status, filled, count);
}
