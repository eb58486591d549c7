// forcefield demo: the main job for now — render a built-in synthetic scene like the paper's
// (a 5 cm × 10 cm cylinder on a table) from an arc of wrist-camera views with D435-like noise,
// fuse it with each merge scheme on the GPU and report each volume's error against the analytic
// signed distance. (The issue "reproduce the paper's validation" grows this into the full
// experiment with forces and figures.)
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "cli/commands.h"
#include "cli/volume_options.h"
#include "dataset/tum_dataset.h"
#include "dataset/volume_io.h"
#include "forcefield/error.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"

namespace forcefield::cli {

int cmd_demo(const std::vector<std::string>& argv) {
  ArgParser args("demo", "Render a cylinder on a table with D435-like noise, fuse it with every merge scheme and\n"
                         "report the error of each TSDF against the analytic signed distance.");
  args.option("out", "DIR", "output directory (default out/demo)");
  args.option("frames", "N", "number of views along the arc (default 30)");
  args.option("resolution", "N", "N³ voxels over 1.2 m (default 256; the paper uses 512)");
  args.flag("no-noise", "render noise-free depth");
  args.option("device", "SUBSTRING", "use the Vulkan device whose name contains SUBSTRING");
  args.flag("validate", "enable the Khronos validation layer (or FORCEFIELD_VALIDATION=1)");
  if (!args.parse(argv)) return 0;
  const std::filesystem::path out_dir = args.get("out", "out/demo");
  const long long frames = args.get_int("frames").value_or(30);
  const long long resolution = args.get_int("resolution").value_or(256);
  if (frames < 1) throw Error(ErrorCode::kInvalidArgument, "--frames must be >= 1");

  // The scene: table top z = 0 (solid below), cylinder of diameter 5 cm, height 10 cm on it.
  Plane table;
  Cylinder cylinder;
  cylinder.radius_m = 0.025;
  cylinder.height_m = 0.10;
  const Scene scene({Solid(table), Solid(cylinder)});
  Intrinsics K;  // a D435 depth stream at 640×480
  K.width = 640;
  K.height = 480;
  K.fx = K.fy = 615.0;
  K.cx = 319.5;
  K.cy = 239.5;
  const double min_depth_m = 0.1, max_depth_m = 3.0;
  // A wrist-camera-like arc: 45 cm from the cylinder, 35 cm above the table, over 150°.
  const auto poses = orbit_trajectory({0, 0, 0.05}, 0.45, 0.30, -165, -15, static_cast<int>(frames));

  std::printf("demo: rendering %lld views of a 5 cm x 10 cm cylinder on a table (%s)\n", frames,
              args.has("no-noise") ? "noise-free" : "D435 noise: subpixel 0.08, baseline 0.05 m");
  std::vector<DepthImage> depth;
  D435NoiseParams noise;
  Progress render_progress("demo: render", poses.size());
  for (size_t f = 0; f < poses.size(); ++f) {
    DepthImage clean = render_depth(scene, K, poses[f], min_depth_m, max_depth_m);
    depth.push_back(args.has("no-noise") ? clean : apply_d435_noise(clean, K.fx, noise, f));
    render_progress.update(f + 1);
  }
  // The dataset itself, so the same frames can be fed to `forcefield fuse` or other tools.
  std::vector<std::pair<double, Eigen::Matrix4d>> stamped;
  for (size_t f = 0; f < poses.size(); ++f) stamped.emplace_back(1.0 + 0.1 * double(f), poses[f]);
  CameraInfo camera{K, 1000.0, min_depth_m, max_depth_m};
  write_tum_dataset(out_dir / "dataset", camera, stamped, depth);

  EngineOptions engine_options;
  engine_options.device_substring = args.get("device", "");
  engine_options.enable_validation = args.has("validate");
  Engine engine(engine_options);
  std::printf("demo: device %s (%s)\n", engine.device().name.c_str(), engine.device().type.c_str());
  IntegrationParams params{min_depth_m, max_depth_m};
  std::printf("\n%-8s %10s %12s %14s %16s\n", "merge", "ms/frame", "observed %", "MAE band (mm)", "MAE near (mm)");
  for (const MergeScheme merge : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    VolumeConfig config = VolumeConfig::cube(resolution, 1.2, 0.15, Eigen::Vector3d(-0.6, -0.6, -0.3));
    config.merge = merge;
    TsdfVolume volume(engine, config);
    const double t0 = now_s();
    for (size_t f = 0; f < poses.size(); ++f) volume.integrate(depth[f], K, poses[f], params);
    const double ms_per_frame = 1e3 * (now_s() - t0) / double(poses.size());
    const VolumeData data = volume.read_all();
    write_volume_dir(out_dir / to_string(merge), config, data, volume.frames_integrated());
    // Error against the analytic distance over observed voxels in the band (|sdf| < μ), and
    // near the cylinder (within 5 cm of its axis, above the table), where the forces matter.
    double sum_band = 0, sum_near = 0;
    int64_t n_band = 0, n_near = 0, observed = 0;
    for (int64_t i = 0; i < config.dims[0]; ++i)
      for (int64_t j = 0; j < config.dims[1]; ++j)
        for (int64_t k = 0; k < config.dims[2]; ++k) {
          const auto v = static_cast<size_t>(config.linear_index(i, j, k));
          if (data.weight[v] <= 0) continue;
          ++observed;
          const Eigen::Vector3d p_W = config.voxel_center_m(i, j, k);
          const double truth = scene.signed_distance(p_W);
          if (std::abs(truth) >= config.truncation_distance_m) continue;
          const double err = std::abs(data.tsdf_m[v] - truth);
          sum_band += err;
          ++n_band;
          if (p_W.head<2>().norm() < 0.075 && p_W.z() > 0 && p_W.z() < 0.15) {
            sum_near += err;
            ++n_near;
          }
        }
    std::printf("%-8s %10.1f %12.2f %14.2f %16.2f\n", to_string(merge), ms_per_frame,
                100.0 * double(observed) / double(config.voxel_count()), 1e3 * sum_band / double(std::max<int64_t>(n_band, 1)),
                1e3 * sum_near / double(std::max<int64_t>(n_near, 1)));
  }
  fail_on_validation_messages(engine);
  std::printf("\ndemo: wrote the dataset to %s/dataset and each volume to %s/<merge>/ (tsdf.npy, weight.npy, "
              "volume.json)\n",
              out_dir.string().c_str(), out_dir.string().c_str());
  return 0;
}

}  // namespace forcefield::cli
