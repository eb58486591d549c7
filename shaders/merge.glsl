// The merge rules of paper §III-A (eq. 1–5), one function per voxel update. Twin of
// merge_observation() in engine/src/integration/cpu_projective_integrator.cpp; docs/merging.md explains each rule.
#ifndef FORCEFIELD_MERGE_GLSL
#define FORCEFIELD_MERGE_GLSL

// voxel = (tsdf_m, weight); f_m = truncated observation; returns the merged voxel.
// w_free = exp(−n), the exp weight of a free-space observation (f = μ), hoisted by the caller:
// most updated voxels are free space, and exp() is the costliest step of the update.
// readings: kReading* bits (shared_types.h), the paper-literal readings of eq. 3 and eq. 5.
vec2 ff_merge(vec2 voxel, float f_m, uint scheme, uint readings, float mu_m, float exp_n, float max_weight,
              float w_free) {
  float cap = max_weight > 0.0 ? max_weight : 3.0e38;
  if (scheme == kMergeMinimum) {
    // Keep the observation nearest the surface (smallest |f|); weight counts observations.
    float tsdf = (voxel.y <= 0.0 || abs(f_m) < abs(voxel.x)) ? f_m : voxel.x;
    return vec2(tsdf, min(voxel.y + 1.0, cap));
  }
  // eq. 5 read with |f|: exp(-n |f| / mu); as printed (kReadingExpAsPrinted): exp(-n f / mu).
  // Average uses weight 1 (eq. 4).
  float w_obs = 1.0;
  if (scheme == kMergeExp) {
    const float f_read = (readings & kReadingExpAsPrinted) != 0u ? f_m : abs(f_m);
    w_obs = f_m >= mu_m ? w_free : exp(-exp_n * f_read / mu_m);
  }
  // eq. 3 literally (kReadingFirstWeightOne): an unobserved voxel's first observation gets weight 1.
  if ((readings & kReadingFirstWeightOne) != 0u && voxel.y <= 0.0) w_obs = 1.0;
  float w_sum = voxel.y + w_obs;
  // eq. 1–2: running weighted mean.
  return vec2((voxel.y * voxel.x + w_obs * f_m) / w_sum, min(w_sum, cap));
}

#endif
