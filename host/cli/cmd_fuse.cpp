// forcefield fuse: a TUM-layout depth dataset → TSDF volume (tsdf.npy, weight.npy, volume.json),
// optionally with colour-mapped slice PNGs (--slices, --slices-csv) and a binary PLY mesh of the
// zero crossing (--mesh), both from host/figures and checked before anything is fused.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <utility>
#include <vector>

#include "cli/commands.h"
#include "cli/engine_options.h"
#include "cli/option_types.h"
#include "cli/robot_options.h"
#include "cli/volume_options.h"
#include "control/panda.h"
#include "control/robot_body.h"
#include "dataset/joints.h"
#include "dataset/tum_dataset.h"
#include "dataset/volume_io.h"
#include "figures/mesh.h"
#include "figures/slices.h"
#include "forcefield/depth_mask.h"
#include "forcefield/error.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "util/output_dir.h"
#include "util/progress.h"

namespace forcefield::cli {
namespace {

// The most --dataset (cameras) one fuse takes; the service's limit is kMaxCameras.
constexpr size_t kMaxFuseCameras = 16;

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
                              "camera.json) into a TSDF volume; writes tsdf.npy, weight.npy and volume.json to --out.\n"
                              "Several --dataset (one per camera, each with its own camera.json and poses) are fused\n"
                              "into one volume, their frames interleaved by timestamp.");
  std::vector<std::filesystem::path> dataset_dirs;
  std::filesystem::path out_dir;
  add_path_list(*app, "--dataset", dataset_dirs, "DIR",
                "dataset directory; repeat it for several cameras (frames interleaved by timestamp, ties in the order "
                "given)")
      ->required();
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
  // The robot's own body (docs/self_filter.md): masked out of every frame before it is fused.
  RobotOptionValues robot_options;
  add_robot_options(*app, robot_options,
                    "every --dataset then needs a joints.txt (timestamp q1..q7) with a state for each frame");
  add_flag(*app, "--mesh", write_mesh,
           "also write <out>/mesh.ply: binary PLY triangle mesh of the zero crossing (unobserved voxels skipped)");
  if (!parse_command_line(*app, argv)) return 0;
  // Checked before the dataset is read: an unusable --out fails at once, not after every frame.
  OutputDir output(out_dir, "fuse");
  for (const auto& dir : dataset_dirs) output.protect_input(dir, "--dataset");
  if (dataset_dirs.size() > kMaxFuseCameras) {
    throw Error(ErrorCode::kInvalidArgument, "--dataset: " + std::to_string(dataset_dirs.size()) +
                                                 " datasets; at most " + std::to_string(kMaxFuseCameras) + " cameras");
  }
  if (dataset_dirs.size() > 1) {
    // An intrinsics override names one camera's value; several cameras each have their camera.json.
    for (const auto& [given_value, option] :
         {std::pair{overrides.fx.has_value(), "--fx"}, std::pair{overrides.fy.has_value(), "--fy"},
          std::pair{overrides.cx.has_value(), "--cx"}, std::pair{overrides.cy.has_value(), "--cy"},
          std::pair{overrides.depth_scale.has_value(), "--depth-scale"}}) {
      if (given_value) {
        throw Error(ErrorCode::kInvalidArgument, std::string(option) +
                                                     " overrides one camera's camera.json; with several --dataset "
                                                     "give each dataset its own camera.json");
      }
    }
  }
  warn_unused_robot_options(*app, robot_options);
  if (given(slices_csv_option) && !given(slices_option)) {
    warn_ignored(*app, "--slices-csv", "does nothing without --slices");
  }
  if (overrides.min_depth_m && overrides.max_depth_m && !(*overrides.min_depth_m < *overrides.max_depth_m)) {
    throw Error(ErrorCode::kInvalidArgument, "--min-depth-m " + format_real(*overrides.min_depth_m) +
                                                 " must be smaller than --max-depth-m " +
                                                 format_real(*overrides.max_depth_m));
  }

