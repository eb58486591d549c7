#pragma once
// The statistical part of `forcefield demo` (internal to host/demo): the experiment repeated over K
// noise seeds and over a grid of control points around the cylinder, so that a claim about the
// merging schemes comes with a 95 % confidence interval instead of four numbers from one noise
// realisation.
//
// Per seed k (the D435 noise seeded with k; seed 1 is the main run's noise), every noisy scheme is
// fused in the detail box (the full volume's voxel grid around the cylinder, experiment.h), so its
// voxels, and the forces at every point of the study, are exactly what the full volume would hold;
// the twin and each scheme's noise-free volume are fused once. At each point the GPU force
// (ForceQuery) is compared with the analytic force and with the twin's.
//
// A point enters the statistics only if it passes the band-validity check in every volume of the
// study (every seed of every scheme, each scheme's noise-free volume and the twin): each of its n³
// neighbourhood cells (step s, around the voxel holding it) lies inside the volume, is observed,
// and holds |tsdf| < μ·(1 − kTruncatedRelativeTolerance); and in the twin (noise-free) each holds
// tsdf > 0. A point whose cells touch μ gets its direction from the truncation edge, not from the
// surface; one whose cells the noise-free twin puts at or behind a surface lies in an occlusion
// shadow (the region up to μ behind what the cameras saw, which a projective TSDF stores as
// inside): neither measures the merging near a seen surface, so they are reported, not kept. The
// free-side test is made on the twin only: a noisy scheme reading a cell as inside is a result.
//
// Intervals (docs/validation.md, "Statistics"): over positions — each valid point's value averaged
// over the seeds, then a Student-t interval over the points (what "on average over positions"
// generalises over); over seeds — each seed's mean over the valid points, a t-interval over the
// seeds (the noise alone). Paired differences between two schemes use the same units.
#include <array>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "forcefield/camera.h"
#include "forcefield/engine.h"
#include "forcefield/force.h"
#include "forcefield/volume_config.h"
#include "scene/scene_json.h"

