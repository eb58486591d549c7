#pragma once
// The force options of the subcommands that compute forces (query, serve): --n, --step, --sigma,
// --min-observed, --f-max, --clamp, --distance, --fill, --truncated-unobserved, --inside, the wrench's
// --wrench-max and --wrench-mean, and --paper-literal (forcefield::paper_literal(): every reading of
// docs/paper_literal.md at once; an option given beside it overrides its value). One declaration,
// so `serve` serves exactly the forces `query` computes.
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "forcefield/force.h"

namespace forcefield::cli {

/// What the force options set (defaults: ForceParams'). Value type of one command line: owned and
/// read by the thread that parses it.
struct ForceOptionValues {
  ForceParams params;
  int64_t n = ForceParams{}.n;
  int64_t step = ForceParams{}.step;
  std::optional<double> sigma_samples;  // default n/6
  std::string clamp = "tanh", distance = "trilinear", fill = "plane", inside = "push-out", wrench_mean = "contributing";
  double wrench_max = 100.0;  // f_max of eq. 18, force units (1/m)
  bool paper_literal = false;
  CLI::Option* sigma_option = nullptr;
  CLI::Option *clamp_option = nullptr, *distance_option = nullptr, *fill_option = nullptr, *inside_option = nullptr,
              *wrench_mean_option = nullptr, *truncated_option = nullptr;
};

void add_force_options(CLI::App& app, ForceOptionValues& values);
/// The validated parameters (Error{kInvalidArgument} naming the field).
ForceParams force_params_from(const ForceOptionValues& values);

}  // namespace forcefield::cli
