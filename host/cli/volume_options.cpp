#include "cli/volume_options.h"

#include <chrono>
#include <cstdio>

#include "forcefield/error.h"

namespace forcefield::cli {

void add_volume_options(ArgParser& args) {
  args.option("resolution", "N", "N³ voxels (default: see the command)");
  args.option("dims", "NX,NY,NZ", "voxels along x, y, z (instead of --resolution)");
  args.option("size-m", "METRES", "edge of the (cubic-voxel) volume along x in metres (default 1.2, the paper's)");
  args.option("min-corner-m", "X,Y,Z", "world position of the volume's min corner (default: centred on the scene)");
  args.option("truncation-m", "METRES", "truncation distance μ in metres (default 0.15, the paper's)");
  args.option("merge", "SCHEME", "average | minimum | exp (default exp)");
  args.option("exp-n", "N", "parameter n of the exp weighting, eq. 5 (default 3, the paper's best)");
  args.option("max-weight", "W", "cap on the accumulated weight (default 0 = no cap)");
  args.option("storage", "LAYOUT", "float32 (8 B/voxel, default) | compact16 (4 B/voxel: int16 tsdf, binary16 weight)");
  args.option("device", "SUBSTRING", "use the Vulkan device whose name contains SUBSTRING (or FORCEFIELD_DEVICE)");
  args.flag("validate", "enable the Khronos validation layer (or FORCEFIELD_VALIDATION=1)");
}

VolumeConfig volume_config_from(const ArgParser& args, const Eigen::Vector3d& default_center_W,
                                int64_t default_resolution) {
  VolumeConfig c;
  if (args.has("dims") && args.has("resolution")) {
    throw Error(ErrorCode::kInvalidArgument, "give either --resolution or --dims, not both");
  }
  if (const auto dims = args.get_triple("dims")) {
    for (int a = 0; a < 3; ++a) {
      const double d = (*dims)[static_cast<size_t>(a)];
      if (d != static_cast<double>(static_cast<int64_t>(d))) {
        throw Error(ErrorCode::kInvalidArgument, "--dims must be integers");
      }
      c.dims[static_cast<size_t>(a)] = static_cast<int64_t>(d);
    }
  } else {
    const long long n = args.get_int("resolution").value_or(default_resolution);
    c.dims = {n, n, n};
  }
  const double size_m = args.get_double("size-m").value_or(1.2);
  c.voxel_size_m = c.dims[0] > 0 ? size_m / static_cast<double>(c.dims[0]) : 0.0;
  c.truncation_distance_m = args.get_double("truncation-m").value_or(0.15);
  c.merge = parse_merge_scheme(args.get("merge", "exp"));
  c.exp_n = args.get_double("exp-n").value_or(3.0);
  c.max_weight = args.get_double("max-weight").value_or(0.0);
  c.storage = parse_voxel_storage(args.get("storage", "float32"));
  if (const auto corner = args.get_triple("min-corner-m")) {
    c.min_corner_m = Eigen::Vector3d((*corner)[0], (*corner)[1], (*corner)[2]);
  } else {
    const Eigen::Vector3d extent_m(double(c.dims[0]), double(c.dims[1]), double(c.dims[2]));
    c.min_corner_m = default_center_W - 0.5 * c.voxel_size_m * extent_m;
  }
  validate(c);
  return c;
}

EngineOptions engine_options_from(const ArgParser& args) {
  EngineOptions o;
  o.device_substring = args.get("device", "");
  o.enable_validation = args.has("validate");
  return o;
}

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

Progress::Progress(const char* what, size_t total, double period_s)
    : what_(what), total_(total), period_s_(period_s), start_s_(now_s()), last_s_(start_s_) {}

void Progress::update(size_t done) {
  const double t = now_s();
  if (done < total_ && t - last_s_ < period_s_) return;
  last_s_ = t;
  const double elapsed = t - start_s_;
  const double rate = elapsed > 0 ? double(done) / elapsed : 0.0;
  const double eta = rate > 0 ? double(total_ - done) / rate : 0.0;
  std::fprintf(stderr, "\r%s %zu/%zu (%.1f/s, %.0f s left)   ", what_, done, total_, rate, eta);
  if (done >= total_) std::fprintf(stderr, "\n");
  std::fflush(stderr);
}

}  // namespace forcefield::cli

namespace forcefield::cli {

void fail_on_validation_messages(const Engine& engine) {
  const auto messages = engine.validation_messages();
  if (messages.empty()) return;
  std::string text = std::to_string(messages.size()) + " Vulkan validation message(s):";
  for (const auto& m : messages) text += "\n  " + m;
  throw Error(ErrorCode::kVulkan, text);
}

}  // namespace forcefield::cli
