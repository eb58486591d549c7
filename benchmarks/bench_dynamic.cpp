// Moving obstacles (issue 15, scenario a; docs/dynamic.md): a tall box slides into the arm's path
// in front of a fixed D435-like camera, stays, and slides out again. At a control point 3 cm in
// front of the box's face, per merge scheme (average, minimum, exp n = 3) and per forgetting
// setting (IntegrationParams::forget_rate, forget_threshold_mu; off = 0), it measures
//   - reaction: frames from the box's arrival until the box's force (the force minus the force
//     before the box came) first reaches 90 % of the reference — the box's force in volumes fused
//     from noise-free frames of the scene with and without the box (average merging);
//   - clearing: frames from the frame the box has left the scene until that force falls below
//     10 % of the reference and stays there;
//   - the steady value: the box's force averaged over the last kSteadyFrames frames of its stay
//     (minimum merging keeps creeping up there: its minimum over noisy frames keeps falling);
//   - the false force left behind: its mean over the last kSteadyFrames frames, in 1/m and in % of
//     the steady value;
//   - the integration time per frame (forgetting costs a comparison per updated voxel).
// Writes dynamic.json, dynamic.csv (every frame), dynamic.md (the table) and fig_dynamic.png to
// --out, atomically. Measures; asserts nothing.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "cli/volume_options.h"
#include "figures/plots.h"
#include "forcefield/error.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"
#include "util/output_dir.h"
#include "util/progress.h"

namespace ff = forcefield;
using Clock = std::chrono::steady_clock;

namespace {

// Workload. FROZEN once published in docs/dynamic.md: changing it makes the figures incomparable.
constexpr int kResolution = 256;          // voxels per axis over kVolumeEdge_m (4.7 mm voxels)
constexpr double kVolumeEdge_m = 1.2;     // the paper's volume
constexpr double kTruncation_m = 0.15;    // the paper's μ
constexpr int kDefaultFramesBefore = 30;  // frames of the empty scene before the box comes (--frames-before)
constexpr int kFramesSlide = 4;           // frames the box takes to slide in (and out)
constexpr int kFramesStay = 40;           // frames the box stays in the path
constexpr int kFramesAfter = 40;          // frames after it has left
constexpr int kSteadyFrames = 10;         // the steady value: the mean over this many frames
constexpr double kFrameRate_hz = 30.0;    // the timestamps' rate
constexpr double kSlideDistance_m = 0.5;  // the box comes from +y, this far from its place
constexpr uint64_t kNoiseSeed = 15;

// The workload's one knob (--frames-before): how long free space is seen before the box comes. The
// weight of a free voxel grows with it, so the frames average merging needs to react grow as its log.
int g_frames_before = kDefaultFramesBefore;

int total_frames() { return g_frames_before + 2 * kFramesSlide + kFramesStay + kFramesAfter; }
int arrive_frame() { return g_frames_before + kFramesSlide; }  // first frame at rest in the path
int depart_frame() { return arrive_frame() + kFramesStay; }    // first frame of its way out
int gone_frame() { return depart_frame() + kFramesSlide; }     // first frame without the box

// The scene: a table (z = 0), a static cylinder beside the path, and the box (10 × 10 × 30 cm) whose
// face towards the camera (+x) is at x = 0.05 m when it is in the path.
ff::Scene scene_at(int frame) {
  ff::Plane table;
  table.point_W = Eigen::Vector3d::Zero();
  table.normal_W = Eigen::Vector3d::UnitZ();
  ff::Cylinder post;
  post.base_center_W = Eigen::Vector3d(-0.05, -0.30, 0.0);
  post.radius_m = 0.04;
  post.height_m = 0.35;
  ff::Scene scene({ff::Solid(table), ff::Solid(post)});
  double offset_y = -1;  // < 0: no box
  if (frame >= g_frames_before && frame < arrive_frame()) {
    offset_y = kSlideDistance_m * double(arrive_frame() - frame) / double(kFramesSlide);
  } else if (frame >= arrive_frame() && frame < depart_frame()) {
    offset_y = 0;
  } else if (frame >= depart_frame() && frame < gone_frame()) {
    offset_y = kSlideDistance_m * double(frame - depart_frame() + 1) / double(kFramesSlide);
  }
  if (offset_y >= 0) {
    ff::Box box;
    box.center_W = Eigen::Vector3d(0.0, offset_y, 0.15);
    box.size_m = Eigen::Vector3d(0.10, 0.10, 0.30);
    scene.add(ff::Solid(box));
  }
  return scene;
}

const Eigen::Vector3d kControlPoint_W(0.08, 0.0, 0.20);  // 3 cm in front of the face, 20 cm up

struct Setting {
  std::string name;
  double forget_rate = 0, threshold_mu = 0.25;
};

struct Case {
  std::string scheme;
  Setting setting;
  std::vector<Eigen::Vector3d> force_W;  // per frame
  std::vector<double> box_force;         // |force − force before the box| per frame, 1/m
  std::vector<double> integrate_ms;
  double steady = 0, left_behind = 0, reference = 0;
  std::optional<int> reaction_frames, clear_frames;
  double median_ms = 0;
};

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? NAN : v[v.size() / 2];
}

