// The study of study.h: K seeds × the grid of control points, in the detail box.
#include "demo/study.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "demo/experiment.h"
#include "forcefield/error.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"
#include "util/progress.h"

namespace forcefield::demo {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool has_force(const ForceResult& f) { return (f.status & force_status::kOk) && f.force_W.norm() > 0; }

/// cos ∠(F, F_ref), a missing force scoring 0; NaN when the reference has none.
double cosine_or_zero(const ForceResult& f, const Eigen::Vector3d& ref) {
  if (!(ref.norm() > 0)) return kNaN;
  if (!has_force(f)) return 0.0;
  return f.force_W.dot(ref) / (f.force_W.norm() * ref.norm());
}

void fuse_all(Engine& engine, TsdfVolume& volume, const std::vector<DepthImage>& depth, const StudyInputs& in) {
  IntegrationParams params{in.spec->min_depth_m, in.spec->max_depth_m, in.forget_rate, in.forget_threshold_mu};
  params.forget_came = in.forget_came;
  ProjectiveIntegrator integrator(engine, volume);
  for (size_t f = 0; f < depth.size(); ++f) {
    integrator.integrate(volume, depth[f], in.spec->K, (*in.T_W_C)[f], params);
  }
}

/// Band values of a box volume, NaN where unobserved.
std::vector<float> band_values(const StudyInputs& in, const VolumeData& data) {
  std::vector<float> out(in.box_band_index.size());
  for (size_t b = 0; b < out.size(); ++b) {
    const size_t v = in.box_band_index[b];
    out[b] = data.weight[v] > 0 ? data.tsdf_m[v] : std::numeric_limits<float>::quiet_NaN();
  }
  return out;
}

double mean_abs_difference(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.empty() || b.empty()) return kNaN;
  double sum = 0;
  int64_t n = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::isnan(a[i]) || std::isnan(b[i])) continue;
    sum += std::abs(double(a[i]) - double(b[i]));
    ++n;
  }
  return n > 0 ? sum / double(n) : kNaN;
}

double mean_abs_error(const std::vector<float>& a, std::span<const float> truth) {
  double sum = 0;
  int64_t n = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::isnan(a[i])) continue;
    sum += std::abs(double(a[i]) - double(truth[i]));
    ++n;
  }
  return n > 0 ? sum / double(n) : kNaN;
}

/// Checks every point's neighbourhood in one box volume and folds it into `validity`.
void check_validity(const VolumeConfig& box, const VolumeData& data, const std::vector<StudyPoint>& points,
                    const ForceParams& force, bool free_side, std::vector<PointValidity>& validity) {
  for (size_t p = 0; p < points.size(); ++p) {
    const CellCheck c = check_point_cells(box, data, points[p].p_W, force);
    PointValidity& pv = validity[p];
    ++pv.volumes_checked;
    pv.max_cells_at_mu = std::max(pv.max_cells_at_mu, c.at_mu);
    pv.max_cells_unobserved = std::max(pv.max_cells_unobserved, c.unobserved);
    if (free_side) pv.twin_cells_behind = c.behind;
    if (!c.valid() || (free_side && c.behind > 0)) {
      ++pv.volumes_failing;
      pv.valid = false;
    }
  }
}

std::string cm(double m) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", std::round(m * 1000.0) / 10.0);
  return text;
}

}  // namespace