namespace forcefield::demo {

struct SchemeSpec;

/// Seeds by default: enough that the intervals over seeds of the TSDF measures are a few percent
/// of their means, and that the run stays within 10 minutes on the project's 2-core VM.
inline constexpr int kDefaultSeeds = 8;
inline constexpr int kQuickSeeds = 3;
inline constexpr double kConfidenceLevel = 0.95;

/// One control point of the study.
struct StudyPoint {
  std::string label;  // "P1" … "P4" (the paper's positions), "side -90deg z6 d1.5", "top …", "rim …"
  std::string group;  // "named", "side", "top", "rim"
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  double nominal_distance_m = 0;  // the distance it was placed at
  double true_distance_m = 0;     // the analytic scene's signed distance
  Eigen::Vector3d true_gradient_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d analytic_force_W = Eigen::Vector3d::Zero();  // Ψ(1/d_true)·∇sdf
};

/// The points: the paper's four positions (paper_control_points()), then a grid around the
/// cylinder at 1.5, 3 and 5 cm: its side (12 azimuths × 2 heights × 3 distances), its top (the
/// axis and 6 azimuths at half the radius × 3 distances) and its top rim (12 azimuths × 1.5 and
/// 3 cm, 45° up and out). Positions only; run_study() fills the analytic fields.
std::vector<StudyPoint> study_points();

/// Band validity of one point over every volume of the study.
struct PointValidity {
  bool valid = true;
  int volumes_checked = 0;
  int volumes_failing = 0;       // volumes in which some cell is unobserved, outside or at μ
  int max_cells_at_mu = 0;       // the most cells at |tsdf| ≥ μ(1 − tol) in one volume
  int max_cells_unobserved = 0;  // the most unobserved or outside cells in one volume
  int twin_cells_behind = 0;     // cells the noise-free twin holds at tsdf ≤ 0 (any fails the point)
};

/// The band-validity check of one point in one volume (`data` covers the whole of `config`):
/// counts the cells of its n³ neighbourhood (step s, around the voxel holding p_W) that are outside
/// the volume or unobserved, and those at |tsdf| ≥ μ·(1 − kTruncatedRelativeTolerance). The point
/// is valid in that volume when both counts are 0.
struct CellCheck {
  int unobserved = 0;  // outside the volume, weight 0 or not finite
  int at_mu = 0;       // observed but truncated
  int behind = 0;      // observed with tsdf ≤ 0: the volume puts the cell inside or behind a surface
  bool valid() const { return unobserved == 0 && at_mu == 0; }
};
CellCheck check_point_cells(const VolumeConfig& config, const VolumeData& data, const Eigen::Vector3d& p_W,
                            const ForceParams& force);

/// What one noisy scheme gives over the study: [point][seed] unless said otherwise.
struct SchemeStudy {
  std::string name;
  std::vector<std::vector<double>> cos_analytic, cos_twin;  // a missing force scores 0; NaN: no reference force
  std::vector<std::vector<double>> norm_diff_analytic, norm_diff_twin;  // ‖F‖ − ‖F_ref‖, 1/m
  std::vector<std::vector<double>> cos_own_noise_free;                  // against the same scheme on noise-free depth
  std::vector<std::vector<uint32_t>> status;                            // force_status bits
  std::vector<std::vector<double>> distance_m;                          // d at the point
  // Per seed, over the band voxels |sdf_true| < μ of the detail box observed in both volumes:
  std::vector<double> noise_sensitivity_m;  // mean |tsdf − tsdf of the same scheme, noise-free|
  std::vector<double> mae_analytic_m;       // mean |tsdf − sdf_true|
  std::vector<double> mae_twin_m;           // mean |tsdf − tsdf_twin|
  std::vector<double> mae_minimum_m;        // mean |tsdf − tsdf_minimum of the same seed| (NaN for minimum)
};

struct StudyResult {
  int seeds = 0;
  std::vector<uint64_t> seed_values;  // the D435 noise seeds used
  std::vector<StudyPoint> points;
  std::vector<PointValidity> validity;   // per point
  std::vector<SchemeStudy> schemes;      // the noisy schemes, paper_schemes() order
  std::vector<ForceResult> twin_forces;  // per point
  std::array<int64_t, 3> box_dims{0, 0, 0};
  double wall_s = 0;
};

/// A mean with its two-sided t-interval at kConfidenceLevel; n < 2 gives NaN bounds.
struct Interval {
  double mean = std::numeric_limits<double>::quiet_NaN();
  double low = std::numeric_limits<double>::quiet_NaN();
  double high = std::numeric_limits<double>::quiet_NaN();
  int n = 0;
  bool excludes_zero() const { return n >= 2 && (low > 0 || high < 0); }
};

/// The 97.5 % quantile of Student's t with `dof` degrees of freedom (exact table to 30, a
/// Cornish–Fisher expansion beyond: within 1e-3 there); dof < 1 gives NaN.
double t_quantile_975(int dof);
/// Mean and t-interval of the finite values (NaNs are skipped).
Interval mean_interval(std::span<const double> values);

/// The force measures the statistics use.
enum class Metric {
  kCosAnalytic,
  kCosTwin,
  kNormDiffAnalytic,
  kNormDiffTwin,
  kAbsNormDiffAnalytic,
  kAbsNormDiffTwin,
  kCosOwnNoiseFree,
};
const char* metric_name(Metric metric);

/// Value of a metric at (point, seed) for a scheme.
double metric_value(const SchemeStudy& s, Metric metric, size_t point, size_t seed);
/// Per valid point (study.validity), the metric averaged over the seeds.
std::vector<double> point_means(const StudyResult& study, const SchemeStudy& s, Metric metric);
/// Per seed, the metric averaged over the valid points.
std::vector<double> seed_means(const StudyResult& study, const SchemeStudy& s, Metric metric);
/// Interval over positions / over seeds of a metric.
Interval over_points(const StudyResult& study, const SchemeStudy& s, Metric metric);
Interval over_seeds(const StudyResult& study, const SchemeStudy& s, Metric metric);
/// Paired difference a − b over positions / over seeds.
Interval paired_over_points(const StudyResult& study, const SchemeStudy& a, const SchemeStudy& b, Metric metric);
Interval paired_over_seeds(const StudyResult& study, const SchemeStudy& a, const SchemeStudy& b, Metric metric);
/// Paired difference a − b of a per-seed TSDF measure (noise_sensitivity_m, mae_*).
Interval paired_seed_values(const std::vector<double>& a, const std::vector<double>& b);
int valid_point_count(const StudyResult& study);
const SchemeStudy* find_study_scheme(const StudyResult& study, const std::string& name);

/// What run_study needs from the experiment.
struct StudyInputs {
  const SceneSpec* spec = nullptr;
  const std::vector<size_t>* pose_index = nullptr;       // the fused poses' indices (the noise's frame index)
  const std::vector<Eigen::Matrix4d>* T_W_C = nullptr;   // their poses, as the saved dataset holds them
  const std::vector<DepthImage>* clean = nullptr;        // noise-free frames as saved (the twin's input)
  const std::vector<DepthImage>* clean_raw = nullptr;    // noise-free frames as rendered (the noise's input)
  const std::vector<DepthImage>* first_noisy = nullptr;  // the main run's noisy frames as saved (seed first_seed)
  double noisy_depth_scale = 1000.0;                     // the noisy dataset's raw units per metre
  VolumeConfig box_config;                               // the detail box (merge fields set per scheme)
  std::span<const uint32_t> box_band_index;              // band voxels of the box, linear index in the box
  std::span<const float> box_band_truth_m;               // their analytic distance
  std::vector<SchemeSpec> schemes;                       // paper_schemes() (the twin among them)
  ForceParams force;
  double forget_rate = 0.0, forget_threshold_mu = 0.5;  // IntegrationParams' forgetting (DemoOptions)
  ForgetCame forget_came = ForgetCame::kSeenThrough;
  int seeds = kDefaultSeeds;
  uint64_t first_seed = 1;
  bool noisy = true;
  bool show_progress = true;
};

/// A depth image as a 16-bit dataset at depth_scale stores and reloads it (write_tum_dataset's
/// rounding, then depth_from_u16), so that a frame fused in memory equals the saved one.
DepthImage as_saved(const DepthImage& depth, double depth_scale);

/// Runs the study (throws Error like run_demo).
StudyResult run_study(Engine& engine, const StudyInputs& inputs);

}  // namespace forcefield::demo