std::string frames_text(const std::optional<int>& f) { return f ? std::to_string(*f) : std::string("never"); }

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"bench_dynamic: a box enters the arm's path and leaves; force reaction and clearing per scheme"};
  std::string out_dir = "bench-dynamic";
  std::string device;
  bool quiet = false;
  app.add_option("--out", out_dir, "output directory (replaced atomically)");
  app.add_option("--frames-before", g_frames_before, "frames of the empty scene before the box comes (default 30)")
      ->check(CLI::Range(10, 3000));
  app.add_option("--device", device, "Vulkan device name substring (default: the engine's choice)");
  app.add_flag("--quiet", quiet, "no progress lines");
  CLI11_PARSE(app, argc, argv);

  try {
    ff::OutputDir output(out_dir, "bench_dynamic");
    ff::EngineOptions engine_options;
    if (!device.empty()) engine_options.device_substring = device;
    ff::Engine engine(engine_options);

    // The camera: the D435's depth stream (640×480, fx = fy = 385 px), 1.1 m from the path,
    // looking at it from above the table; its frames rendered once and shared by every case.
    const ff::Intrinsics K = ff::pinhole(385.0, 385.0, 319.5, 239.5, 640, 480);
    const Eigen::Matrix4d T_W_C =
        ff::look_at_T_W_C(Eigen::Vector3d(1.0, 0.15, 0.55), Eigen::Vector3d(0.0, 0.0, 0.15), Eigen::Vector3d::UnitZ());
    ff::D435NoiseParams noise;
    noise.seed = kNoiseSeed;
    noise.shadow_edge_probability = 0.5;
    noise.flying_pixel_probability = 0.5;
    std::vector<ff::DepthImage> frames;
    for (int f = 0; f < total_frames(); ++f) {
      frames.push_back(
          ff::apply_d435_noise(ff::render_depth(scene_at(f), K, T_W_C, 0.1, 3.0), K.fx, noise, uint64_t(f)));
    }

    // Forgetting off, serve's default (cli/volume_options.h), and around it.
    const Setting defaults{"default (" + std::to_string(ff::cli::kDefaultForgetRate).substr(0, 4) + ", " +
                               std::to_string(ff::cli::kDefaultForgetThresholdMu).substr(0, 4) + ")",
                           ff::cli::kDefaultForgetRate, ff::cli::kDefaultForgetThresholdMu};
    const std::vector<Setting> settings = {{"off", 0.0, 1.0},
                                           defaults,
                                           {"rate 0.25", 0.25, ff::cli::kDefaultForgetThresholdMu},
                                           {"rate 0.75", 0.75, ff::cli::kDefaultForgetThresholdMu},
                                           {"delta 0.25 mu", ff::cli::kDefaultForgetRate, 0.25},
                                           {"delta 1 mu", ff::cli::kDefaultForgetRate, 1.0}};
    const std::vector<std::pair<std::string, ff::MergeScheme>> schemes = {{"average", ff::MergeScheme::kAverage},
                                                                          {"minimum", ff::MergeScheme::kMinimum},
                                                                          {"exp n=3", ff::MergeScheme::kExp}};
    ff::VolumeConfig base =
        ff::VolumeConfig::cube(kResolution, kVolumeEdge_m, kTruncation_m, Eigen::Vector3d(-0.6, -0.6, -0.05));
    base.exp_n = 3.0;
    const ff::ForceParams force_params;

    // The reference: the box's force without noise (average merging, a few identical frames).
    double reference = 0;
    {
      Eigen::Vector3d F[2];
      for (int with_box = 0; with_box < 2; ++with_box) {
        ff::VolumeConfig config = base;
        config.merge = ff::MergeScheme::kAverage;
        ff::TsdfVolume volume(engine, config);
        ff::ProjectiveIntegrator integrator(engine, volume);
        const ff::DepthImage clean = ff::render_depth(scene_at(with_box ? arrive_frame() : 0), K, T_W_C, 0.1, 3.0);
        for (int f = 0; f < 3; ++f) integrator.integrate(volume, clean, K, T_W_C, ff::IntegrationParams{0.1, 3.0});
        ff::ForceQuery query(engine, volume);
        F[with_box] = query.compute(std::span(&kControlPoint_W, 1), force_params)[0].force_W;
      }
      reference = (F[1] - F[0]).norm();
      if (!quiet) std::printf("bench_dynamic: the box's noise-free force at the control point: %.2f 1/m\n", reference);
    }

    std::vector<Case> cases;
    ff::Progress progress("bench_dynamic", settings.size() * schemes.size() * size_t(total_frames()), !quiet);
    size_t done = 0;
    for (const auto& [scheme_name, scheme] : schemes) {
      for (const Setting& setting : settings) {
        ff::VolumeConfig config = base;
        config.merge = scheme;
        ff::TsdfVolume volume(engine, config);
        ff::ProjectiveIntegrator integrator(engine, volume);
        ff::ForceQuery query(engine, volume);
        ff::IntegrationParams params{0.1, 3.0, setting.forget_rate, setting.threshold_mu};
        Case c;
        c.scheme = scheme_name;
        c.setting = setting;
        for (int f = 0; f < total_frames(); ++f) {
          const auto t0 = Clock::now();
          integrator.integrate(volume, frames[size_t(f)], K, T_W_C, params);
          c.integrate_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
          const std::vector<ff::ForceResult> r = query.compute(std::span(&kControlPoint_W, 1), force_params);
          c.force_W.push_back(r[0].force_W);
          progress.update(++done);
        }
        // The box's force: against the mean force of the last frames before it came.
        Eigen::Vector3d before = Eigen::Vector3d::Zero();
        for (int f = g_frames_before - kSteadyFrames; f < g_frames_before; ++f) before += c.force_W[size_t(f)];
        before /= double(kSteadyFrames);
        for (const auto& F : c.force_W) c.box_force.push_back((F - before).norm());
        for (int f = depart_frame() - kSteadyFrames; f < depart_frame(); ++f) c.steady += c.box_force[size_t(f)];
        c.steady /= double(kSteadyFrames);
        for (int f = total_frames() - kSteadyFrames; f < total_frames(); ++f) c.left_behind += c.box_force[size_t(f)];
        c.left_behind /= double(kSteadyFrames);
        c.reference = reference;
        for (int f = arrive_frame(); f < depart_frame(); ++f) {
          if (c.box_force[size_t(f)] >= 0.9 * reference) {
            c.reaction_frames = f - arrive_frame();
            break;
          }
        }
        // Cleared: below 10 % from this frame to the end.
        for (int f = total_frames() - 1; f >= gone_frame() && c.box_force[size_t(f)] < 0.1 * reference; --f) {
          c.clear_frames = f - gone_frame();
        }
        c.median_ms = median(c.integrate_ms);
        cases.push_back(std::move(c));
      }
    }

    // ---- outputs
    nlohmann::json j;
    j["device"] = engine.device().name;
    j["workload"] = {{"resolution", kResolution},
                     {"volume_edge_m", kVolumeEdge_m},
                     {"truncation_m", kTruncation_m},
                     {"frames", total_frames()},
                     {"frames_before", g_frames_before},
                     {"arrive_frame", arrive_frame()},
                     {"depart_frame", depart_frame()},
                     {"gone_frame", gone_frame()},
                     {"frame_rate_hz", kFrameRate_hz},
                     {"reference_force", reference},
                     {"control_point_W", {kControlPoint_W.x(), kControlPoint_W.y(), kControlPoint_W.z()}}};
    std::ofstream csv(output.staging() / "dynamic.csv");
    csv << "scheme,setting,forget_rate,forget_threshold_mu,frame,fx,fy,fz,box_force,integrate_ms\n";
    std::string md =
        "| scheme | forgetting | steady force [1/m] | reaction [frames] | clearing [frames] | left behind [1/m] "
        "| left behind [% of reference] | integrate [ms/frame, median] |\n|---|---|---|---|---|---|---|---|\n";
    for (const Case& c : cases) {
      for (size_t f = 0; f < c.force_W.size(); ++f) {
        csv << c.scheme << ',' << c.setting.name << ',' << c.setting.forget_rate << ',' << c.setting.threshold_mu << ','
            << f << ',' << c.force_W[f].x() << ',' << c.force_W[f].y() << ',' << c.force_W[f].z() << ','
            << c.box_force[f] << ',' << c.integrate_ms[f] << '\n';
      }
      j["cases"].push_back(
          {{"scheme", c.scheme},
           {"setting", c.setting.name},
           {"forget_rate", c.setting.forget_rate},
           {"forget_threshold_mu", c.setting.threshold_mu},
           {"steady_force", c.steady},
           {"reaction_frames", c.reaction_frames ? nlohmann::json(*c.reaction_frames) : nlohmann::json()},
           {"clear_frames", c.clear_frames ? nlohmann::json(*c.clear_frames) : nlohmann::json()},
           {"left_behind", c.left_behind},
           {"median_integrate_ms", c.median_ms}});
      char row[512];
      std::snprintf(row, sizeof row, "| %s | %s | %.2f | %s | %s | %.3f | %.1f | %.1f |\n", c.scheme.c_str(),
                    c.setting.name.c_str(), c.steady, frames_text(c.reaction_frames).c_str(),
                    frames_text(c.clear_frames).c_str(), c.left_behind, 100.0 * c.left_behind / c.reference,
                    c.median_ms);
      md += row;
    }
    csv.close();
    std::ofstream(output.staging() / "dynamic.json") << j.dump(2) << '\n';
    std::ofstream(output.staging() / "dynamic.md") << md;

    ff::LineChart chart;
    chart.title = "box force at the control point (box in the path: frames " + std::to_string(arrive_frame()) + "-" +
                  std::to_string(depart_frame() - 1) + ", gone from " + std::to_string(gone_frame()) + ")";
    chart.x_label = "frame (30 Hz)";
    chart.y_label = "|F - F before the box| [1/m]";
    chart.markers = false;
    for (const Case& c : cases) {
      if (c.setting.name != "off" && c.setting.name != defaults.name) continue;
      ff::LineSeries s;
      s.name = c.scheme + (c.setting.name == "off" ? ", no forgetting" : ", default forgetting");
      for (size_t f = 0; f < c.box_force.size(); ++f) {
        s.x.push_back(double(f));
        s.y.push_back(c.box_force[f]);
      }
      chart.series.push_back(std::move(s));
    }
    ff::write_line_chart_png(output.staging() / "fig_dynamic.png", chart);
    output.commit();
    std::printf("%s", md.c_str());
    std::printf("bench_dynamic: wrote %s (device %s)\n", out_dir.c_str(), engine.device().name.c_str());
  } catch (const ff::Error& e) {
    std::fprintf(stderr, "bench_dynamic: %s\n", e.what());
    return 1;
  }
  return 0;
}
