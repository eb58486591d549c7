// The merge rules of paper §III-A (eq. 1–5), one function per voxel update. Twin of
// merge_observation() in engine/src/integration/cpu_projective_integrator.cpp; docs/merging.md explains each rule.
#ifndef FORCEFIELD_MERGE_GLSL
#define FORCEFIELD_MERGE_GLSL

// Forgetting: a voxel whose tsdf is at least this holds free space only (a running mean of +μ
// observations can round a few ulps below μ).
float ff_forget_free_m(float mu_m) { return mu_m - mu_m / float(kForgetFreeDivisor); }

// The hidden decay (IntegrationParams::robot_hidden_decay_rate, docs/merging.md "What the robot
// hides"): a voxel behind the robot that holds a surface (weight > 0, tsdf < ff_forget_free_m;
// the caller tests both) keeps the fraction keep = 1 − λ_h of its weight, and is unobserved again
// once that falls below one observation's. Twin of hidden_decay() in cpu_projective_integrator.cpp.
vec2 ff_hidden_decay(vec2 voxel, float keep) {
  const float decayed = voxel.y * keep;
  return decayed >= float(kForgetClearWeight) ? vec2(voxel.x, decayed) : vec2(0.0);
}

// voxel = (tsdf_m, weight); f_m = truncated observation; returns the merged voxel.
// w_free = exp(−n), the exp weight of a free-space observation (f = μ), hoisted by the caller:
// most updated voxels are free space, and exp() is the costliest step of the update.
// readings: kReading* bits (shared_types.h), the paper-literal readings of eq. 3 and eq. 5.
// forget_q: the forgetting rate λ in fixed point (kForgetRateOne = 1; 0 = off); forget_delta_m:
// its threshold δ (metres); free_around: ff_confidently_free() for this voxel (the caller may pass
// false unless f ≥ μ, the voxel is observed and its tsdf < ff_forget_free_m). came: ff_came() for
// this voxel (IntegrationParams::forget_came; the caller may pass false unless f < ff_forget_free_m
// and the voxel has seen only free space). See below.
vec2 ff_merge(vec2 voxel, float f_m, uint scheme, uint readings, float mu_m, float exp_n, float max_weight,
              float w_free, uint forget_q, float forget_delta_m, bool free_around, bool came) {
  float cap = max_weight > 0.0 ? max_weight : 3.0e38;
  // Forgetting (docs/merging.md, "Forgetting"). A projective observation only bounds a voxel's
  // distance from above, so it cannot contradict a stored value; evidence of change is
  //   gone: the voxel holds a surface at a distance s (its tsdf, below free space) and the frame
  //     sees free space all around it within r = max(δ, s) (free_around: every ray within r of it
  //     reaches at least r beyond it, so nothing is within about r): the claimed surface is not
  //     there. That evidence decays the voxel's weight by 1 − λ and is not merged,
  //     until the weight falls below one observation's; then the history is dropped and the
  //     observation merged as the first;
  //   came: a surface (f < μ) seen in a voxel that has seen only free space, where the camera's
  //     previous frame saw free space all around the point where that surface is now (came; or
  //     always, ForgetCame::kAlways): the observation is its first. The surface is new there, not
  //     a static one that earlier rays passed beside (those keep their free history: it is the
  //     space carving that makes the field's gradient point away from a surface seen edge-on).
  if (forget_q != 0u && voxel.y > 0.0) {
    const float free_m = ff_forget_free_m(mu_m);
    if (f_m >= mu_m && voxel.x < free_m && free_around) {
      const float decayed = voxel.y * (float(kForgetRateOne - forget_q) * (1.0 / float(kForgetRateOne)));
      if (decayed >= float(kForgetClearWeight)) return vec2(voxel.x, decayed);
      voxel = vec2(0.0);
    } else if (came && f_m < free_m && voxel.x >= free_m) {
      voxel = vec2(0.0);
    }
  }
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