  // Every camera: its dataset, intrinsics, depth encoding and valid range (one IntegrationParams each).
  std::vector<TumDataset> datasets;
  std::vector<IntegrationParams> camera_params;
  for (const auto& dir : dataset_dirs) {
    datasets.push_back(load_tum_dataset(dir, read_options));
    const TumDataset& dataset = datasets.back();
    for (const std::string& warning : dataset.warnings) std::fprintf(stderr, "fuse: warning: %s\n", warning.c_str());
    IntegrationParams params;
    params.min_depth_m = dataset.camera.min_depth_m.value_or(0.0);
    params.max_depth_m = dataset.camera.max_depth_m.value_or(10.0);
    if (!(params.min_depth_m < params.max_depth_m)) {
      throw Error(ErrorCode::kInvalidArgument, "the depth range of " + dir.string() + " is empty: min " +
                                                   format_real(params.min_depth_m) + " m >= max " +
                                                   format_real(params.max_depth_m) +
                                                   " m (from --min-depth-m, --max-depth-m or camera.json)");
    }
    params.forget_rate = volume_options.forget_rate;
    params.forget_threshold_mu = volume_options.forget_threshold_mu;
    params.forget_came = parse_forget_came(volume_options.forget_came);
    params.robot_blocks_forgetting = robot_options.blocks_forgetting;
    params.robot_hidden_decay_rate = robot_options.hidden_decay_rate;
    validate(params);
    camera_params.push_back(params);
  }
  // The frames of every camera in timestamp order (stable: ties keep the order of --dataset).
  struct CameraFrame {
    const DatasetFrame* frame;
    size_t camera;
  };
  std::vector<CameraFrame> all_frames;
  for (size_t c = 0; c < datasets.size(); ++c) {
    for (const DatasetFrame& f : datasets[c].frames) all_frames.push_back({&f, c});
  }
  std::stable_sort(all_frames.begin(), all_frames.end(), [](const CameraFrame& a, const CameraFrame& b) {
    return a.frame->timestamp_s < b.frame->timestamp_s;
  });
  std::vector<CameraFrame> frames;
  for (size_t f = 0; f < all_frames.size(); f += static_cast<size_t>(stride)) frames.push_back(all_frames[f]);
  if (max_frames && frames.size() > static_cast<size_t>(*max_frames)) frames.resize(static_cast<size_t>(*max_frames));
  // The self-filter: the body, its base, and each dataset's joint states by frame.
  std::optional<control::RobotBody> body;
  const control::PandaKinematics kinematics;
  Eigen::Isometry3d T_W_B = Eigen::Isometry3d::Identity();
  std::vector<std::vector<std::optional<size_t>>> joint_of_frame;  // per camera, per dataset frame
  std::vector<JointStates> joint_states;
  if (robot_options.robot) {
    body = robot_body_from(robot_options);
    T_W_B = robot_base_from(robot_options);
    for (size_t c = 0; c < datasets.size(); ++c) {
      std::optional<JointStates> states = load_optional_joint_states(dataset_dirs[c]);
      if (!states) {
        throw Error(ErrorCode::kDataset, "--robot: " + (dataset_dirs[c] / "joints.txt").string() +
                                             " does not exist (the joint state of every frame is needed)");
      }
      std::vector<double> stamps;
      for (const DatasetFrame& f : datasets[c].frames) stamps.push_back(f.timestamp_s);
      joint_of_frame.push_back(associate_joint_states(stamps, *states));
      joint_states.push_back(std::move(*states));
    }
    // Every fused frame needs its joint state: an unfiltered frame would fuse the arm.
    for (const CameraFrame& f : frames) {
      const size_t index = size_t(f.frame - datasets[f.camera].frames.data());
      if (!joint_of_frame[f.camera][index]) {
        throw Error(ErrorCode::kDataset, "--robot: no joint state within 20 ms of the depth frame at " +
                                             format_real(f.frame->timestamp_s) + " s in " +
                                             joint_states[f.camera].file.string());
      }
    }
  }
  auto load_frame = [&](const CameraFrame& f) {
    const CameraInfo& camera = datasets[f.camera].camera;
    return load_depth_png(f.frame->depth_path, camera.depth_scale, &camera.K);
  };

  const DepthImage first = load_frame(frames.front());
  const Intrinsics& first_K = datasets[frames.front().camera].camera.K;
  const VolumeConfig config =
      volume_config_from(*app, volume_options, first_frame_center_W(first, first_K, frames.front().frame->T_W_C));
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
  std::optional<DepthMasker> masker;
  if (body) masker.emplace(engine);
  uint64_t masked_pixels = 0;
  TsdfVolume volume(engine, config);
  ProjectiveIntegrator integrator(engine, volume);
  // The arrays dominate what is written (slices and the mesh are a small fraction of them).
  output.require_free_space(volume_dir_bytes(config), "the volume");
  for (size_t c = 0; c < datasets.size(); ++c) {
    size_t used = 0;
    for (const CameraFrame& f : frames) used += f.camera == c;
    std::printf("fuse: %zu frames from %s%s (%zu without a pose within 20 ms dropped)\n", used,
                dataset_dirs[c].string().c_str(),
                datasets.size() > 1 ? (" (camera " + std::to_string(c) + ")").c_str() : "",
                datasets[c].dropped_unassociated);
  }
  if (body) {
    std::printf("fuse: the robot's body (%zu capsules, margin %s m) is masked out of every frame\n",
                body->capsules.size(), format_real(robot_options.margin_m).c_str());
  }
  if (volume_options.forget_rate > 0) {
    std::printf("fuse: forgetting on: rate %s, threshold %s mu, came %s (--forget-rate 0 turns it off)\n",
                format_real(volume_options.forget_rate).c_str(),
                format_real(volume_options.forget_threshold_mu).c_str(), volume_options.forget_came.c_str());
  }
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
    DepthImage depth = f == 0 ? first : load_frame(frames[f]);
    const size_t c = frames[f].camera;
    if (masker) {
      const size_t index = size_t(frames[f].frame - datasets[c].frames.data());
      const Eigen::VectorXd q_rad = joint_states[c].q_rad[*joint_of_frame[c][index]];
      const std::vector<MaskCapsule> capsules_C =
          control::body_mask_capsules_C(control::posed_body_W(*body, kinematics, q_rad, T_W_B), frames[f].frame->T_W_C);
      DepthMaskResult masked = masker->mask(depth, datasets[c].camera.K, capsules_C, robot_options.margin_m);
      masked_pixels += masked.masked_pixels;
      depth = std::move(masked.depth);
    }
    const double t = now_s();
    // The map state names the frame (its place in the fused order), its time and its camera (the
    // --dataset index).
    const double t_ns = frames[f].frame->timestamp_s * 1e9;
    const FrameStamp stamp{static_cast<int64_t>(f), std::abs(t_ns) < 9e18 ? std::llround(t_ns) : -1,
                           static_cast<int64_t>(c)};
    integrator.integrate(volume, depth, datasets[c].camera.K, frames[f].frame->T_W_C, camera_params[c], stamp);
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
  if (masker) std::printf("fuse: %llu pixels on or near the robot masked\n", (unsigned long long)masked_pixels);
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
