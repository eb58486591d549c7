#include "cli/volume_options.h"

#include <sstream>

#include "cli/option_types.h"
#include "forcefield/error.h"

namespace forcefield::cli {

void add_volume_options(CLI::App& app, VolumeOptionValues& values, int64_t default_resolution) {
  const IntRange voxels{1, kMaxVoxelsPerAxis};
  values.resolution = default_resolution;
  values.resolution_option = add_int(app, "--resolution", values.resolution, voxels, "N", "N³ voxels");
  values.dims_option =
      add_int3(app, "--dims", values.dims, voxels, "NX,NY,NZ", "voxels along x, y, z (instead of --resolution)");
  add_real(app, "--size-m", values.size_m, RealRange::positive(), "METRES",
           "edge of the (cubic-voxel) volume along x in metres (the paper's 1.2)");
  add_real_list(app, "--min-corner-m", values.min_corner_m, 3, RealRange::finite(), "X,Y,Z",
                "world position of the volume's min corner in metres (default: centred on the first frame's view)");
  add_real(app, "--truncation-m", values.truncation_distance_m, RealRange::positive(), "METRES",
           "truncation distance μ in metres, at least one voxel (the paper's 0.15)");
  add_choice(app, "--merge", values.merge, {"average", "minimum", "exp"}, "merge scheme",
             "merge scheme of the observations (docs/merging.md)");
  values.exp_n_option = add_real(app, "--exp-n", values.exp_n, RealRange::positive(), "N",
                                 "parameter n of the exp weighting, eq. 5, with --merge exp (the paper's best 3)");
  add_real(app, "--max-weight", values.max_weight, RealRange::non_negative(), "W",
           "cap on the accumulated weight (0 = no cap)");
  add_choice(app, "--storage", values.storage, {"float32", "compact16"}, "voxel storage",
             "float32 (8 B/voxel) | compact16 (4 B/voxel: int16 tsdf, binary16 weight)");
  add_choice(app, "--exp-weight", values.exp_weight, {"magnitude", "as-printed"}, "eq. 5 reading",
             "exp weight exp(-n|f|/mu), or eq. 5 as printed, exp(-n f/mu) (> 1 inside; docs/paper_literal.md)");
  add_flag(app, "--first-weight-one", values.first_weight_one,
           "eq. 3 literally: a voxel's first observation is stored with weight 1 (changes exp merging only)");
  add_real(app, "--forget-rate", values.forget_rate, RealRange{0.0, 1.0, false, true}, "LAMBDA",
           "forgetting, for scenes that change: the fraction of a voxel's weight each frame that sees free space all\n"
           "around it removes (a surface in free space replaces it at once); 0 = off (docs/merging.md)");
  add_real(app, "--forget-threshold-mu", values.forget_threshold_mu, RealRange{0.0, 2.0, false, true}, "FRACTION",
           "forgetting: the radius of 'all around', in units of mu (surfaces nearer than it are forgotten)");
  add_choice(app, "--forget-came", values.forget_came, {"seen-through", "always"}, "'came' rule",
             "forgetting: a surface in a voxel that has seen only free space replaces its history where the\n"
             "camera's previous frame saw through that surface's place (seen-through), or always (the old rule:\n"
             "it costs a static scan's force directions, docs/dynamic.md)");
}

VolumeConfig volume_config_from(const CLI::App& app, const VolumeOptionValues& values,
                                const Eigen::Vector3d& default_center_W) {
  if (given(values.dims_option) && given(values.resolution_option)) {
    throw Error(ErrorCode::kInvalidArgument, "give either --resolution or --dims, not both");
  }
  VolumeConfig c;
  if (values.dims) {
    c.dims = *values.dims;
  } else {
    c.dims = {values.resolution, values.resolution, values.resolution};
  }
  c.voxel_size_m = values.size_m / static_cast<double>(c.dims[0]);
  c.truncation_distance_m = values.truncation_distance_m;
  if (c.truncation_distance_m < c.voxel_size_m) {
    std::ostringstream os;
    os << "--truncation-m: truncation distance " << c.truncation_distance_m << " m is smaller than one voxel ("
       << c.voxel_size_m << " m = --size-m " << values.size_m << " / " << c.dims[0]
       << " voxels); accepted: at least the voxel size";
    throw Error(ErrorCode::kInvalidArgument, os.str());
  }
  c.merge = parse_merge_scheme(values.merge);
  if (c.merge == MergeScheme::kExp) {
    c.exp_n = values.exp_n;
  } else if (given(values.exp_n_option)) {
    warn_ignored(app, "--exp-n", "applies only with --merge exp, not --merge " + values.merge);
  }
  c.max_weight = values.max_weight;
  c.storage = parse_voxel_storage(values.storage);
  c.exp_weight = parse_exp_weight_reading(values.exp_weight);
  c.first_weight_one = values.first_weight_one;
  if (values.min_corner_m) {
    const std::vector<double>& corner = *values.min_corner_m;
    c.min_corner_m = Eigen::Vector3d(corner[0], corner[1], corner[2]);
  } else {
    const Eigen::Vector3d extent_m(double(c.dims[0]), double(c.dims[1]), double(c.dims[2]));
    c.min_corner_m = default_center_W - 0.5 * c.voxel_size_m * extent_m;
  }
  validate(c);
  return c;
}

}  // namespace forcefield::cli
