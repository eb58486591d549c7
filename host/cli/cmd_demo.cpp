// forcefield demo: the main job — the paper's merging-scheme experiment (§IV-A, Fig. 2, Fig. 3)
// in simulation. The experiment itself lives in host/demo/experiment.h, its findings in
// host/demo/findings.h and the writers in host/demo/report.h; this file parses the options,
// creates the engine, runs the experiment, writes its outputs and prints the summary.
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "cli/commands.h"
#include "cli/engine_options.h"
#include "cli/force_options.h"
#include "cli/option_types.h"
#include "demo/experiment.h"
#include "demo/findings.h"
#include "demo/report.h"
#include "forcefield/error.h"
#include "util/output_dir.h"

namespace forcefield::cli {
namespace {

// The most poses --frames accepts (the old limit of this option).
constexpr int64_t kMaxDemoFrames = 100000;
/// Most noise seeds of the study: each adds seven box volumes (about 7 s at 512^3 on the 2-core VM).
constexpr int64_t kMaxDemoSeeds = 1000;

}  // namespace

int cmd_demo(const std::vector<std::string>& argv) {
  auto app = make_command_app(
      "demo",
      "The paper's experiment in simulation: render a 5 cm x 10 cm cylinder on a table from a wrist-camera\n"
      "arc with D435 noise, fuse it with average, minimum and exp n = 1..5 merging (512^3 voxels over 1.2 m,\n"
      "mu = 0.15 m) and a noise-free twin, query forces at four control points (n = 3, s = 2) and compare\n"
      "them with the analytic scene and the twin. Writes results.csv, report.md, fig_slices.png (Fig. 2)\n"
      "and fig_forces.png (Fig. 3) to --out.");
  demo::DemoOptions options;
  add_path(*app, "--out", options.out_dir, "DIR", "output directory");
  add_flag(*app, "--quick", options.quick, "a first look: 128^3 voxels and 10 frames");
  add_path(*app, "--scene", options.scene_file, "FILE",
           "scene file (JSON, host/scenes/) instead of the built-in paper scene");
  add_int(*app, "--resolution", options.resolution, IntRange{1, kMaxVoxelsPerAxis}, "N",
          "N^3 voxels over 1.2 m (default 512, the paper's; 128 with --quick)");
  std::optional<int64_t> frames;
  add_int(*app, "--frames", frames, IntRange{1, kMaxDemoFrames}, "N",
          "fuse N evenly spaced poses of the trajectory (default all 30; 10 with --quick)");
  bool no_noise = false, volumes = false, no_datasets = false;
  add_flag(*app, "--no-noise", no_noise, "the schemes fuse noise-free depth too (a check of the pipeline)");
  add_flag(*app, "--volumes", volumes,
           "also write each volume to DIR/volumes/<scheme>/ (1 GiB each at 512^3, 8 GiB in all)");
  std::string storage = to_string(options.storage);
  add_choice(*app, "--storage", storage, {"float32", "compact16"}, "voxel storage",
             "the volumes' device layout (compact16: 4 B/voxel)");
  add_flag(*app, "--no-datasets", no_datasets, "do not write the rendered datasets DIR/dataset and DIR/dataset_twin");
  // The force query's options (query's and serve's, with --paper-literal: docs/paper_literal.md)
  // and the merge readings of the volumes.
  ForceOptionValues force_options;
  add_force_options(*app, force_options);
  std::string exp_weight = "magnitude";
  CLI::Option* exp_weight_option =
      add_choice(*app, "--exp-weight", exp_weight, {"magnitude", "as-printed"}, "eq. 5 reading",
                 "exp weight exp(-n|f|/mu), or eq. 5 as printed, exp(-n f/mu) (paper-literal: as-printed)");
  bool first_weight_one = false;
  CLI::Option* first_weight_option =
      add_flag(*app, "--first-weight-one", first_weight_one,
               "eq. 3 literally: a voxel's first observation has weight 1 (paper-literal)");
  add_real(*app, "--forget-rate", options.forget_rate, RealRange{0.0, 1.0, false, true}, "LAMBDA",
           "forgetting (as fuse's; default 0 = off here: the paper's scene is static)");
  add_real(*app, "--forget-threshold-mu", options.forget_threshold_mu, RealRange{0.0, 2.0, false, true}, "FRACTION",
           "forgetting: the radius of 'all around', in units of mu (as fuse's)");
  std::string forget_came = "seen-through";
  add_choice(*app, "--forget-came", forget_came, {"seen-through", "always"}, "'came' rule",
             "forgetting: when a surface replaces a free-only voxel's history (as fuse's)");
  std::optional<int64_t> seeds;
  add_int(*app, "--seeds", seeds, IntRange{1, kMaxDemoSeeds}, "K",
          "noise seeds of the study (default " + std::to_string(demo::kDefaultSeeds) + ", " +
              std::to_string(demo::kQuickSeeds) + " with --quick); each adds 7 box volumes");
  EngineOptionValues engine_options;
  add_engine_options(*app, engine_options);
  if (!parse_command_line(*app, argv)) return 0;
  if (seeds) options.seeds = static_cast<int>(*seeds);
  options.force = force_params_from(force_options);  // --paper-literal's preset, then explicit options
  options.paper_literal = force_options.paper_literal;
  options.exp_weight = parse_exp_weight_reading(exp_weight);
  options.first_weight_one = first_weight_one;
  if (force_options.paper_literal) {
    if (!given(exp_weight_option)) options.exp_weight = ExpWeightReading::kAsPrinted;
    if (!given(first_weight_option)) options.first_weight_one = true;
  }

  if (frames) options.frames = static_cast<int>(*frames);
  options.noise = !no_noise;
  options.write_volumes = volumes;
  options.write_datasets = !no_datasets;
  options.storage = parse_voxel_storage(storage);
  options.forget_came = parse_forget_came(forget_came);
  if (options.scene_file) {
    if (!std::filesystem::exists(*options.scene_file)) {
      throw Error(ErrorCode::kIo, "--scene: " + options.scene_file->string() + " does not exist");
    }
    if (std::filesystem::is_directory(*options.scene_file)) {
      throw Error(ErrorCode::kInvalidArgument,
                  "--scene: " + options.scene_file->string() + " is a directory, not a scene file");
    }
  }

  // Everything goes into a new folder that replaces --out in one step at the end; --out is
  // checked, and the free space against what the run will write, before the run starts.
  OutputDir output(options.out_dir, "demo");
  if (options.scene_file) output.protect_input(*options.scene_file, "--scene");
  output.require_free_space(demo::estimate_output_bytes(options),
                            options.write_volumes ? "the demo with --volumes" : "the demo");
  Engine engine(engine_options_from(engine_options));
  demo::DemoResult result;
  output.write([&](const std::filesystem::path& dir) {
    demo::DemoOptions staged = options;
    staged.out_dir = dir;
    result = demo::run_demo(engine, staged);
    demo::write_outputs(result, staged);
    fail_on_validation_messages(engine);
  });

  std::printf("demo: %lld^3 voxels (%.2f mm), %d frames, %s, on %s\n", (long long)result.resolution,
              1e3 * result.voxel_size_m, result.frames, result.noisy ? "D435 noise" : "no noise",
              result.device.c_str());
  std::printf("\n%-8s %9s %9s %9s %8s", "scheme", "MAE(mm)", "near(mm)", "noise(mm)", "fuse(s)");
  for (const auto& cp : result.points)
    std::printf("  %-18s", ("cos vs twin/anl @" + std::to_string(cp.number)).c_str());
  std::printf("\n");
  for (const auto& s : result.schemes) {
    std::printf("%-8s %9.2f %9.2f %9.2f %8.1f", s.spec.name.c_str(), 1e3 * s.mae_band_m, 1e3 * s.mae_near_m,
                1e3 * s.noise_sensitivity_m, s.fuse_s);
    for (const auto& p : s.points) {
      char cell[64];
      std::snprintf(cell, sizeof cell, "%6.3f/%6.3f %s", p.vs_twin.cosine, p.vs_analytic.cosine,
                    demo::status_text(p.force).c_str());
      std::printf("  %-18s", cell);
    }
    std::printf("\n");
  }
  std::printf("\nGPU vs CPU forces: max |dF| = %.3g 1/m, max |dd| = %.3g mm, %d status mismatches over %d points\n",
              result.cpu_check_max_force_diff, 1e3 * result.cpu_check_max_distance_diff_m,
              result.cpu_check_status_mismatches, result.cpu_check_points);
  std::printf("\nthe paper's findings (IV-A), over %d seeds x %d valid points (docs/validation.md):\n",
              result.study.seeds, demo::valid_point_count(result.study));
  for (const demo::Finding& f : demo::compare_with_paper(result)) {
    std::printf("  - %s%s%s: %s%s\n", f.claim.c_str(), f.reference.empty() ? "" : ", against the ", f.reference.c_str(),
                f.verdict.c_str(), f.implied ? " (implied by the method in advance)" : "");
  }
  std::printf(
      "\ndemo: %.1f s in all; wrote %s/{report.md,results.csv,study.csv,study_points.csv,fig_slices.png,"
      "fig_forces.png,fig_study.png}%s%s\n",
      result.wall_s, options.out_dir.string().c_str(),
      options.write_datasets ? " and the datasets dataset/, dataset_twin/" : "",
      options.write_volumes ? " and volumes/<scheme>/" : "");
  return 0;
}

}  // namespace forcefield::cli
