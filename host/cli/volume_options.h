#pragma once
// Volume options of the subcommands that build a volume from their options (fuse).
#include <array>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Core>

#include "forcefield/volume_config.h"

namespace forcefield::cli {

/// Forgetting's defaults (docs/merging.md, docs/dynamic.md): `serve`, which fuses a live camera
/// among things that move, forgets by default at kDefaultForgetRate; `fuse` (recorded datasets,
/// compared with the peers and with earlier runs) and the engine do not (rate 0) unless asked.
/// The values were chosen from docs/dynamic.md's measurements.
inline constexpr double kDefaultForgetRate = 0.5;
inline constexpr double kDefaultForgetThresholdMu = 0.5;

/// What the volume options set (defaults: the paper's settings). Value type of one command line:
/// owned and read by the thread that parses it.
struct VolumeOptionValues {
  int64_t resolution = 256;                         // --resolution N: N³ voxels
  std::optional<std::array<int64_t, 3>> dims;       // --dims NX,NY,NZ instead
  double size_m = 1.2;                              // --size-m: edge along x, metres
  std::optional<std::vector<double>> min_corner_m;  // --min-corner-m X,Y,Z (world frame, metres)
  double truncation_distance_m = 0.15;              // --truncation-m: μ, metres
  std::string merge = "exp";                        // --merge
  double exp_n = 3.0;                               // --exp-n: n of eq. 5 (only with --merge exp)
  double max_weight = 0.0;                          // --max-weight: 0 = no cap
  std::string storage = "float32";                  // --storage
  std::string exp_weight = "magnitude";             // --exp-weight: eq. 5's reading (as-printed = paper)
  bool first_weight_one = false;                    // --first-weight-one: eq. 3 literally (paper)
  double forget_rate = 0.0;  // --forget-rate: IntegrationParams::forget_rate (serve sets kDefaultForgetRate)
  double forget_threshold_mu = kDefaultForgetThresholdMu;  // --forget-threshold-mu: δ/μ
  std::string forget_came = "seen-through";                // --forget-came: IntegrationParams::forget_came
  CLI::Option* resolution_option = nullptr;
  CLI::Option* dims_option = nullptr;
  CLI::Option* exp_n_option = nullptr;
};

/// Declares --resolution (default `default_resolution`, shown in --help), --dims, --size-m,
/// --min-corner-m, --truncation-m, --merge, --exp-n, --max-weight, --storage, --exp-weight,
/// --first-weight-one, --forget-rate and --forget-threshold-mu (integration parameters, not stored
/// with the volume).
void add_volume_options(CLI::App& app, VolumeOptionValues& values, int64_t default_resolution);

/// Builds and validates the config. `default_center_W` places the volume when --min-corner-m is
/// absent (the volume is centred on it). --exp-n with a merge other than exp is warned about on
/// stderr and not carried: the config keeps VolumeConfig's default exp_n then, so volume.json
/// does not record it as if it had applied. Throws Error{kInvalidArgument} naming the options.
VolumeConfig volume_config_from(const CLI::App& app, const VolumeOptionValues& values,
                                const Eigen::Vector3d& default_center_W);

}  // namespace forcefield::cli
