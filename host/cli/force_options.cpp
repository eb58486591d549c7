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
  v.clamp_option = add_choice(app, "--clamp", v.clamp, {"hard", "tanh"}, "force clamp", "shape of Psi (hard = paper)");
  v.distance_option = add_choice(app, "--distance", v.distance, {"trilinear", "nearest"}, "distance sampling",
                                 "how d is read at the point (nearest = paper)");
  v.fill_option = add_choice(app, "--fill", v.fill, {"plane", "nearest", "arrival"}, "fill rule",
                             "completion of unobserved cells (nearest = paper)");
  v.truncated_option = add_flag(app, "--truncated-unobserved", v.params.truncated_as_unobserved,
                                "treat cells at +-mu as unobserved (and fill them; paper)");
  v.inside_option = add_choice(app, "--inside", v.inside, {"push-out", "as-printed"}, "inside force",
                               "force for d <= 0: F_max out of the obstacle, or eq. 6's sign (as-printed = paper)");
  add_real(app, "--wrench-max", v.wrench_max, RealRange::positive(), "F",
           "clamp of the wrench magnitude f_max, force units 1/m");
  v.wrench_mean_option = add_choice(app, "--wrench-mean", v.wrench_mean, {"contributing", "all"}, "wrench mean",
                                    "eq. 16 averages over the points with a force, or over all points (all = paper)");
  add_flag(app, "--paper-literal", v.paper_literal,
           "every documented reading of the paper taken literally (docs/paper_literal.md); options given beside it "
           "override");
}

ForceParams force_params_from(const ForceOptionValues& v) {
  ForceParams params = v.params;
  params.n = static_cast<int32_t>(v.n);
  params.step = static_cast<int32_t>(v.step);
  params.sigma_samples = v.sigma_samples.value_or(default_sigma_samples(params.n));
  params.clamp = parse_force_clamp(v.clamp);
  params.distance = parse_distance_sampling(v.distance);
  params.fill = parse_fill_rule(v.fill);
  params.inside = parse_inside_force(v.inside);
  params.wrench_mean = parse_wrench_mean(v.wrench_mean);
  if (v.paper_literal) {
    // The preset first, then whatever was given explicitly beside it.
    const ForceParams literal = paper_literal(params);
    if (!given(v.clamp_option)) params.clamp = literal.clamp;
    if (!given(v.distance_option)) params.distance = literal.distance;
    if (!given(v.fill_option)) params.fill = literal.fill;
    if (!given(v.inside_option)) params.inside = literal.inside;
    if (!given(v.wrench_mean_option)) params.wrench_mean = literal.wrench_mean;
    params.truncated_as_unobserved = literal.truncated_as_unobserved;
  }
  validate(params);
  return params;
}

}  // namespace forcefield::cli
