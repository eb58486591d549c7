// forcefield fuse: a TUM-layout depth dataset → TSDF volume (tsdf.npy, weight.npy, volume.json),
// optionally with colour-mapped slice PNGs (--slices, --slices-csv) and a binary PLY mesh of the
// zero crossing (--mesh), both from host/figures and checked before anything is fused.
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "cli/commands.h"
#include "cli/engine_options.h"
#include "cli/volume_options.h"
#include "dataset/tum_dataset.h"
#include "dataset/volume_io.h"
#include "figures/mesh.h"
#include "figures/slices.h"
#include "forcefield/error.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "util/progress.h"

namespace forcefield::cli {
namespace {

// Where to centre the volume when --min-corner-m is not given: the median of the first frame's
// back-projected valid pixels (in the world frame), i.e. what the camera looks at.
Eigen::Vector3d first_frame_center_W(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C) {
  std::vector<double> xs, ys, zs;
  for (int v = 0; v < depth.height; v += 4) {
    for (int u = 0; u < depth.width; u += 4) {
      const double d = depth.at(u, v);
      if (!(std::isfinite(d) && d > 0)) continue;
      const Eigen::Vector3d p_C = unproject(K, u, v, d);
      const Eigen::Vector3d p_W = T_W_C.topLeftCorner<3, 3>() * p_C + T_W_C.topRightCorner<3, 1>();
      xs.push_back(p_W.x());
      ys.push_back(p_W.y());
      zs.push_back(p_W.z());
    }
  }
  if (xs.empty()) return T_W_C.topRightCorner<3, 1>();
  auto median = [](std::vector<double>& a) {
    std::nth_element(a.begin(), a.begin() + long(a.size() / 2), a.end());
    return a[a.size() / 2];
  };
  return {median(xs), median(ys), median(zs)};
}

}  // namespace

int cmd_fuse(const std::vector<std::string>& argv) {
  ArgParser args("fuse",
                 "Fuse a depth dataset in the TUM RGB-D layout (depth.txt, depth/*.png, groundtruth.txt,\n"
                 "camera.json) into a TSDF volume; writes tsdf.npy, weight.npy and volume.json to --out.");
  args.option("dataset", "DIR", "dataset directory (required)");
  args.option("out", "DIR", "output directory (required)");
  add_volume_options(args);
  add_engine_options(args);
  args.option("depth-scale", "UNITS", "raw depth units per metre (overrides camera.json; TUM: 5000)");
  args.option("fx", "PX", "override camera.json fx");
  args.option("fy", "PX", "override camera.json fy");
  args.option("cx", "PX", "override camera.json cx");
  args.option("cy", "PX", "override camera.json cy");
  args.option("min-depth-m", "METRES", "pixels at or below this depth are invalid (default 0)");
  args.option("max-depth-m", "METRES", "pixels beyond this depth are invalid (default camera.json or 10)");
  args.option("max-frames", "N", "fuse at most N frames");
  args.option("stride", "N", "fuse every N-th frame (default 1)");
  args.option("slices", "LIST",
              "also write colour-mapped slice PNGs, comma-separated AXIS:INDEX (voxel index) or AXIS@METRES\n"
              "(world coordinate), e.g. x:256,z@0.05 -> <out>/slice_x_256.png ... (colour scale +/-mu)");
  args.flag("slices-csv", "with --slices, also write each slice as CSV (i,j,tsdf_m,weight) next to its PNG");
  args.flag("allow-outside-paths", "accept depth.txt paths that are absolute or lead outside --dataset");
  args.flag("mesh",
            "also write <out>/mesh.ply: binary PLY triangle mesh of the zero crossing (unobserved voxels skipped)");
  if (!args.parse(argv)) return 0;

  const std::filesystem::path dataset_dir = args.require("dataset");
  const std::filesystem::path out_dir = args.require("out");
  TumReadOptions read_options;
  CameraOverrides& overrides = read_options.camera;
  overrides.depth_scale = args.get_double("depth-scale");
  overrides.fx = args.get_double("fx");
  overrides.fy = args.get_double("fy");
  overrides.cx = args.get_double("cx");
  overrides.cy = args.get_double("cy");
  overrides.min_depth_m = args.get_double("min-depth-m");
  overrides.max_depth_m = args.get_double("max-depth-m");
  read_options.allow_outside_paths = args.has("allow-outside-paths");
  const TumDataset dataset = load_tum_dataset(dataset_dir, read_options);
  for (const std::string& warning : dataset.warnings) std::fprintf(stderr, "fuse: warning: %s\n", warning.c_str());
  const Intrinsics& K = dataset.camera.K;
  IntegrationParams params;
  params.min_depth_m = dataset.camera.min_depth_m.value_or(0.0);
  params.max_depth_m = dataset.camera.max_depth_m.value_or(10.0);
  validate(params);
  const long long stride = args.get_int("stride").value_or(1);
  if (stride < 1) throw Error(ErrorCode::kInvalidArgument, "--stride must be >= 1");
  std::vector<const DatasetFrame*> frames;
  for (size_t f = 0; f < dataset.frames.size(); f += static_cast<size_t>(stride)) frames.push_back(&dataset.frames[f]);
  if (const auto max_frames = args.get_int("max-frames")) {
    if (*max_frames < 1) throw Error(ErrorCode::kInvalidArgument, "--max-frames must be >= 1");
    if (frames.size() > static_cast<size_t>(*max_frames)) frames.resize(static_cast<size_t>(*max_frames));
  }

  const DepthImage first = load_depth_png(frames.front()->depth_path, dataset.camera.depth_scale, &K);
  const VolumeConfig config = volume_config_from(args, first_frame_center_W(first, K, frames.front()->T_W_C), 256);
  // The outputs asked for besides the volume, validated against the volume before fusing.
  std::vector<SliceSpec> slices;
  if (const auto text = args.get("slices")) slices = parse_slice_specs(*text, config);
  if (args.has("slices-csv") && slices.empty()) {
    throw Error(ErrorCode::kInvalidArgument, "--slices-csv needs --slices");
  }
  Engine engine(engine_options_from(args));
  TsdfVolume volume(engine, config);
  ProjectiveIntegrator integrator(engine, volume);
  std::printf("fuse: %zu frames from %s (%zu without a pose within 20 ms dropped)\n", frames.size(),
              dataset_dir.string().c_str(), dataset.dropped_unassociated);
  std::printf(
      "fuse: volume %lldx%lldx%lld, voxel %.4f m, min corner (%.3f, %.3f, %.3f) m, mu %.3f m, merge %s%s, "
      "%.0f MiB on %s\n",
      (long long)config.dims[0], (long long)config.dims[1], (long long)config.dims[2], config.voxel_size_m,
      config.min_corner_m.x(), config.min_corner_m.y(), config.min_corner_m.z(), config.truncation_distance_m,
      to_string(config.merge), config.merge == MergeScheme::kExp ? (" n=" + std::to_string(config.exp_n)).c_str() : "",
      double(volume.layout().total_bytes) / (1 << 20), engine.device().name.c_str());

  Progress progress("fuse: frame", frames.size());
  double integrate_s = 0;
  const double t0 = now_s();
  for (size_t f = 0; f < frames.size(); ++f) {
    const DepthImage depth = f == 0 ? first : load_depth_png(frames[f]->depth_path, dataset.camera.depth_scale, &K);
    const double t = now_s();
    integrator.integrate(volume, depth, K, frames[f]->T_W_C, params);
    integrate_s += now_s() - t;
    progress.update(f + 1);
  }
  const double total_s = now_s() - t0;
  const VolumeData data = volume.read_all();
  write_volume_dir(out_dir, config, data, volume.frames_integrated());
  fail_on_validation_messages(engine);
  for (const SliceSpec& spec : slices) {
    SliceFigureOptions options;
    options.scale_m = config.truncation_distance_m;
    options.write_csv = args.has("slices-csv");
    const std::filesystem::path png =
        out_dir / ("slice_" + std::string(to_string(spec.axis)) + "_" + std::to_string(spec.index) + ".png");
    write_slice_png(png, config, data, spec, options);
    std::printf("fuse: wrote %s%s\n", png.string().c_str(), options.write_csv ? " (and .csv)" : "");
  }
  if (args.has("mesh")) {
    const std::filesystem::path ply = out_dir / "mesh.ply";
    const TriangleMesh mesh = write_mesh_ply(ply, config, data);
    std::printf("fuse: wrote %s (%zu vertices, %zu triangles)\n", ply.string().c_str(), mesh.vertices_W.size(),
                mesh.faces.size());
  }
  int64_t observed = 0;
  for (float w : data.weight) observed += w > 0;
  std::printf(
      "fuse: %lld frames in %.2f s: %.2f frames/s overall (reading PNGs included), %.2f frames/s integration "
      "alone (%.1f ms/frame)\n",
      (long long)volume.frames_integrated(), total_s, double(frames.size()) / total_s,
      double(frames.size()) / integrate_s, 1e3 * integrate_s / double(frames.size()));
  std::printf("fuse: %lld of %lld voxels observed (%.1f %%); wrote %s/{tsdf.npy,weight.npy,volume.json}\n",
              (long long)observed, (long long)config.voxel_count(),
              100.0 * double(observed) / double(config.voxel_count()), out_dir.string().c_str());
  return 0;
}

}  // namespace forcefield::cli
