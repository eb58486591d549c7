#include "cli/force_options.h"

#include "cli/option_types.h"

namespace forcefield::cli {

void add_force_options(CLI::App& app, ForceOptionValues& v) {
  add_int(app, "--n", v.n, IntRange{3, kMaxNeighbourhoodSize, true}, "N", "neighbourhood size n");
  // The upper bound keeps n·step, the kernel's reach in voxels, inside int32.
  add_int(app, "--step", v.step, IntRange{1, kMaxVoxelsPerAxis}, "S",
          "step s: sample every s-th voxel (the paper's 2)");
  v.sigma_option = add_real(app, "--sigma", v.sigma_samples, RealRange::positive(), "SAMPLES",
                            "Gaussian sigma in samples (default n/6)");
  add_real(app, "--min-observed", v.params.min_observed_fraction, RealRange::between(0.0, 1.0, true), "V",
           "fraction v of observed cells needed");
  add_real(app, "--f-max", v.params.f_max, RealRange::positive(), "F", "saturation F_max of the clamp Psi, 1/m");
  add_choice(app, "--clamp", v.clamp, {"hard", "tanh"}, "force clamp", "shape of Psi");
  add_choice(app, "--distance", v.distance, {"trilinear", "nearest"}, "distance sampling",
             "how d is read at the point");
  add_choice(app, "--fill", v.fill, {"plane", "nearest", "arrival"}, "fill rule",
             "completion of unobserved cells (nearest = paper)");
  add_flag(app, "--truncated-unobserved", v.params.truncated_as_unobserved,
           "treat cells at +-mu as unobserved (and fill them)");
  add_real(app, "--wrench-max", v.wrench_max, RealRange::positive(), "F",
           "clamp of the wrench magnitude f_max, force units 1/m");
}

ForceParams force_params_from(const ForceOptionValues& v) {
  ForceParams params = v.params;
  params.n = static_cast<int32_t>(v.n);
  params.step = static_cast<int32_t>(v.step);
  params.sigma_samples = v.sigma_samples.value_or(default_sigma_samples(params.n));
  params.clamp = parse_force_clamp(v.clamp);
  params.distance = parse_distance_sampling(v.distance);
  params.fill = parse_fill_rule(v.fill);
  validate(params);
  return params;
}

}  // namespace forcefield::cli
