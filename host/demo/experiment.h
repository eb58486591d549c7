#pragma once
// The paper's validation experiment (Bien et al. 2024, §IV-A, Fig. 2 and Fig. 3) in simulation:
// `forcefield demo`.
//
// A 5 cm × 10 cm cylinder stands on a table (host/scenes/paper_cylinder.json, also built here in
// code by paper_scene_spec()). A wrist-camera-like arc of 30 D435-like depth images (640×480) is
// rendered, and fused into a 512³ TSDF over a 1.2 m cube (μ = 0.15 m) with each merge scheme —
// average, minimum, exp n = 1 … 5 — one volume at a time on the GPU. Forces are queried on the
// GPU at four control points in the spirit of Fig. 3b (n = 3, step s = 2) and compared with two
// references: the analytic scene (true distance and gradient) and the "digital twin", the same
// pipeline (average merging) on the noise-free rendering of the same trajectory. Per scheme the
// TSDF's mean absolute error against the analytic distance is measured, and its sensitivity to
// noise: the same scheme is also fused from the noise-free frames in a box around the cylinder
// (cheap: the box has the full volume's voxel grid), and the noisy and noise-free volumes are
// compared voxel by voxel. Outputs: the datasets and (with --volumes) each volume as
// `forcefield fuse` writes it, written by run_demo(); results.csv, report.md, fig_slices.png and
// fig_forces.png, written from its result by demo/report.h (the findings: demo/findings.h).
//
// Frames and units: world frame W with z up, the table top at z = 0 and the cylinder's axis on
// the z axis; metres; forces are Ψ(1/d) in 1/m (forcefield/force.h).

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "demo/study.h"
#include "figures/slices.h"
#include "forcefield/engine.h"
#include "forcefield/force.h"
#include "forcefield/volume_config.h"
#include "scene/scene_json.h"

