// forcefield fuse: a TUM-layout depth dataset → TSDF volume (tsdf.npy, weight.npy, volume.json),
// optionally with colour-mapped slice PNGs (--slices, --slices-csv) and a binary PLY mesh of the
// zero crossing (--mesh), both from host/figures and checked before anything is fused.
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "cli/commands.h"
#include "cli/engine_options.h"
#include "cli/option_types.h"
#include "cli/volume_options.h"
#include "dataset/tum_dataset.h"
#include "dataset/volume_io.h"
#include "figures/mesh.h"
#include "figures/slices.h"
#include "forcefield/error.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "util/output_dir.h"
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
  auto app = make_command_app("fuse",
                              "Fuse a depth dataset in the TUM RGB-D layout (depth.txt, depth/*.png, groundtruth.txt,\n"
                              "camera.json) into a TSDF volume; writes tsdf.npy, weight.npy and volume.json to --out.");
  std::filesystem::path dataset_dir, out_dir;
  add_path(*app, "--dataset", dataset_dir, "DIR", "dataset directory")->required();
  add_path(*app, "--out", out_dir, "DIR", "output directory")->required();
  VolumeOptionValues volume_options;
  add_volume_options(*app, volume_options, 256);
  EngineOptionValues engine_options;
  add_engine_options(*app, engine_options);
  TumReadOptions read_options;
  CameraOverrides& overrides = read_options.camera;
  add_real(*app, "--depth-scale", overrides.depth_scale, RealRange::positive(), "UNITS",
           "raw depth units per metre (overrides camera.json; TUM: 5000)");
  add_real(*app, "--fx", overrides.fx, RealRange::positive(), "PX", "override camera.json fx");
  add_real(*app, "--fy", overrides.fy, RealRange::positive(), "PX", "override camera.json fy");
  add_real(*app, "--cx", overrides.cx, RealRange::finite(), "PX", "override camera.json cx");
  add_real(*app, "--cy", overrides.cy, RealRange::finite(), "PX", "override camera.json cy");
  add_real(*app, "--min-depth-m", overrides.min_depth_m, RealRange::non_negative(), "METRES",
           "pixels at or below this depth are invalid (default camera.json or 0)");
  add_real(*app, "--max-depth-m", overrides.max_depth_m, RealRange::positive(), "METRES",
           "pixels beyond this depth are invalid (default camera.json or 10)");
  std::optional<int64_t> max_frames;
  add_int(*app, "--max-frames", max_frames, IntRange{1, kMaxCount}, "N", "fuse at most N frames");
  int64_t stride = 1;
  add_int(*app, "--stride", stride, IntRange{1, kMaxCount}, "N", "fuse every N-th frame");
  std::optional<std::string> slices_text;
  CLI::Option* slices_option =
      add_text(*app, "--slices", slices_text, "LIST",
               "also write colour-mapped slice PNGs, comma-separated AXIS:INDEX (voxel index) or AXIS@METRES\n"
               "(world coordinate), e.g. x:256,z@0.05 -> <out>/slice_x_256.png ... (colour scale +/-mu)");
  bool slices_csv = false, write_mesh = false;
  CLI::Option* slices_csv_option =
      add_flag(*app, "--slices-csv", slices_csv,
               "with --slices, also write each slice as CSV (i,j,tsdf_m,weight) next to its PNG");
  add_flag(*app, "--allow-outside-paths", read_options.allow_outside_paths,
           "accept depth.txt paths that are absolute or lead outside --dataset");
  add_flag(*app, "--mesh", write_mesh,
           "also write <out>/mesh.ply: binary PLY triangle mesh of the zero crossing (unobserved voxels skipped)");
  if (!parse_command_line(*app, argv)) return 0;
  // Checked before the dataset is read: an unusable --out fails at once, not after every frame.
  OutputDir output(out_dir, "fuse");
  output.protect_input(dataset_dir, "--dataset");
  if (given(slices_csv_option) && !given(slices_option)) {
    warn_ignored(*app, "--slices-csv", "does nothing without --slices");
  }
  if (overrides.min_depth_m && overrides.max_depth_m && !(*overrides.min_depth_m < *overrides.max_depth_m)) {
    throw Error(ErrorCode::kInvalidArgument, "--min-depth-m " + format_real(*overrides.min_depth_m) +
                                                 " must be smaller than --max-depth-m " +
                                                 format_real(*overrides.max_depth_m));
  }

  const TumDataset dataset = load_tum_dataset(dataset_dir, read_options);
  for (const std::string& warning : dataset.warnings) std::fprintf(stderr, "fuse: warning: %s\n", warning.c_str());
  const Intrinsics& K = dataset.camera.K;
  IntegrationParams params;
  params.min_depth_m = dataset.camera.min_depth_m.value_or(0.0);
  params.max_depth_m = dataset.camera.max_depth_m.value_or(10.0);
  if (!(params.min_depth_m < params.max_depth_m)) {
    throw Error(ErrorCode::kInvalidArgument, "the depth range is empty: min " + format_real(params.min_depth_m) +
                                                 " m >= max " + format_real(params.max_depth_m) +
                                                 " m (from --min-depth-m, --max-depth-m or camera.json)");
  }
  validate(params);
  std::vector<const DatasetFrame*> frames;
  for (size_t f = 0; f < dataset.frames.size(); f += static_cast<size_t>(stride)) frames.push_back(&dataset.frames[f]);
  if (max_frames && frames.size() > static_cast<size_t>(*max_frames)) frames.resize(static_cast<size_t>(*max_frames));

  const DepthImage first = load_depth_png(frames.front()->depth_path, dataset.camera.depth_scale, &K);
  const VolumeConfig config =
      volume_config_from(*app, volume_options, first_frame_center_W(first, K, frames.front()->T_W_C));
  // The outputs asked for besides the volume, validated against the volume before fusing.
  std::vector<SliceSpec> slices;
  if (slices_text) {
    try {
      slices = parse_slice_specs(*slices_text, config);
    } catch (const Error& e) {
      throw Error(e.code(), std::string("--slices: ") + e.what());
    }
  }
  Engine engine(engine_options_from(engine_options));
  TsdfVolume volume(engine, config);
  ProjectiveIntegrator integrator(engine, volume);
  // The arrays dominate what is written (slices and the mesh are a small fraction of them).
  output.require_free_space(volume_dir_bytes(config), "the volume");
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
  fail_on_validation_messages(engine);
  // The volume, the slices and the mesh go into one new folder that replaces --out in one step.
  std::vector<std::string> written;
  output.write([&](const std::filesystem::path& dir) {
    write_volume_dir(dir, config, data, volume.frames_integrated());
    for (const SliceSpec& spec : slices) {
      SliceFigureOptions options;
      options.scale_m = config.truncation_distance_m;
      options.write_csv = slices_csv;
      const std::string png = "slice_" + std::string(to_string(spec.axis)) + "_" + std::to_string(spec.index) + ".png";
      write_slice_png(dir / png, config, data, spec, options);
      written.push_back((out_dir / png).string() + (options.write_csv ? " (and .csv)" : ""));
    }
    if (write_mesh) {
      const TriangleMesh mesh = write_mesh_ply(dir / "mesh.ply", config, data);
      written.push_back((out_dir / "mesh.ply").string() + " (" + std::to_string(mesh.vertices_W.size()) +
                        " vertices, " + std::to_string(mesh.faces.size()) + " triangles)");
    }
  });
  for (const std::string& line : written) std::printf("fuse: wrote %s\n", line.c_str());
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
