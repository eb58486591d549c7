#pragma once
// Volume options of the subcommands that build a volume from their options (fuse).
#include <optional>

#include <Eigen/Core>

#include "cli/args.h"
#include "forcefield/volume_config.h"

namespace forcefield::cli {

/// Declares --resolution, --dims, --size-m, --min-corner-m, --truncation-m, --merge, --exp-n,
/// --max-weight, --storage.
void add_volume_options(ArgParser& args);

/// Builds the config from the options. `default_center_W` places the volume when
/// --min-corner-m is absent (the volume is centred on it).
VolumeConfig volume_config_from(const ArgParser& args, const Eigen::Vector3d& default_center_W,
                                int64_t default_resolution);

}  // namespace forcefield::cli