CellCheck check_point_cells(const VolumeConfig& box, const VolumeData& data, const Eigen::Vector3d& p_W,
                            const ForceParams& force) {
  const int h = (force.n - 1) / 2;
  const double mu_limit = box.truncation_distance_m * (1.0 - kTruncatedRelativeTolerance);
  const Eigen::Vector3d u = (p_W - box.min_corner_m) / box.voxel_size_m;
  const std::array<int64_t, 3> c{int64_t(std::floor(u.x())), int64_t(std::floor(u.y())), int64_t(std::floor(u.z()))};
  CellCheck out;
  for (int a = -h; a <= h; ++a) {
    for (int b = -h; b <= h; ++b) {
      for (int e = -h; e <= h; ++e) {
        const int64_t i = c[0] + int64_t(a) * force.step, j = c[1] + int64_t(b) * force.step,
                      k = c[2] + int64_t(e) * force.step;
        if (i < 0 || j < 0 || k < 0 || i >= box.dims[0] || j >= box.dims[1] || k >= box.dims[2]) {
          ++out.unobserved;
          continue;
        }
        const size_t v = static_cast<size_t>(box.linear_index(i, j, k));
        if (!(data.weight[v] > 0) || !std::isfinite(data.tsdf_m[v])) {
          ++out.unobserved;
        } else {
          if (std::abs(double(data.tsdf_m[v])) >= mu_limit) ++out.at_mu;
          if (!(data.tsdf_m[v] > 0)) ++out.behind;
        }
      }
    }
  }
  return out;
}

DepthImage as_saved(const DepthImage& depth, double depth_scale) {
  std::vector<uint16_t> raw(depth.depth_m.size());
  for (size_t p = 0; p < raw.size(); ++p) {
    const float d = depth.depth_m[p];
    const double r = std::round(static_cast<double>(d) * depth_scale);  // as write_tum_dataset
    raw[p] = (d > 0 && r >= 1 && r <= 65535) ? static_cast<uint16_t>(r) : uint16_t{0};
  }
  return depth_from_u16(raw, depth.width, depth.height, depth_scale);
}

std::vector<StudyPoint> study_points() {
  std::vector<StudyPoint> out;
  for (const ControlPoint& cp : paper_control_points()) {
    StudyPoint p;
    p.label = "P" + std::to_string(cp.number);
    p.group = "named";
    p.p_W = cp.p_W;
    out.push_back(p);
  }
  const double r = 0.025, top = 0.10;
  const double distances[] = {0.015, 0.03, 0.05};
  auto rad = [](double deg) { return deg * std::numbers::pi / 180.0; };
  for (int a = 0; a < 12; ++a) {  // the side: −180°, −150°, … 150°
    const double az = -180.0 + 30.0 * a;
    for (double z : {0.06, 0.08}) {  // ≥ 6 cm above the table, so the side is the nearest surface
      for (double d : distances) {
        StudyPoint p;
        p.label = "side " + std::to_string(int(az)) + "deg z" + cm(z) + " d" + cm(d);
        p.group = "side";
        p.p_W = {(r + d) * std::cos(rad(az)), (r + d) * std::sin(rad(az)), z};
        p.nominal_distance_m = d;
        out.push_back(p);
      }
    }
  }
  for (double d : distances) {  // the top: on the axis, and at half the radius at 6 azimuths
    StudyPoint centre;
    centre.label = "top axis d" + cm(d);
    centre.group = "top";
    centre.p_W = {0, 0, top + d};
    centre.nominal_distance_m = d;
    out.push_back(centre);
    for (int a = 0; a < 6; ++a) {
      const double az = -90.0 + 60.0 * a;
      StudyPoint p;
      p.label = "top " + std::to_string(int(az)) + "deg r1.25 d" + cm(d);
      p.group = "top";
      p.p_W = {0.5 * r * std::cos(rad(az)), 0.5 * r * std::sin(rad(az)), top + d};
      p.nominal_distance_m = d;
      out.push_back(p);
    }
  }
  for (int a = 0; a < 12; ++a) {  // the rim, 45° up and out
    const double az = -180.0 + 30.0 * a;
    for (double d : {0.015, 0.03}) {
      const double q = d / std::sqrt(2.0);
      StudyPoint p;
      p.label = "rim " + std::to_string(int(az)) + "deg d" + cm(d);
      p.group = "rim";
      p.p_W = {(r + q) * std::cos(rad(az)), (r + q) * std::sin(rad(az)), top + q};
      p.nominal_distance_m = d;
      out.push_back(p);
    }
  }
  return out;
}

