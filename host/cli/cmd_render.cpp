// forcefield render: a scene file (host/scene/scene_json.h) → a synthetic depth dataset in the TUM
// layout that `forcefield fuse` reads. Every pose of the scene's trajectory is ray-cast with
// render_depth (z-depth in metres, 0 = no hit / outside the camera's range); with "noise":
// {"model": "d435"} the D435 model is applied per frame (apply_d435_noise with K.fx and the frame
// index, so frames are reproducible). Depth PNGs are 16-bit millimetres (depth_scale 1000); the
// camera's min/max depth go into camera.json; timestamps are the scene's (i/30 s for an orbit).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <utility>
#include <vector>

#include "cli/commands.h"
#include "cli/option_types.h"
#include "control/panda.h"
#include "control/robot_body.h"
#include "dataset/tum_dataset.h"
#include "forcefield/error.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"
#include "scene/scene_json.h"
#include "util/output_dir.h"
#include "util/progress.h"

namespace forcefield::cli {

int cmd_render(const std::vector<std::string>& argv) {
  auto app = make_command_app("render",
                              "Ray-cast a scene file's trajectory into a depth dataset in the TUM RGB-D layout\n"
                              "(depth/*.png in mm, depth.txt, groundtruth.txt, camera.json) that 'forcefield fuse' "
                              "reads.");
  std::filesystem::path scene_file, out_dir;
  add_path(*app, "--scene", scene_file, "FILE", "scene file (JSON; see host/scene/scene_json.h and host/scenes/)")
      ->required();
  add_path(*app, "--out", out_dir, "DIR", "output dataset directory")->required();
  bool no_noise = false;
  CLI::Option* no_noise_option =
      add_flag(*app, "--no-noise", no_noise, "write noise-free depth even if the scene asks for a noise model");
  std::optional<int64_t> max_frames;
  add_int(*app, "--max-frames", max_frames, IntRange{1, kMaxCount}, "N", "render at most the first N poses");
  // The robot arm as a posed solid (docs/self_filter.md): its capsules join the scene, and the
  // dataset gets a joints.txt with its (constant) joint state at every frame, for fuse --robot.
  std::optional<std::string> robot;
  add_text(*app, "--robot", robot, "BODY", "add the robot arm: 'panda' (the default Panda model) or a robot body JSON");
  std::optional<std::vector<double>> robot_q, robot_base;
  add_real_list(*app, "--robot-q", robot_q, 7, RealRange::finite(), "Q1,...,Q7",
                "with --robot: the joint angles, radians (default: the ready pose)");
  add_real_list(*app, "--robot-base", robot_base, 7, RealRange::finite(), "TX,TY,TZ,QX,QY,QZ,QW",
                "with --robot: the base pose in the world frame (default: the identity)");
  if (!parse_command_line(*app, argv)) return 0;
  if (!robot && (robot_q || robot_base))
    warn_ignored(*app, robot_q ? "--robot-q" : "--robot-base", "does nothing without --robot");
  if (std::filesystem::is_directory(scene_file)) {
    throw Error(ErrorCode::kInvalidArgument, "--scene: " + scene_file.string() + " is a directory, not a scene file");
  }
  OutputDir output(out_dir, "render");  // checked before anything is rendered
  output.protect_input(scene_file, "--scene");
  SceneSpec spec = load_scene_spec(scene_file);
  Eigen::VectorXd q_rad = control::panda_ready_q();
  if (robot) {
    const control::RobotBody body =
        *robot == "panda" ? control::default_panda_body() : control::load_robot_body(*robot);
    if (robot_q) q_rad = Eigen::Map<const Eigen::VectorXd>(robot_q->data(), 7);
    Eigen::Isometry3d T_W_B = Eigen::Isometry3d::Identity();
    if (robot_base) {
      const auto& b = *robot_base;
      try {
        T_W_B = Eigen::Isometry3d(pose_from_tum(Eigen::Vector3d(b[0], b[1], b[2]), b[3], b[4], b[5], b[6]));
      } catch (const Error& e) {
        throw Error(ErrorCode::kInvalidArgument, std::string("--robot-base: ") + e.what());
      }
    }
    control::add_posed_body(spec.scene, body, control::PandaKinematics(), q_rad, T_W_B);
  }
  size_t frames = spec.T_W_C.size();
  if (max_frames) frames = std::min(frames, static_cast<size_t>(*max_frames));
  if (frames == 0) throw Error(ErrorCode::kInvalidArgument, scene_file.string() + ": the trajectory has no poses");
  if (given(no_noise_option) && spec.noise != NoiseModel::kD435) {
    warn_ignored(*app, "--no-noise", "does nothing: the scene " + scene_file.string() + " has no noise model");
  }
  const bool noisy = spec.noise == NoiseModel::kD435 && !no_noise;
  const bool moving = has_motion(spec);
  char noise_text[160] = "noise-free";
  if (noisy) {
    std::snprintf(noise_text, sizeof noise_text, "D435 noise (subpixel %g px, baseline %g m, seed %llu)",
                  spec.d435.subpixel, spec.d435.baseline_m, static_cast<unsigned long long>(spec.d435.seed));
  }
  if (moving) std::printf("render: the scene has moving solids: each frame is rendered at its timestamp\n");
  std::printf("render: %zu frames of %zu solid(s), %dx%d, fx %.1f, depth %.2f … %.2f m, %s\n", frames,
              spec.scene.solids().size(), spec.K.width, spec.K.height, spec.K.fx, spec.min_depth_m, spec.max_depth_m,
              noise_text);

  // 16-bit pixels and a filter byte per row per PNG, plus the text files: an upper estimate.
  const uint64_t frame_bytes = 2 * uint64_t(spec.K.width) * uint64_t(spec.K.height) + uint64_t(spec.K.height) + 4096;
  output.require_free_space(frames * frame_bytes + (uint64_t{64} << 10), "the dataset");

  std::vector<DepthImage> depth;
  std::vector<std::pair<double, Eigen::Matrix4d>> stamped;
  depth.reserve(frames);
  stamped.reserve(frames);
  size_t valid_pixels = 0;
  Progress progress("render: frame", frames);
  for (size_t f = 0; f < frames; ++f) {
    // Moving solids (scene_json.h's "motion") at the frame's timestamp; the static scene otherwise.
    const Scene scene = moving ? scene_at(spec, spec.timestamps_s[f]) : Scene();
    DepthImage clean =
        render_depth(moving ? scene : spec.scene, spec.K, spec.T_W_C[f], spec.min_depth_m, spec.max_depth_m);
    depth.push_back(noisy ? apply_d435_noise(clean, spec.K.fx, spec.d435, f) : std::move(clean));
    for (float d : depth.back().depth_m) valid_pixels += std::isfinite(d) && d > 0;
    stamped.emplace_back(spec.timestamps_s[f], spec.T_W_C[f]);
    progress.update(f + 1);
  }
  const CameraInfo camera{spec.K, 1000.0, spec.min_depth_m, spec.max_depth_m};
  output.write([&](const std::filesystem::path& dir) {
    write_tum_dataset(dir, camera, stamped, depth);
    if (robot) {
      std::ofstream joints(dir / "joints.txt");
      joints << "# joint states (radians), written by forcefield render\n# timestamp q1 q2 q3 q4 q5 q6 q7\n";
      char line[256];
      for (const auto& [t, pose] : stamped) {
        std::snprintf(line, sizeof line, "%.6f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n", t, q_rad[0], q_rad[1], q_rad[2],
                      q_rad[3], q_rad[4], q_rad[5], q_rad[6]);
        joints << line;
      }
      if (!joints) throw Error(ErrorCode::kIo, (dir / "joints.txt").string() + ": cannot write");
    }
  });
  const double total_pixels = double(frames) * double(spec.K.width) * double(spec.K.height);
  std::printf("render: %.1f %% of pixels have depth; wrote %s/{depth/,depth.txt,groundtruth.txt,camera.json}\n",
              100.0 * double(valid_pixels) / total_pixels, out_dir.string().c_str());
  return 0;
}

}  // namespace forcefield::cli