namespace forcefield::demo {

/// The paper's volume: 512³ voxels over a 1.2 m cube, μ = 0.15 m (§IV-A).
inline constexpr int64_t kPaperResolution = 512;
inline constexpr int64_t kQuickResolution = 128;
inline constexpr int kQuickFrames = 10;
inline constexpr double kVolumeSize_m = 1.2;
inline constexpr double kTruncation_m = 0.15;
/// World position of the volume's min corner for `resolution` voxels per edge: the cube
/// x, y ∈ [−0.6, 0.6], z ∈ [−0.3, 0.9] m (the table z = 0, the cylinder and every camera of the arc
/// lie inside) shifted by half a voxel along −x and −y, so that the planes x = 0 and y = 0 (and the
/// cylinder's axis) pass through voxel centres. The force gradient is evaluated at the centre of
/// the voxel holding the control point; a point on a voxel face (x = 0 on the unshifted grid)
/// would leave that choice to float rounding, which flips the sign of the force's x component
/// between otherwise equal volumes.
Eigen::Vector3d volume_min_corner_W(int64_t resolution);
/// The box around the cylinder in which the noise-free volume of every scheme is fused for the
/// noise-sensitivity measure: centre and half edge (metres); it holds every control point.
inline const Eigen::Vector3d kDetailBoxCenter_W{0.0, 0.0, 0.05};
inline constexpr double kDetailBoxHalfEdge_m = 0.225;
/// A band voxel counts as "near the object" when its true distance to a solid other than a plane
/// (the cylinder) is below this.
inline constexpr double kNearObjectDistance_m = 0.05;
/// The surface shell: band voxels with |sdf_true| below this, where the projective overestimate
/// is small and the error is mostly noise and merging.
inline constexpr double kSurfaceShell_m = 0.01;

/// Raw units per metre of the saved datasets: the noisy one in the D435's 1 mm steps (its noise
/// is quantised to 1 mm already), the twin's in 0.1 mm so that the noise-free depth stays so.
inline constexpr double kNoisyDepthScale = 1000.0;
inline constexpr double kTwinDepthScale = 10000.0;
/// The D435's depth-stream focal length at 640×480 (pixels).
inline constexpr double kDepthFocal_px = 385.0;
/// The edge artefacts of the demo's noise (d435_noise.h): our choice, documented in docs/validation.md.
inline constexpr double kShadowEdgeProbability = 0.5;
inline constexpr double kFlyingPixelProbability = 0.5;
inline constexpr double kFlyingMinDisparity_px = 1.0;

/// The scene of host/scenes/paper_cylinder.json, built from constants (so the demo runs from any
/// working directory): table = plane z = 0 (solid below), cylinder base (0, 0, 0), axis +z, radius
/// 0.025 m, height 0.10 m; the D435 depth stream 640×480, fx = fy = 385 px, depth 0.1 … 3.0 m; an
/// orbit of 30 frames at radius 0.45 m and 0.30 m above the point (0, 0, 0.05), from −165° to −15°
/// (the −y side), looking at it; D435 noise, subpixel 0.08, baseline 0.05 m, seed 1, 1 mm
/// quantisation, shadow edges and flying pixels with probability 0.5 each.
SceneSpec paper_scene_spec();

/// A control point of Fig. 3b: where it is and what the analytic scene says there.
struct ControlPoint {
  int number = 0;           // 1 … 4, as in the paper
  std::string label;        // short, e.g. "1 table"
  std::string description;  // e.g. "5 cm above the open table, 0.19 m from the cylinder"
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
};

/// The four positions (all on the side the camera arc looks from, −y, so that they are seen):
///  1: (0.15, −0.15, 0.05) — 5 cm above the open table, 0.19 m from the cylinder: answer +z;
///  2: (0, −0.055, 0.05)   — 3 cm beside the cylinder's side at half its height: answer −y;
///  3: (0, −0.0125, 0.115) — 1.5 cm above the top face, halfway from its centre to the rim on the
///     camera side: answer +z;
///  4: (0, −0.025 − 0.015/√2, 0.10 + 0.015/√2) — 1.5 cm from the top rim, diagonally outwards
///     and up at 45°: answer (0, −1, 1)/√2.
/// Their distances (1.5 … 5 cm) lie inside the usable band of n = 3, s = 2 at 512³: every cell of
/// the neighbourhood (±2 voxels = ±4.7 mm) is within μ and on the free side of the surface, and
/// the arc's rays through the points meet the surface they are near (so the reconstruction stores
/// a distance below μ there; a point 2 cm above the top face's centre is met by none, see
/// docs/validation.md).
std::vector<ControlPoint> paper_control_points();

/// One fused volume of the experiment.
struct SchemeSpec {
  std::string name;  // "average", "minimum", "exp n=3", "twin"
  std::string slug;  // file-name form: "average", "minimum", "exp_n3", "twin"
  MergeScheme merge = MergeScheme::kAverage;
  double exp_n = 3.0;
  bool noise_free = false;  // true for the twin
};

/// average, minimum, exp n = 1 … 5, then the twin (average on noise-free depth).
std::vector<SchemeSpec> paper_schemes();

struct DemoOptions {
  std::filesystem::path out_dir = "out/demo";
  bool quick = false;                               // 128³ and 10 frames instead of 512³ and 30
  std::optional<std::filesystem::path> scene_file;  // default: paper_scene_spec()
  std::optional<int64_t> resolution;                // overrides the voxels per edge
  std::optional<int> frames;                        // overrides the frame count (evenly spaced poses)
  bool noise = true;                                // false: the schemes also fuse noise-free depth
  bool write_volumes = false;                       // write each volume (--volumes; 1 GiB each at 512³)
  bool write_datasets = true;                       // write the rendered datasets (dataset/, dataset_twin/)
  bool show_progress = true;                        // progress lines on stderr
  VoxelStorage storage = VoxelStorage::kFloat32;    // every volume's device layout (--storage)
  ForceParams force;                                // the force query (defaults: n = 3, s = 2, the paper's)
  // The merge readings of every volume (docs/paper_literal.md): --exp-weight, --first-weight-one.
  ExpWeightReading exp_weight = ExpWeightReading::kMagnitude;
  bool first_weight_one = false;
  bool paper_literal = false;  // a label for the report: set_paper_literal() (or --paper-literal) made the run
  std::optional<int> seeds;    // --seeds K of the study (default kDefaultSeeds; kQuickSeeds with quick)
  // Forgetting (IntegrationParams; docs/merging.md): off by default, as the paper's static scene
  // is; --forget-rate / --forget-threshold-mu measure what it costs there (docs/dynamic.md).
  double forget_rate = 0.0;
  double forget_threshold_mu = 0.5;
  ForgetCame forget_came = ForgetCame::kSeenThrough;  // --forget-came

