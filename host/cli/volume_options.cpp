#include "cli/volume_options.h"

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

}  // namespace forcefield::cli
