#pragma once
// Volume and engine options shared by the subcommands that build a volume (fuse, demo).
#include <optional>

#include <Eigen/Core>

#include "cli/args.h"
#include "forcefield/engine.h"
#include "forcefield/volume_config.h"

namespace forcefield::cli {

/// Declares --resolution, --dims, --size-m, --min-corner-m, --truncation-m, --merge, --exp-n,
/// --max-weight, --device, --validate.
void add_volume_options(ArgParser& args);

/// Builds the config from the options. `default_center_W` places the volume when
/// --min-corner-m is absent (the volume is centred on it).
VolumeConfig volume_config_from(const ArgParser& args, const Eigen::Vector3d& default_center_W,
                                int64_t default_resolution);
EngineOptions engine_options_from(const ArgParser& args);

/// A one-line progress report on stderr, at most every `period_s` seconds and on the last item.
class Progress {
 public:
  Progress(const char* what, size_t total, double period_s = 1.0);
  void update(size_t done);

 private:
  const char* what_;
  size_t total_;
  double period_s_;
  double start_s_, last_s_;
};

double now_s();

/// With validation on, any recorded validation message fails the command (Error{kVulkan}).
void fail_on_validation_messages(const Engine& engine);

}  // namespace forcefield::cli