double t_quantile_975(int dof) {
  static constexpr double kTable[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
                                      2.201,  2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
                                      2.080,  2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042};
  if (dof < 1) return kNaN;
  if (dof <= 30) return kTable[dof - 1];
  const double z = 1.959964, v = double(dof);
  return z + (z * z * z + z) / (4 * v) + (5 * std::pow(z, 5) + 16 * z * z * z + 3 * z) / (96 * v * v);
}

Interval mean_interval(std::span<const double> values) {
  Interval out;
  double sum = 0;
  int n = 0;
  for (double v : values) {
    if (!std::isfinite(v)) continue;
    sum += v;
    ++n;
  }
  out.n = n;
  if (n == 0) return out;
  out.mean = sum / n;
  if (n < 2) return out;
  double ss = 0;
  for (double v : values) {
    if (std::isfinite(v)) ss += (v - out.mean) * (v - out.mean);
  }
  const double half = t_quantile_975(n - 1) * std::sqrt(ss / (n - 1)) / std::sqrt(double(n));
  out.low = out.mean - half;
  out.high = out.mean + half;
  return out;
}

const char* metric_name(Metric m) {
  switch (m) {
    case Metric::kCosAnalytic: return "cos_vs_analytic";
    case Metric::kCosTwin: return "cos_vs_twin";
    case Metric::kNormDiffAnalytic: return "norm_diff_vs_analytic_per_m";
    case Metric::kNormDiffTwin: return "norm_diff_vs_twin_per_m";
    case Metric::kAbsNormDiffAnalytic: return "abs_norm_diff_vs_analytic_per_m";
    case Metric::kAbsNormDiffTwin: return "abs_norm_diff_vs_twin_per_m";
    case Metric::kCosOwnNoiseFree: return "cos_vs_own_noise_free";
  }
  return "unknown";
}

double metric_value(const SchemeStudy& s, Metric m, size_t p, size_t k) {
  switch (m) {
    case Metric::kCosAnalytic: return s.cos_analytic[p][k];
    case Metric::kCosTwin: return s.cos_twin[p][k];
    case Metric::kNormDiffAnalytic: return s.norm_diff_analytic[p][k];
    case Metric::kNormDiffTwin: return s.norm_diff_twin[p][k];
    case Metric::kAbsNormDiffAnalytic: return std::abs(s.norm_diff_analytic[p][k]);
    case Metric::kAbsNormDiffTwin: return std::abs(s.norm_diff_twin[p][k]);
    case Metric::kCosOwnNoiseFree: return s.cos_own_noise_free[p][k];
  }
  return kNaN;
}

namespace {
/// Mean of the finite values of f(i) for i in [0, n) (NaN when none is).
template <typename F>
double finite_mean(size_t n, F&& f) {
  double sum = 0;
  int count = 0;
  for (size_t i = 0; i < n; ++i) {
    const double v = f(i);
    if (!std::isfinite(v)) continue;
    sum += v;
    ++count;
  }
  return count > 0 ? sum / count : kNaN;
}
}  // namespace

std::vector<double> point_means(const StudyResult& study, const SchemeStudy& s, Metric m) {
  std::vector<double> out;
  for (size_t p = 0; p < study.points.size(); ++p) {
    if (!study.validity[p].valid) continue;
    out.push_back(finite_mean(size_t(study.seeds), [&](size_t k) { return metric_value(s, m, p, k); }));
  }
  return out;
}

std::vector<double> seed_means(const StudyResult& study, const SchemeStudy& s, Metric m) {
  std::vector<double> out;
  for (size_t k = 0; k < size_t(study.seeds); ++k) {
    out.push_back(finite_mean(study.points.size(),
                              [&](size_t p) { return study.validity[p].valid ? metric_value(s, m, p, k) : kNaN; }));
  }
  return out;
}

Interval over_points(const StudyResult& study, const SchemeStudy& s, Metric m) {
  return mean_interval(point_means(study, s, m));
}
Interval over_seeds(const StudyResult& study, const SchemeStudy& s, Metric m) {
  return mean_interval(seed_means(study, s, m));
}

