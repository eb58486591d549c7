// The merge rules of paper §III-A (eq. 1–5), one function per voxel update. Twin of
// merge_observation() in engine/src/integration/cpu_projective_integrator.cpp; docs/merging.md explains each rule.
#ifndef FORCEFIELD_MERGE_GLSL
#define FORCEFIELD_MERGE_GLSL

// voxel = (tsdf_m, weight); f_m = truncated observation; returns the merged voxel.
// w_free = exp(−n), the exp weight of a free-space observation (f = μ), hoisted by the caller:
// most updated voxels are free space, and exp() is the costliest step of the update.
vec2 ff_merge(vec2 voxel, float f_m, uint scheme, float mu_m, float exp_n, float max_weight, float w_free) {
  float cap = max_weight > 0.0 ? max_weight : 3.0e38;
  if (scheme == kMergeMinimum) {
    // Keep the observation nearest the surface (smallest |f|); weight counts observations.
    float tsdf = (voxel.y <= 0.0 || abs(f_m) < abs(voxel.x)) ? f_m : voxel.x;
    return vec2(tsdf, min(voxel.y + 1.0, cap));
  }
  // eq. 5 read with |f|: exp(-n |f| / mu); average uses weight 1 (eq. 4).
  float w_obs = 1.0;
  if (scheme == kMergeExp) w_obs = f_m >= mu_m ? w_free : exp(-exp_n * abs(f_m) / mu_m);
  float w_sum = voxel.y + w_obs;
  // eq. 1–2: running weighted mean.
  return vec2((voxel.y * voxel.x + w_obs * f_m) / w_sum, min(w_sum, cap));
}

#endif
