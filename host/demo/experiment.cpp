// The experiment of experiment.h: render, fuse each scheme one volume at a time, measure and query
// forces. It writes the datasets and volumes it makes; the report, the CSV and the figures are
// written from its result by report.h's writers (called by `forcefield demo`).
#include "demo/experiment.h"
#include "demo/study.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <utility>

#include "dataset/tum_dataset.h"
#include "dataset/volume_io.h"
#include "figures/slices.h"
#include "forcefield/cpu_force_query.h"
#include "forcefield/cpu_projective_integrator.h"
#include "forcefield/error.h"
#include "forcefield/force_query.h"
#include "forcefield/parallel_for.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"
#include "util/progress.h"

namespace forcefield::demo {
namespace {

using fs_path = std::filesystem::path;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
/// The volumes shown in Fig. 2 after the analytic panel, in this order.
constexpr const char* kFig2Panels[] = {"twin", "average", "minimum", "exp n=1", "exp n=3", "exp n=5"};

[[noreturn]] void invalid(const std::string& message) { throw Error(ErrorCode::kInvalidArgument, "demo: " + message); }

/// Poses used: `frames` evenly spaced indices into a trajectory of `available` poses (first and
/// last included), all of them when frames == available.
std::vector<size_t> pick_frames(size_t available, size_t frames) {
  if (frames < 1 || frames > available) {
    invalid("--frames must be 1 … " + std::to_string(available) + " (the trajectory's poses), got " +
            std::to_string(frames));
  }
  std::vector<size_t> out;
  for (size_t i = 0; i < frames; ++i) {
    out.push_back(
        frames == 1 ? 0 : static_cast<size_t>(std::lround(double(i) * double(available - 1) / double(frames - 1))));
  }
  return out;
}

constexpr uint8_t kNearObject = 1;    // within kNearObjectDistance_m of a solid that is not a plane
constexpr uint8_t kSurfaceShell = 2;  // |sdf_true| < kSurfaceShell_m

/// The voxels of the truncation band |sdf_true| < μ of a volume (or a box of one), with their true
/// distance: what the mean absolute errors are taken over.
struct Band {
  std::vector<uint32_t> index;  // linear index in the volume / box, C order
  std::vector<float> truth_m;   // analytic signed distance at the voxel centre
  std::vector<uint8_t> flags;   // kNearObject | kSurfaceShell
};

/// Computes the band of the box [origin, origin + dims) of `config`, over up to 8 threads.
Band compute_band(const VolumeConfig& config, const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims,
                  const Scene& scene) {
  std::vector<Solid> objects;
  for (const Solid& s : scene.solids()) {
    if (!std::holds_alternative<Plane>(s)) objects.push_back(s);
  }
  const double mu = config.truncation_distance_m;
  const int threads = parallel_threads(8);
  std::vector<Band> parts(static_cast<size_t>(threads));
  parallel_for_chunks(0, dims[0], threads, [&](int64_t i_begin, int64_t i_end, int t) {
    Band& part = parts[static_cast<size_t>(t)];
    for (int64_t i = i_begin; i < i_end; ++i) {
      for (int64_t j = 0; j < dims[1]; ++j) {
        for (int64_t k = 0; k < dims[2]; ++k) {
          const Eigen::Vector3d p_W = config.voxel_center_m(origin[0] + i, origin[1] + j, origin[2] + k);
          const double d = scene.signed_distance(p_W);
          if (!(std::abs(d) < mu)) continue;
          double d_object = std::numeric_limits<double>::infinity();
          for (const Solid& s : objects) d_object = std::min(d_object, signed_distance(s, p_W));
          part.index.push_back(static_cast<uint32_t>((i * dims[1] + j) * dims[2] + k));
          part.truth_m.push_back(static_cast<float>(d));
          part.flags.push_back(static_cast<uint8_t>((d_object < kNearObjectDistance_m ? kNearObject : 0) |
                                                    (std::abs(d) < kSurfaceShell_m ? kSurfaceShell : 0)));
        }
      }
    }
  });
  // Part t holds the contiguous x-slab t, in index order: concatenated in t order they give the
  // band in increasing index order, whatever the thread count (the report's sums depend on it).
  Band band;
  size_t total = 0;
  for (const Band& p : parts) total += p.index.size();
  band.index.reserve(total);
  band.truth_m.reserve(total);
  band.flags.reserve(total);
  for (const Band& p : parts) {
    band.index.insert(band.index.end(), p.index.begin(), p.index.end());
    band.truth_m.insert(band.truth_m.end(), p.truth_m.begin(), p.truth_m.end());
    band.flags.insert(band.flags.end(), p.flags.begin(), p.flags.end());
  }
  return band;
}

struct TsdfErrors {
  double mae_band_m = kNaN, mae_near_m = kNaN, mae_shell_m = kNaN, observed_fraction = 0;
  int64_t observed = 0;
};

/// Mean absolute errors against the analytic distance over the observed band voxels (all, near the
/// object, in the surface shell).
TsdfErrors tsdf_errors(const Band& band, const VolumeData& data) {
  double sum = 0, sum_near = 0, sum_shell = 0;
  int64_t n = 0, n_near = 0, n_shell = 0;
  for (size_t b = 0; b < band.index.size(); ++b) {
    const size_t v = band.index[b];
    if (!(data.weight[v] > 0)) continue;
    const double e = std::abs(double(data.tsdf_m[v]) - double(band.truth_m[b]));
    sum += e;
    ++n;
    if (band.flags[b] & kNearObject) {
      sum_near += e;
      ++n_near;
    }
    if (band.flags[b] & kSurfaceShell) {
      sum_shell += e;
      ++n_shell;
    }
  }
  TsdfErrors out;
  out.observed = n;
  out.observed_fraction = band.index.empty() ? 0.0 : double(n) / double(band.index.size());
  if (n > 0) out.mae_band_m = sum / double(n);
  if (n_near > 0) out.mae_near_m = sum_near / double(n_near);
  if (n_shell > 0) out.mae_shell_m = sum_shell / double(n_shell);
  return out;
}

/// The band values of a volume, NaN where unobserved (kept for the twin and minimum merging).
std::vector<float> band_values(const Band& band, const VolumeData& data) {
  std::vector<float> out(band.index.size());
  for (size_t b = 0; b < band.index.size(); ++b) {
    const size_t v = band.index[b];
    out[b] = data.weight[v] > 0 ? data.tsdf_m[v] : std::numeric_limits<float>::quiet_NaN();
  }
  return out;
}

/// Mean |tsdf − other| over the band voxels observed in both (NaN when `other` is empty or none is).
double mean_difference(const Band& band, const VolumeData& data, const std::vector<float>& other) {
  if (other.empty()) return kNaN;
  double sum = 0;
  int64_t n = 0;
  for (size_t b = 0; b < band.index.size(); ++b) {
    const size_t v = band.index[b];
    if (!(data.weight[v] > 0) || std::isnan(other[b])) continue;
    sum += std::abs(double(data.tsdf_m[v]) - double(other[b]));
    ++n;
  }
  return n > 0 ? sum / double(n) : kNaN;
}

/// The frames of the experiment: clean (noise-free) and as the schemes see them.
struct Frames {
  std::vector<size_t> pose_index;        // into the scene's trajectory
  std::vector<Eigen::Matrix4d> T_W_C;    // each frame's pose as the saved dataset holds it
  std::vector<DepthImage> clean, noisy;  // as the saved datasets hold them (noisy == clean without noise)
  std::vector<DepthImage> clean_raw;     // as rendered (the noise of further seeds is applied to these)
};

void fuse(Engine& engine, TsdfVolume& volume, const std::vector<DepthImage>& depth, const SceneSpec& spec,
          const Frames& frames, const DemoOptions& options, Progress& progress) {
  IntegrationParams params{spec.min_depth_m, spec.max_depth_m, options.forget_rate, options.forget_threshold_mu};
  params.forget_came = options.forget_came;
  ProjectiveIntegrator integrator(engine, volume);
  for (size_t f = 0; f < depth.size(); ++f) {
    integrator.integrate(volume, depth[f], spec.K, frames.T_W_C[f], params);
    progress.update(f + 1);
  }
}

std::string v3(const Eigen::Vector3d& v) {
  char text[96];
  std::snprintf(text, sizeof text, "(%.3f, %.3f, %.3f)", v.x(), v.y(), v.z());
  return text;
}

/// The scene in words for the report.
std::vector<std::string> describe_scene(const SceneSpec& spec, const std::vector<size_t>& poses) {
  std::vector<std::string> out;
  char text[512];
  for (const Solid& solid : spec.scene.solids()) {
    if (const auto* p = std::get_if<Plane>(&solid)) {
      out.push_back("plane through " + v3(p->point_W) + " m, normal " + v3(p->normal_W) + " (solid behind it)");
    } else if (const auto* c = std::get_if<Cylinder>(&solid)) {
      std::snprintf(text, sizeof text, "cylinder: base centre %s m, axis %s, radius %.3f m, height %.3f m",
                    v3(c->base_center_W).c_str(), v3(c->axis_W).c_str(), c->radius_m, c->height_m);
      out.push_back(text);
    } else if (const auto* s = std::get_if<Sphere>(&solid)) {
      std::snprintf(text, sizeof text, "sphere: centre %s m, radius %.3f m", v3(s->center_W).c_str(), s->radius_m);
      out.push_back(text);
    } else if (const auto* b = std::get_if<Box>(&solid)) {
      out.push_back("box: centre " + v3(b->center_W) + " m, size " + v3(b->size_m) + " m");
    } else if (const auto* k = std::get_if<Capsule>(&solid)) {
      std::snprintf(text, sizeof text, "capsule: %s m to %s m, radius %.3f m", v3(k->p0_W).c_str(), v3(k->p1_W).c_str(),
                    k->radius_m);
      out.push_back(text);
    }
  }
  std::snprintf(text, sizeof text, "camera: %dx%d px, fx %.1f, fy %.1f, cx %.1f, cy %.1f px, depth %.2f ... %.2f m",
                spec.K.width, spec.K.height, spec.K.fx, spec.K.fy, spec.K.cx, spec.K.cy, spec.min_depth_m,
                spec.max_depth_m);
  out.push_back(text);
  const Eigen::Vector3d first = spec.T_W_C[poses.front()].topRightCorner<3, 1>();
  const Eigen::Vector3d last = spec.T_W_C[poses.back()].topRightCorner<3, 1>();
  std::snprintf(text, sizeof text,
                "trajectory: %zu of the scene's %zu poses (evenly spaced), first camera at %s m, last at %s m",
                poses.size(), spec.T_W_C.size(), v3(first).c_str(), v3(last).c_str());
  out.push_back(text);
  if (spec.noise == NoiseModel::kD435) {
    std::snprintf(text, sizeof text,
                  "noise: D435 model, subpixel %.3g px, baseline %.3g m, seed %llu, quantisation %.3g m, left band %s, "
                  "shadows %s",
                  spec.d435.subpixel, spec.d435.baseline_m, (unsigned long long)spec.d435.seed,
                  spec.d435.quantisation_m, spec.d435.left_band ? "on" : "off", spec.d435.shadows ? "on" : "off");
  } else {
    std::snprintf(text, sizeof text, "noise: none");
  }
  out.push_back(text);
  return out;
}

}  // namespace

SceneSpec paper_scene_spec() {
  SceneSpec spec;
  Plane table;  // z = 0, the solid below
  table.point_W = Eigen::Vector3d::Zero();
  table.normal_W = Eigen::Vector3d::UnitZ();
  Cylinder cylinder;
  cylinder.base_center_W = Eigen::Vector3d::Zero();
  cylinder.axis_W = Eigen::Vector3d::UnitZ();
  cylinder.radius_m = 0.025;
  cylinder.height_m = 0.10;
  spec.scene.add(table);
  spec.scene.add(cylinder);
  // The D435's depth (IR) stream at 640×480 has fx ≈ fy ≈ 385 px (issue 17). The colour camera's
  // 615 px, used until 2026-12-21, made the noise ≈ 1.6× too small.
  spec.K = pinhole(kDepthFocal_px, kDepthFocal_px, 319.5, 239.5, 640, 480);
  spec.min_depth_m = 0.1;
  spec.max_depth_m = 3.0;
  const int frames = 30;
  spec.T_W_C = orbit_trajectory(Eigen::Vector3d(0, 0, 0.05), 0.45, 0.30, -165.0, -15.0, frames);
  for (int i = 0; i < frames; ++i) spec.timestamps_s.push_back(i / 30.0);
  spec.noise = NoiseModel::kD435;
  spec.d435 = D435NoiseParams{};  // subpixel 0.08, baseline 0.05 m, seed 1, 1 mm, band and shadows
  spec.d435.shadow_edge_probability = kShadowEdgeProbability;
  spec.d435.flying_pixel_probability = kFlyingPixelProbability;
  spec.d435.flying_min_disparity_px = kFlyingMinDisparity_px;
  return spec;
}

Eigen::Vector3d volume_min_corner_W(int64_t resolution) {
  const double half_voxel_m = 0.5 * kVolumeSize_m / double(std::max<int64_t>(resolution, 1));
  return {-0.5 * kVolumeSize_m - half_voxel_m, -0.5 * kVolumeSize_m - half_voxel_m, -0.3};
}

std::vector<ControlPoint> paper_control_points() {
  const double diag = 0.015 / std::sqrt(2.0);
  return {
      {1, "1 table", "5 cm above the open table, 0.19 m from the cylinder", {0.15, -0.15, 0.05}},
      {2, "2 side", "3 cm beside the cylinder at half its height (camera side)", {0.0, -0.055, 0.05}},
      {3, "3 top", "1.5 cm above the top face, 1.25 cm from its centre (camera side)", {0.0, -0.0125, 0.115}},
      {4, "4 rim", "1.5 cm from the top rim, diagonally (45 deg up and out)", {0.0, -0.025 - diag, 0.10 + diag}},
  };
}

std::vector<SchemeSpec> paper_schemes() {
  std::vector<SchemeSpec> out{{"average", "average", MergeScheme::kAverage, 3.0, false},
                              {"minimum", "minimum", MergeScheme::kMinimum, 3.0, false}};
  for (int n = 1; n <= 5; ++n) {
    out.push_back({"exp n=" + std::to_string(n), "exp_n" + std::to_string(n), MergeScheme::kExp, double(n), false});
  }
  out.push_back({"twin", "twin", MergeScheme::kAverage, 3.0, true});
  return out;
}

std::string status_text(const ForceResult& r) {
  std::string out;
  auto add = [&](uint32_t bit, const char* name) {
    if (!(r.status & bit)) return;
    if (!out.empty()) out += '|';
    out += name;
  };
  // "inside" replaces "ok" for readability: an inside point has a force (F_max along ĝ).
  if ((r.status & force_status::kInsideObject) == 0) add(force_status::kOk, "ok");
  add(force_status::kInsideObject, "inside");
  add(force_status::kOutsideVolume, "outside");
  add(force_status::kInsufficientlyObserved, "unobserved");
  add(force_status::kZeroGradient, "flat");
  add(force_status::kDistanceFallback, "fallback");
  if (r.filled) out += out.empty() ? "filled" : "|filled";
  return out.empty() ? "none" : out;
}

ForceComparison compare_forces(const Eigen::Vector3d& f, const Eigen::Vector3d& ref) {
  ForceComparison c;
  const double nf = f.norm(), nr = ref.norm();
  c.cosine = (nf > 0 && nr > 0) ? f.dot(ref) / (nf * nr) : kNaN;
  c.norm_diff = nf - nr;
  return c;
}

uint64_t estimate_output_bytes(const DemoOptions& options) {
  constexpr uint64_t kFiguresAndReportBytes = uint64_t{16} << 20;  // two PNG figures, results.csv, report.md
  constexpr uint64_t kPerFileOverheadBytes = 4096;                 // headers, one block per file
  const SceneSpec spec = options.scene_file ? load_scene_spec(*options.scene_file) : paper_scene_spec();
  const auto resolution = static_cast<uint64_t>(
      std::max<int64_t>(0, options.resolution.value_or(options.quick ? kQuickResolution : kPaperResolution)));
  const uint64_t frames =
      options.frames ? static_cast<uint64_t>(std::max(0, *options.frames))
                     : (options.quick ? std::min<uint64_t>(kQuickFrames, spec.T_W_C.size()) : spec.T_W_C.size());
  uint64_t bytes = kFiguresAndReportBytes;
  {  // the datasets are written in every run (fused from as saved), then removed without write_datasets
    const uint64_t frame_bytes = 2 * uint64_t(spec.K.width) * uint64_t(spec.K.height) + uint64_t(spec.K.height) +
                                 kPerFileOverheadBytes;  // 16-bit pixels, a filter byte per row
    bytes += 2 * frames * frame_bytes;                   // dataset/ and dataset_twin/
  }
  if (options.write_volumes) {
    bytes += paper_schemes().size() * 2 * (4 * resolution * resolution * resolution + kPerFileOverheadBytes);
  }
  return bytes;
}

DemoResult run_demo(Engine& engine, const DemoOptions& options) {
  const double t_start = now_s();
  const bool talk = options.show_progress;
  DemoResult result;

  // --- Settings --------------------------------------------------------------------------------
  const SceneSpec spec = options.scene_file ? load_scene_spec(*options.scene_file) : paper_scene_spec();
  if (has_motion(spec)) {
    throw Error(ErrorCode::kInvalidArgument, "demo: --scene " + options.scene_file->string() +
                                                 " has moving solids; the paper's experiment is a static scene");
  }
  result.scene_source = options.scene_file ? options.scene_file->string()
                                           : std::string("built-in (the same as host/scenes/paper_cylinder.json)");
  const int64_t resolution = options.resolution.value_or(options.quick ? kQuickResolution : kPaperResolution);
  if (resolution < 16 || resolution > 1600) {
    invalid("--resolution must be 16 … 1600 (band indices are 32-bit), got " + std::to_string(resolution));
  }
  const size_t frame_count =
      options.frames ? static_cast<size_t>(std::max(0, *options.frames))
                     : (options.quick ? std::min<size_t>(kQuickFrames, spec.T_W_C.size()) : spec.T_W_C.size());
  // The readings (docs/paper_literal.md) come in options: force, exp_weight, first_weight_one.
  const ForceParams force = options.force;
  validate(force);
  result.paper_literal = options.paper_literal;
  Frames frames;
  frames.pose_index = pick_frames(spec.T_W_C.size(), frame_count);
  result.noisy = options.noise && spec.noise == NoiseModel::kD435;
  VolumeConfig base = VolumeConfig::cube(resolution, kVolumeSize_m, kTruncation_m, volume_min_corner_W(resolution));
  base.storage = options.storage;
  base.exp_weight = options.exp_weight;              // eq. 5's reading
  base.first_weight_one = options.first_weight_one;  // eq. 3's
  validate(base);
  result.resolution = resolution;
  result.voxel_size_m = base.voxel_size_m;
  result.frames = static_cast<int>(frame_count);
  result.points = paper_control_points();
  result.force = force;
  result.scene_lines = describe_scene(spec, frames.pose_index);
  const DeviceInfo& device = engine.device();
  result.device =
      device.name + " (" + to_string(device.type) + ", " + device.driver_name + " " + device.driver_info + ")";
  std::filesystem::create_directories(options.out_dir);
  {
    char text[512];
    std::snprintf(text, sizeof text, "demo: %lld^3 voxels of %.2f mm over %.1f m, mu %.2f m, %zu frames, %s, device %s",
                  (long long)resolution, 1e3 * base.voxel_size_m, kVolumeSize_m, kTruncation_m, frame_count,
                  result.noisy ? "D435 noise" : "no noise", result.device.c_str());
    progress_message(talk, text);
  }

  // --- Render ----------------------------------------------------------------------------------
  {
    const double t0 = now_s();
    Progress progress("demo: render frame", frame_count, talk);
    for (size_t f = 0; f < frame_count; ++f) {
      const size_t pose = frames.pose_index[f];
      DepthImage clean = render_depth(spec.scene, spec.K, spec.T_W_C[pose], spec.min_depth_m, spec.max_depth_m);
      // The frame index of the noise stream is the pose's index, so a subset of the trajectory
      // sees exactly the noise the full run sees on those poses.
      frames.noisy.push_back(result.noisy ? apply_d435_noise(clean, spec.K.fx, spec.d435, pose) : clean);
      frames.clean_raw.push_back(std::move(clean));
      progress.update(f + 1);
    }
    // Every volume is fused from its dataset as saved (16-bit depth, poses as text), read back,
    // so that `forcefield fuse --dataset DIR` on a saved dataset rebuilds the volume bit for bit.
    // The twin's dataset keeps 0.1 mm (kTwinDepthScale), the noisy one the D435's 1 mm steps.
    std::vector<std::pair<double, Eigen::Matrix4d>> stamped;
    for (size_t pose : frames.pose_index) stamped.emplace_back(spec.timestamps_s[pose], spec.T_W_C[pose]);
    const fs_path noisy_dir = options.out_dir / "dataset", twin_dir = options.out_dir / "dataset_twin";
    // Without noise the schemes' dataset is noise-free too, and kept at the twin's 0.1 mm.
    const double noisy_scale = result.noisy ? kNoisyDepthScale : kTwinDepthScale;
    write_tum_dataset(noisy_dir, CameraInfo{spec.K, noisy_scale, spec.min_depth_m, spec.max_depth_m}, stamped,
                      frames.noisy);
    write_tum_dataset(twin_dir, CameraInfo{spec.K, kTwinDepthScale, spec.min_depth_m, spec.max_depth_m}, stamped,
                      frames.clean_raw);
    frames.noisy.clear();
    for (const auto& [dir, images] :
         {std::pair<fs_path, std::vector<DepthImage>*>{noisy_dir, &frames.noisy}, {twin_dir, &frames.clean}}) {
      const TumDataset saved = load_tum_dataset(dir);
      if (saved.frames.size() != frame_count) {
        throw Error(ErrorCode::kDataset, "demo: " + dir.string() + " reads back " +
                                             std::to_string(saved.frames.size()) + " frames, wrote " +
                                             std::to_string(frame_count));
      }
      std::vector<Eigen::Matrix4d> poses;
      for (const DatasetFrame& f : saved.frames) {
        images->push_back(load_depth_png(f.depth_path, saved.camera.depth_scale, &spec.K));
        poses.push_back(f.T_W_C);
      }
      if (frames.T_W_C.empty()) frames.T_W_C = poses;  // both datasets hold the same pose text
    }
    if (options.write_datasets) {
      result.files.push_back(noisy_dir);
      result.files.push_back(twin_dir);
    } else {
      std::filesystem::remove_all(noisy_dir);
      std::filesystem::remove_all(twin_dir);
    }
    result.render_s = now_s() - t0;
  }

  // --- Ground truth ----------------------------------------------------------------------------
  progress_message(talk, "demo: analytic distance of every voxel (the band |sdf| < mu)");
  const double t_band = now_s();
  const Band band = compute_band(base, {0, 0, 0}, base.dims, spec.scene);
  // The detail box: the same voxel grid as the full volume, a cube around the cylinder.
  std::array<int64_t, 3> box_origin{}, box_dims{};
  for (size_t a = 0; a < 3; ++a) {
    const double lo =
        (kDetailBoxCenter_W[long(a)] - kDetailBoxHalfEdge_m - base.min_corner_m[long(a)]) / base.voxel_size_m;
    box_origin[a] = std::clamp<int64_t>(std::llround(lo), 0, base.dims[a] - 1);
    box_dims[a] = std::clamp<int64_t>(std::llround(2 * kDetailBoxHalfEdge_m / base.voxel_size_m), 1,
                                      base.dims[a] - box_origin[a]);
  }
  VolumeConfig box_config = base;
  box_config.dims = box_dims;
  box_config.min_corner_m =
      base.min_corner_m +
      base.voxel_size_m * Eigen::Vector3d(double(box_origin[0]), double(box_origin[1]), double(box_origin[2]));
  const Band box_band = compute_band(box_config, {0, 0, 0}, box_dims, spec.scene);
  result.band_s = now_s() - t_band;

  std::vector<Eigen::Vector3d> points_W;
  for (const ControlPoint& cp : result.points) {
    points_W.push_back(cp.p_W);
    const double d = spec.scene.signed_distance(cp.p_W);
    const Eigen::Vector3d g = spec.scene.sdf_gradient(cp.p_W);
    result.true_distance_m.push_back(d);
    result.true_gradient_W.push_back(g);
    result.analytic_force_W.push_back(clamp_force(d, force.clamp, force.f_max) * g);
    // How the trajectory sees the point: the projective distance each frame would store there.
    int within = 0, observing = 0;
    for (size_t f = 0; f < frame_count; ++f) {
      const Eigen::Matrix4d T_C_W = frames.T_W_C[f].inverse();
      const Observation o =
          observe_voxel(cp.p_W, T_C_W, frames.clean[f], spec.K, IntegrationParams{spec.min_depth_m, spec.max_depth_m},
                        base.truncation_distance_m);
      observing += o.valid;
      within += o.valid && o.sdf_m < base.truncation_distance_m;
    }
    result.frames_within_mu.push_back(within);
    result.frames_observing.push_back(observing);
  }

  // --- The slice of Fig. 2 ---------------------------------------------------------------------
  result.volume = base;
  const SliceSpec slice_spec = slice_at_position(base, SliceAxis::kX, 0.0);
  const SliceWindow window{-0.15, 0.15, -0.08, 0.20};  // y and z, metres
  result.slices.push_back(
      {"analytic",
       analytic_slice(
           base, slice_spec, [&](const Eigen::Vector3d& p) { return spec.scene.signed_distance(p); }, window)});

  // --- Fuse each volume ------------------------------------------------------------------------
  const std::vector<SchemeSpec> paper_order = paper_schemes();
  // Fusion order: the twin first (every scheme is compared with its forces and values), then
  // minimum merging (the exp schemes and average are compared with its values), then the rest.
  std::vector<size_t> order;
  for (size_t i = 0; i < paper_order.size(); ++i) {
    if (paper_order[i].noise_free) order.push_back(i);
  }
  for (size_t i = 0; i < paper_order.size(); ++i) {
    if (!paper_order[i].noise_free && paper_order[i].merge == MergeScheme::kMinimum) order.push_back(i);
  }
  for (size_t i = 0; i < paper_order.size(); ++i) {
    if (std::find(order.begin(), order.end(), i) == order.end()) order.push_back(i);
  }
  std::vector<ForceResult> twin_forces;
  std::vector<float> twin_band, minimum_band;  // band values of the twin and of minimum merging
  std::vector<SchemeOutcome> outcomes(paper_order.size());
  std::map<std::string, VolumeSlice> scheme_slices;  // Fig. 2's panels by scheme name
  const bool write_volumes = options.write_volumes;
  for (size_t s = 0; s < order.size(); ++s) {
    const SchemeSpec& scheme = paper_order[order[s]];
    const double t_volume = now_s();
    SchemeOutcome out;
    out.spec = scheme;
    VolumeConfig config = base;
    config.merge = scheme.merge;
    config.exp_n = scheme.exp_n;
    const bool clean_input = scheme.noise_free || !result.noisy;
    const std::vector<DepthImage>& depth = clean_input ? frames.clean : frames.noisy;
    VolumeData data;
    {
      TsdfVolume volume(engine, config);
      Progress progress("demo: [" + std::to_string(s + 1) + "/" + std::to_string(order.size()) + "] fuse " +
                            scheme.name + (clean_input ? " (noise-free)" : " (D435 noise)") + ", frame",
                        depth.size(), talk);
      const double t0 = now_s();
      fuse(engine, volume, depth, spec, frames, options, progress);
      out.fuse_s = now_s() - t0;
      ForceQuery query(engine, volume, ForceQueryOptions{ForceBackend::kDevice});
      const std::vector<ForceResult> gpu = query.compute(points_W, force);
      data = volume.read_all();
      // Cross-check the GPU forces against the literal eq. 6–15 reference (CpuForceQuery, double
      // precision, the parity tests' oracle) on the same read-back data.
      const std::vector<ForceResult> cpu = CpuForceQuery(config, data).compute(points_W, force);
      for (size_t p = 0; p < gpu.size(); ++p) {
        ++result.cpu_check_points;
        if (gpu[p].status != cpu[p].status) ++result.cpu_check_status_mismatches;
        result.cpu_check_max_force_diff =
            std::max(result.cpu_check_max_force_diff, (gpu[p].force_W - cpu[p].force_W).norm());
        result.cpu_check_max_distance_diff_m =
            std::max(result.cpu_check_max_distance_diff_m, std::abs(gpu[p].distance_m - cpu[p].distance_m));
      }
      if (scheme.noise_free) twin_forces = gpu;
      for (size_t p = 0; p < gpu.size(); ++p) {
        PointOutcome po;
        po.force = gpu[p];
        po.distance_error_m = gpu[p].distance_m - result.true_distance_m[p];
        po.vs_analytic = compare_forces(gpu[p].force_W, result.analytic_force_W[p]);
        po.vs_twin = compare_forces(gpu[p].force_W, twin_forces.at(p).force_W);
        out.points.push_back(po);
      }
    }  // the GPU volume is freed here
    const TsdfErrors errors = tsdf_errors(band, data);
    out.mae_band_m = errors.mae_band_m;
    out.mae_near_m = errors.mae_near_m;
    out.observed_band_fraction = errors.observed_fraction;
    out.band_voxels_observed = errors.observed;
    out.mae_shell_m = errors.mae_shell_m;
    out.mae_vs_twin_m = scheme.noise_free ? 0.0 : mean_difference(band, data, twin_band);
    out.mae_vs_minimum_m =
        scheme.merge == MergeScheme::kMinimum || scheme.noise_free ? kNaN : mean_difference(band, data, minimum_band);
    if (scheme.noise_free) twin_band = band_values(band, data);
    if (scheme.merge == MergeScheme::kMinimum && !scheme.noise_free) minimum_band = band_values(band, data);
    if (std::find(std::begin(kFig2Panels), std::end(kFig2Panels), scheme.name) != std::end(kFig2Panels)) {
      scheme_slices.emplace(scheme.name, extract_slice(config, data, slice_spec, window));
    }
    if (write_volumes) {
      const auto dir = options.out_dir / "volumes" / scheme.slug;
      write_volume_dir(dir, config, data, static_cast<int64_t>(depth.size()));
      result.files.push_back(dir);
    }

    // Noise sensitivity: the same scheme on noise-free depth in the detail box.
    out.noise_sensitivity_m = kNaN;
    if (!clean_input) {
      VolumeConfig clean_config = box_config;
      clean_config.merge = scheme.merge;
      clean_config.exp_n = scheme.exp_n;
      TsdfVolume clean_volume(engine, clean_config);
      Progress progress("demo:       and noise-free in the " + std::to_string(box_dims[0]) + "^3 box, frame",
                        depth.size(), talk);
      fuse(engine, clean_volume, frames.clean, spec, frames, options, progress);
      ForceQuery query(engine, clean_volume, ForceQueryOptions{ForceBackend::kDevice});
      out.noise_free_forces = query.compute(points_W, force);
      for (size_t p = 0; p < out.noise_free_forces.size(); ++p) {
        out.noise_free_vs_analytic.push_back(
            compare_forces(out.noise_free_forces[p].force_W, result.analytic_force_W[p]));
      }
      const VolumeData clean = clean_volume.read_all();
      double sum = 0;
      int64_t n = 0;
      for (size_t b = 0; b < box_band.index.size(); ++b) {
        const size_t v = box_band.index[b];
        const int64_t k = int64_t(v) % box_dims[2], j = (int64_t(v) / box_dims[2]) % box_dims[1],
                      i = int64_t(v) / (box_dims[1] * box_dims[2]);
        const auto w =
            static_cast<size_t>(config.linear_index(i + box_origin[0], j + box_origin[1], k + box_origin[2]));
        if (!(clean.weight[v] > 0) || !(data.weight[w] > 0)) continue;
        sum += std::abs(double(data.tsdf_m[w]) - double(clean.tsdf_m[v]));
        ++n;
      }
      if (n > 0) out.noise_sensitivity_m = sum / double(n);
    }
    out.total_s = now_s() - t_volume;
    outcomes[order[s]] = std::move(out);
  }
  result.schemes = std::move(outcomes);
  for (const char* name : kFig2Panels) {
    if (scheme_slices.count(name)) result.slices.push_back({name, scheme_slices.at(name)});
  }

  // --- The study: K seeds × the grid of control points, in the detail box ---------------------
  {
    StudyInputs in;
    in.spec = &spec;
    in.pose_index = &frames.pose_index;
    in.T_W_C = &frames.T_W_C;
    in.clean = &frames.clean;
    in.clean_raw = &frames.clean_raw;
    in.first_noisy = &frames.noisy;
    in.noisy_depth_scale = result.noisy ? kNoisyDepthScale : kTwinDepthScale;
    in.box_config = box_config;
    in.box_band_index = box_band.index;
    in.box_band_truth_m = box_band.truth_m;
    in.schemes = paper_order;
    in.force = force;
    in.forget_rate = options.forget_rate;
    in.forget_threshold_mu = options.forget_threshold_mu;
    in.forget_came = options.forget_came;
    in.seeds = options.seeds.value_or(options.quick ? kQuickSeeds : kDefaultSeeds);
    in.first_seed = spec.d435.seed;
    in.noisy = result.noisy;
    in.show_progress = talk;
    result.study = run_study(engine, in);
  }
  result.wall_s = now_s() - t_start;
  return result;
}

}  // namespace forcefield::demo