  /// Every documented reading taken literally: force = paper_literal(force), eq. 5 as printed,
  /// eq. 3's w₀ = 1, and the label.
  void set_paper_literal() {
    force = forcefield::paper_literal(force);
    VolumeConfig readings;
    readings = forcefield::paper_literal(readings);
    exp_weight = readings.exp_weight;
    first_weight_one = readings.first_weight_one;
    paper_literal = true;
  }
};

/// A force compared with a reference force at the same point.
struct ForceComparison {
  double cosine = 0;     // cos ∠(F, F_ref); NaN when either force is zero (no direction)
  double norm_diff = 0;  // ‖F‖ − ‖F_ref‖ in 1/m: < 0 means the obstacle seems farther
};

/// What one scheme gives at one control point.
struct PointOutcome {
  ForceResult force;            // from the GPU (ForceQuery)
  double distance_error_m = 0;  // d − d_true
  ForceComparison vs_analytic, vs_twin;
};

struct SchemeOutcome {
  SchemeSpec spec;
  double fuse_s = 0;                  // wall time of integrating every frame
  double total_s = 0;                 // wall time of the whole volume (allocation, fusion, readback,
                                      // measures, forces, writing, the noise-free box)
  double observed_band_fraction = 0;  // band voxels (|sdf_true| < μ) that are observed
  double mae_band_m = 0;              // mean |tsdf − sdf_true| over observed band voxels
  double mae_near_m = 0;              // the same over band voxels near the object
  double mae_shell_m = 0;             // the same over the surface shell |sdf_true| < kSurfaceShell_m
  double mae_vs_twin_m = 0;           // mean |tsdf − tsdf_twin| over band voxels observed in both
  double mae_vs_minimum_m = 0;        // mean |tsdf − tsdf_minimum| likewise (NaN for minimum, twin)
  int64_t band_voxels_observed = 0;
  // Noise sensitivity: mean |tsdf_noisy − tsdf_noise-free| of the same scheme over band voxels of
  // the detail box observed in both; NaN for the twin and when there is no noise.
  double noise_sensitivity_m = 0;
  std::vector<PointOutcome> points;                     // one per control point
  std::vector<ForceResult> noise_free_forces;           // the same scheme on noise-free depth (detail box)
  std::vector<ForceComparison> noise_free_vs_analytic;  // noise_free_forces against the analytic force
};

struct DemoResult {
  std::string device;  // name, type, driver
  int64_t resolution = 0;
  double voxel_size_m = 0;
  int frames = 0;
  bool noisy = true;                     // the schemes fused noisy depth
  std::string scene_source;              // "built-in (= host/scenes/paper_cylinder.json)" or the file
  std::vector<std::string> scene_lines;  // the solids, camera, trajectory and noise in words
  ForceParams force;                     // the parameters of the force query
  std::vector<ControlPoint> points;
  std::vector<double> true_distance_m;            // per point
  std::vector<Eigen::Vector3d> true_gradient_W;   // per point
  std::vector<Eigen::Vector3d> analytic_force_W;  // Ψ(1/d_true)·∇sdf per point
  // Per point, over the fused frames (noise-free): frames whose ray through the point hits a
  // surface within μ behind it (a distance below μ observed), and frames that observe it at all.
  std::vector<int> frames_within_mu, frames_observing;
  std::vector<SchemeOutcome> schemes;  // paper_schemes() order; the twin last
  VolumeConfig volume;                 // the voxel grid every scheme shares (average merging)
  std::vector<TitledSlice> slices;     // Fig. 2's panels: analytic, then the fused volumes
  // GPU vs CPU (CpuForceQuery, the literal reference, on the read-back volume), over every volume and point.
  double cpu_check_max_force_diff = 0;       // max ‖F_gpu − F_cpu‖, 1/m
  double cpu_check_max_distance_diff_m = 0;  // max |d_gpu − d_cpu|
  int cpu_check_status_mismatches = 0;
  int cpu_check_points = 0;
  double render_s = 0;                       // rendering and writing the datasets
  double band_s = 0;                         // the analytic distance of every voxel
  double wall_s = 0;                         // everything up to the report (demo::write_outputs adds the figures, CSV)
  bool paper_literal = false;                // the run was labelled paper-literal (DemoOptions::set_paper_literal)
  StudyResult study;                         // K seeds × the grid of control points
  std::vector<std::filesystem::path> files;  // everything written
};

/// An upper estimate of the bytes run_demo() and write_outputs() write with these options (the
/// datasets as raw 16-bit pixels, each volume's two arrays, a fixed allowance for the figures,
/// CSV and report), for a free-space check before the run. Reads the scene file if one is given.
uint64_t estimate_output_bytes(const DemoOptions& options);

/// Runs the experiment on `engine` and writes the datasets and volumes into options.out_dir (the
/// report, CSV and figures: demo::write_outputs). Throws forcefield::Error (e.g. kInvalidArgument
/// for a resolution < 16 or more frames than poses).
DemoResult run_demo(Engine& engine, const DemoOptions& options);

/// Short names of a force status for tables: "ok", "inside", "outside", "unobserved" (fewer than
/// ⌈v·n³⌉ observed cells), "flat" (zero gradient), "fallback" (nearest d), joined by '|', plus
/// "filled" when missing cells were completed; "none" for 0.
std::string status_text(const ForceResult& result);

/// cos ∠(F, F_ref) and ‖F‖ − ‖F_ref‖ (NaN cosine when either is zero).
ForceComparison compare_forces(const Eigen::Vector3d& force_W, const Eigen::Vector3d& reference_W);

}  // namespace forcefield::demo