Interval paired_seed_values(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> d;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) d.push_back(a[i] - b[i]);
  return mean_interval(d);
}
Interval paired_over_points(const StudyResult& study, const SchemeStudy& a, const SchemeStudy& b, Metric m) {
  return paired_seed_values(point_means(study, a, m), point_means(study, b, m));
}
Interval paired_over_seeds(const StudyResult& study, const SchemeStudy& a, const SchemeStudy& b, Metric m) {
  return paired_seed_values(seed_means(study, a, m), seed_means(study, b, m));
}

int valid_point_count(const StudyResult& study) {
  return static_cast<int>(
      std::count_if(study.validity.begin(), study.validity.end(), [](const PointValidity& v) { return v.valid; }));
}

const SchemeStudy* find_study_scheme(const StudyResult& study, const std::string& name) {
  for (const auto& s : study.schemes) {
    if (s.name == name) return &s;
  }
  return nullptr;
}

StudyResult run_study(Engine& engine, const StudyInputs& in) {
  if (in.seeds < 1) throw Error(ErrorCode::kInvalidArgument, "demo: --seeds must be >= 1");
  const double t_start = now_s();
  StudyResult study;
  study.seeds = in.seeds;
  study.box_dims = in.box_config.dims;
  study.points = study_points();
  const Scene& scene = in.spec->scene;
  std::vector<Eigen::Vector3d> points_W;
  for (StudyPoint& p : study.points) {
    p.true_distance_m = scene.signed_distance(p.p_W);
    p.true_gradient_W = scene.sdf_gradient(p.p_W);
    p.analytic_force_W = clamp_force(p.true_distance_m, in.force.clamp, in.force.f_max) * p.true_gradient_W;
    if (p.group == "named") p.nominal_distance_m = p.true_distance_m;
    points_W.push_back(p.p_W);
  }
  study.validity.assign(study.points.size(), PointValidity{});
  const size_t P = study.points.size();

  auto config_for = [&](const SchemeSpec& s) {
    VolumeConfig c = in.box_config;
    c.merge = s.merge;
    c.exp_n = s.exp_n;
    return c;
  };
  struct Fused {
    std::vector<ForceResult> forces;
    std::vector<float> band;
  };
  auto fuse_box = [&](const SchemeSpec& s, const std::vector<DepthImage>& depth, bool is_twin = false) {
    const VolumeConfig c = config_for(s);
    TsdfVolume volume(engine, c);
    fuse_all(engine, volume, depth, in);
    ForceQuery query(engine, volume, ForceQueryOptions{ForceBackend::kDevice});
    Fused out;
    out.forces = query.compute(points_W, in.force);
    const VolumeData data = volume.read_all();
    check_validity(c, data, study.points, in.force, is_twin, study.validity);
    out.band = band_values(in, data);
    return out;
  };

  // The noise-free volumes: the twin, and each noisy scheme's own.
  std::vector<const SchemeSpec*> noisy;
  const SchemeSpec* twin = nullptr;
  for (const SchemeSpec& s : in.schemes) {
    if (s.noise_free) {
      twin = &s;
    } else {
      noisy.push_back(&s);
    }
  }
  if (twin == nullptr) throw Error(ErrorCode::kInvalidArgument, "demo: the study needs the twin");
  const size_t work = 1 + noisy.size() * (1 + size_t(in.seeds));
  Progress progress("demo: study (" + std::to_string(in.seeds) + " seeds x " + std::to_string(noisy.size()) +
                        " schemes, " + std::to_string(P) + " points, " + std::to_string(in.box_config.dims[0]) +
                        "^3 box), volume",
                    work, in.show_progress);
  size_t done = 0;
  const Fused twin_fused = fuse_box(*twin, *in.clean, true);
  progress.update(++done);
  study.twin_forces = twin_fused.forces;
  std::vector<std::vector<ForceResult>> own_clean(noisy.size());
  std::vector<std::vector<float>> own_clean_band(noisy.size());
  for (size_t s = 0; s < noisy.size(); ++s) {
    Fused f = fuse_box(*noisy[s], *in.clean);
    own_clean[s] = std::move(f.forces);
    own_clean_band[s] = std::move(f.band);
    progress.update(++done);
  }

  study.schemes.resize(noisy.size());
  for (size_t s = 0; s < noisy.size(); ++s) {
    SchemeStudy& out = study.schemes[s];
    out.name = noisy[s]->name;
    for (auto* v : {&out.cos_analytic, &out.cos_twin, &out.norm_diff_analytic, &out.norm_diff_twin,
                    &out.cos_own_noise_free, &out.distance_m}) {
      v->assign(P, std::vector<double>(size_t(in.seeds), kNaN));
    }
    out.status.assign(P, std::vector<uint32_t>(size_t(in.seeds), 0));
  }
  // Minimum merging first in each seed: the others are compared with its values.
  std::vector<size_t> order(noisy.size());
  for (size_t s = 0; s < order.size(); ++s) order[s] = s;
  std::stable_partition(order.begin(), order.end(), [&](size_t s) { return noisy[s]->merge == MergeScheme::kMinimum; });

  for (int k = 0; k < in.seeds; ++k) {
    const uint64_t seed = in.first_seed + uint64_t(k);
    study.seed_values.push_back(seed);
    std::vector<DepthImage> depth;
    if (!in.noisy) {
      depth = *in.clean;
    } else if (k == 0) {
      depth = *in.first_noisy;  // exactly the main run's frames
    } else {
      D435NoiseParams noise = in.spec->d435;
      noise.seed = seed;
      for (size_t f = 0; f < in.clean_raw->size(); ++f) {
        depth.push_back(as_saved(apply_d435_noise((*in.clean_raw)[f], in.spec->K.fx, noise, (*in.pose_index)[f]),
                                 in.noisy_depth_scale));
      }
    }
    std::vector<float> minimum_band;
    for (size_t s : order) {
      const Fused f = fuse_box(*noisy[s], depth);
      SchemeStudy& out = study.schemes[s];
      for (size_t p = 0; p < P; ++p) {
        const ForceResult& r = f.forces[p];
        const Eigen::Vector3d& Fa = study.points[p].analytic_force_W;
        const ForceResult& tw = study.twin_forces[p];
        const Eigen::Vector3d Ft = has_force(tw) ? tw.force_W : Eigen::Vector3d::Zero();
        const ForceResult& own = own_clean[s][p];
        const Eigen::Vector3d Fo = has_force(own) ? own.force_W : Eigen::Vector3d::Zero();
        out.cos_analytic[p][size_t(k)] = cosine_or_zero(r, Fa);
        out.cos_twin[p][size_t(k)] = cosine_or_zero(r, Ft);
        out.cos_own_noise_free[p][size_t(k)] = cosine_or_zero(r, Fo);
        const double norm = has_force(r) ? r.force_W.norm() : 0.0;
        out.norm_diff_analytic[p][size_t(k)] = norm - Fa.norm();
        out.norm_diff_twin[p][size_t(k)] = has_force(tw) ? norm - Ft.norm() : kNaN;
        out.status[p][size_t(k)] = r.status;
        out.distance_m[p][size_t(k)] = r.distance_m;
      }
      out.noise_sensitivity_m.push_back(in.noisy ? mean_abs_difference(f.band, own_clean_band[s]) : kNaN);
      out.mae_analytic_m.push_back(mean_abs_error(f.band, in.box_band_truth_m));
      out.mae_twin_m.push_back(mean_abs_difference(f.band, twin_fused.band));
      const bool is_minimum = noisy[s]->merge == MergeScheme::kMinimum;
      out.mae_minimum_m.push_back(is_minimum ? kNaN : mean_abs_difference(f.band, minimum_band));
      if (is_minimum) minimum_band = f.band;
      progress.update(++done);
    }
  }
  study.wall_s = now_s() - t_start;
  return study;
}

}  // namespace forcefield::demo
