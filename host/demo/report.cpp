// Writers of the demo's outputs: they format a DemoResult and its findings (findings.h), and
// compute nothing of their own.
#include "demo/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <limits>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "demo/findings.h"
#include "demo/text.h"
#include "figures/plots.h"
#include "forcefield/error.h"
#include "util/progress.h"

namespace forcefield::demo {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// A number for the CSV: full precision, "nan" for NaN.
std::string csv_num(double v) { return std::isfinite(v) ? format("%.9g", v) : "nan"; }

std::string vec(const Eigen::Vector3d& v, int decimals) {
  return "(" + num(v.x(), decimals) + ", " + num(v.y(), decimals) + ", " + num(v.z(), decimals) + ")";
}

void write_image(const std::filesystem::path& file, const cv::Mat& image) {
  if (file.has_parent_path()) std::filesystem::create_directories(file.parent_path());
  bool ok = false;
  try {
    ok = cv::imwrite(file.string(), image);
  } catch (const cv::Exception&) {
    ok = false;
  }
  if (!ok) throw Error(ErrorCode::kIo, "cannot write " + file.string());
}

void put_text(cv::Mat& image, const std::string& text, cv::Point at, double scale, int thickness,
              const cv::Scalar& colour) {
  cv::putText(image, text, at, cv::FONT_HERSHEY_SIMPLEX, scale, colour, thickness, cv::LINE_AA);
}

}  // namespace

void write_slice_figure(const std::filesystem::path& png_file, const DemoResult& result) {
  const std::vector<TitledSlice>& panels = result.slices;
  const VolumeConfig& config = result.volume;
  SliceFigureOptions options;
  options.scale_m = config.truncation_distance_m;
  options.columns = 4;
  const double x_m = panels.front().slice.position_m;
  options.title = format(
      "Fig. 2 (simulation): TSDF slice x = %.4f m through the cylinder, %lld voxels/edge, %d frames, %s; "
      "dots = control points",
      x_m, (long long)result.resolution, result.frames, result.noisy ? "D435 noise" : "no noise");
  SliceFigure figure = render_slice_figure(panels, options);
  const int s = figure.pixels_per_voxel;
  const double beta = config.voxel_size_m;
  for (size_t p = 0; p < panels.size(); ++p) {
    const VolumeSlice& sl = panels[p].slice;
    const cv::Rect& rect = figure.panels_px[p];
    for (const ControlPoint& cp : result.points) {
      if (std::abs(cp.p_W[sl.axis == SliceAxis::kX ? 0 : sl.axis == SliceAxis::kY ? 1 : 2] - sl.position_m) > beta)
        continue;
      const double u = cp.p_W[sl.u_axis], v = cp.p_W[sl.v_axis];
      const cv::Point at(rect.x + static_cast<int>(std::lround((u - sl.u_edge_min_m) / beta * s)),
                         rect.y + rect.height - static_cast<int>(std::lround((v - sl.v_edge_min_m) / beta * s)));
      if (!rect.contains(at)) continue;
      const int radius = std::max(4, rect.width / 100);
      cv::circle(figure.image_bgr, at, radius + 2, cv::Scalar(255, 255, 255), cv::FILLED, cv::LINE_AA);
      cv::circle(figure.image_bgr, at, radius, cv::Scalar(0, 0, 0), cv::FILLED, cv::LINE_AA);
      const cv::Point label(at.x + radius + 4, at.y - radius - 2);
      put_text(figure.image_bgr, std::to_string(cp.number), label, 0.6, 4, cv::Scalar(255, 255, 255));
      put_text(figure.image_bgr, std::to_string(cp.number), label, 0.6, 1, cv::Scalar(0, 0, 0));
    }
  }
  write_image(png_file, figure.image_bgr);
}

void write_force_figure(const std::filesystem::path& png_file, const DemoResult& result) {
  std::vector<std::string> groups;
  for (const auto& cp : result.points) groups.push_back(cp.label);
  auto chart = [&](bool vs_twin, bool cosine) {
    BarChart c;
    const std::string ref = vs_twin ? "twin" : "analytic";
    c.title = cosine ? "Cosine similarity of F vs the " + ref + (vs_twin ? " (the paper's Fig. 3c)" : " force")
                     : "Norm difference ||F|| - ||F_" + ref + "||" + (vs_twin ? " (the paper's Fig. 3d)" : "");
    c.x_label = "control point";
    c.y_label = cosine ? "cosine similarity" : "||F|| - ||F_" + ref + "|| [1/m]";
    c.groups = groups;
    for (const auto& s : result.schemes) {
      if (vs_twin && s.spec.noise_free) continue;  // the twin against itself: nothing to show
      BarSeries b;
      b.name = s.spec.name;
      for (const auto& p : s.points) {
        const ForceComparison& cmp = vs_twin ? p.vs_twin : p.vs_analytic;
        b.values.push_back(cosine ? cmp.cosine : cmp.norm_diff);
      }
      c.series.push_back(b);
    }
    if (cosine) c.y_max = 1.0;
    return render_bar_chart(c);
  };
  cv::Mat top, bottom, all;
  cv::hconcat(chart(true, true), chart(false, true), top);
  cv::hconcat(chart(true, false), chart(false, false), bottom);
  cv::vconcat(top, bottom, all);
  const int header = 50;
  cv::Mat image(all.rows + header, all.cols, CV_8UC3, cv::Scalar(255, 255, 255));
  all.copyTo(image(cv::Rect(0, header, all.cols, all.rows)));
  const std::string title = format(
      "Fig. 3 (simulation): forces at the control points, %lld voxels/edge, mu = 0.15 m, n = %d, s = %d, %d frames, "
      "%s. "
      "No bar: no force",
      (long long)result.resolution, result.force.n, result.force.step, result.frames,
      result.noisy ? "D435 noise" : "no noise");
  put_text(image, title, cv::Point(20, 32), 0.7, 2, cv::Scalar(0, 0, 0));
  write_image(png_file, image);
}

void write_study_figure(const std::filesystem::path& png_file, const DemoResult& result) {
  const StudyResult& st = result.study;
  if (st.schemes.empty()) throw Error(ErrorCode::kInvalidArgument, "demo: no study to plot");
  auto bars = [&](const std::string& title, const std::string& y_label, const std::vector<std::string>& groups,
                  const std::function<Interval(const SchemeStudy&, size_t)>& value, double scale) {
    BarChart c;
    c.title = title;
    c.y_label = y_label;
    c.groups = groups;
    for (const auto& s : st.schemes) {
      BarSeries b;
      b.name = s.name;
      for (size_t g = 0; g < groups.size(); ++g) {
        const Interval i = value(s, g);
        b.values.push_back(scale * i.mean);
        b.low.push_back(scale * i.low);
        b.high.push_back(scale * i.high);
      }
      c.series.push_back(b);
    }
    return render_bar_chart(c);
  };
  const std::vector<std::string> refs{"vs analytic", "vs twin"};
  const Metric cos_m[] = {Metric::kCosAnalytic, Metric::kCosTwin};
  const Metric norm_m[] = {Metric::kNormDiffAnalytic, Metric::kNormDiffTwin};
  const cv::Mat a = bars(
      format("Mean cosine over %d valid points, 95%% interval over positions", valid_point_count(st)),
      "cosine similarity", refs, [&](const SchemeStudy& s, size_t g) { return over_points(st, s, cos_m[g]); }, 1.0);
  const cv::Mat b = bars(
      "Mean ||F|| - ||F_ref||, 95% interval over positions", "norm difference [1/m]", refs,
      [&](const SchemeStudy& s, size_t g) { return over_points(st, s, norm_m[g]); }, 1.0);
  std::vector<std::string> named;
  std::vector<size_t> named_index;
  for (size_t p = 0; p < st.points.size(); ++p) {
    if (st.points[p].group == "named") {
      named.push_back(st.points[p].label + (st.validity[p].valid ? "" : " (invalid)"));
      named_index.push_back(p);
    }
  }
  const cv::Mat c = bars(
      format("The paper's positions, cosine vs the twin (Fig. 3c), 95%% interval over %d seeds", st.seeds),
      "cosine similarity", named,
      [&](const SchemeStudy& s, size_t g) { return mean_interval(s.cos_twin[named_index[g]]); }, 1.0);
  const cv::Mat d = bars(
      format("TSDF over the box's band, 95%% interval over %d seeds", st.seeds), "[mm]",
      {"noise sensitivity", "|tsdf - twin|"},
      [&](const SchemeStudy& s, size_t g) { return mean_interval(g == 0 ? s.noise_sensitivity_m : s.mae_twin_m); },
      1e3);
  cv::Mat top, bottom, all;
  cv::hconcat(a, b, top);
  cv::hconcat(c, d, bottom);
  cv::vconcat(top, bottom, all);
  const int header = 50;
  cv::Mat image(all.rows + header, all.cols, CV_8UC3, cv::Scalar(255, 255, 255));
  all.copyTo(image(cv::Rect(0, header, all.cols, all.rows)));
  put_text(image,
           format("The study: %d seeds x %zu control points (%d pass the band-validity check), %lld voxels/edge, %s%s",
                  st.seeds, st.points.size(), valid_point_count(st), (long long)result.resolution,
                  result.noisy ? "D435 noise" : "no noise", result.paper_literal ? ", paper-literal" : ""),
           cv::Point(20, 32), 0.7, 2, cv::Scalar(0, 0, 0));
  write_image(png_file, image);
}

void write_study_csv(const std::filesystem::path& csv_file, const DemoResult& r) {
  const StudyResult& st = r.study;
  std::ofstream out(csv_file);
  if (!out) throw Error(ErrorCode::kIo, "cannot write " + csv_file.string());
  out << "scheme,measure,interval_over,mean,ci95_low,ci95_high,n\n";
  auto row = [&](const std::string& scheme, const std::string& measure, const char* over, const Interval& i) {
    out << scheme << ',' << measure << ',' << over << ',' << csv_num(i.mean) << ',' << csv_num(i.low) << ','
        << csv_num(i.high) << ',' << i.n << '\n';
  };
  for (const auto& s : st.schemes) {
    for (Metric m : {Metric::kCosAnalytic, Metric::kCosTwin, Metric::kNormDiffAnalytic, Metric::kNormDiffTwin,
                     Metric::kAbsNormDiffAnalytic, Metric::kAbsNormDiffTwin, Metric::kCosOwnNoiseFree}) {
      row(s.name, metric_name(m), "positions", over_points(st, s, m));
      row(s.name, metric_name(m), "seeds", over_seeds(st, s, m));
    }
    row(s.name, "noise_sensitivity_m", "seeds", mean_interval(s.noise_sensitivity_m));
    row(s.name, "mae_vs_analytic_m", "seeds", mean_interval(s.mae_analytic_m));
    row(s.name, "mae_vs_twin_m", "seeds", mean_interval(s.mae_twin_m));
    row(s.name, "mae_vs_minimum_m", "seeds", mean_interval(s.mae_minimum_m));
  }
  out.flush();
  if (!out) throw Error(ErrorCode::kIo, "cannot write " + csv_file.string());
}

void write_study_points_csv(const std::filesystem::path& csv_file, const DemoResult& r) {
  const StudyResult& st = r.study;
  std::ofstream out(csv_file);
  if (!out) throw Error(ErrorCode::kIo, "cannot write " + csv_file.string());
  out << "point,group,x_m,y_m,z_m,d_true_m,band_valid,volumes_failing,max_cells_at_mu,max_cells_unobserved,"
         "twin_cells_behind,scheme,"
         "seed,status,d_m,cos_vs_analytic,norm_diff_vs_analytic_per_m,cos_vs_twin,norm_diff_vs_twin_per_m,"
         "cos_vs_own_noise_free\n";
  for (size_t p = 0; p < st.points.size(); ++p) {
    const StudyPoint& sp = st.points[p];
    const PointValidity& v = st.validity[p];
    for (const auto& s : st.schemes) {
      for (size_t k = 0; k < size_t(st.seeds); ++k) {
        ForceResult fr;
        fr.status = s.status[p][k];
        out << '"' << sp.label << "\"," << sp.group << ',' << csv_num(sp.p_W.x()) << ',' << csv_num(sp.p_W.y()) << ','
            << csv_num(sp.p_W.z()) << ',' << csv_num(sp.true_distance_m) << ',' << (v.valid ? 1 : 0) << ','
            << v.volumes_failing << ',' << v.max_cells_at_mu << ',' << v.max_cells_unobserved << ','
            << v.twin_cells_behind << ',' << s.name << ',' << st.seed_values[k] << ',' << status_text(fr) << ','
            << csv_num(s.distance_m[p][k]) << ',' << csv_num(s.cos_analytic[p][k]) << ','
            << csv_num(s.norm_diff_analytic[p][k]) << ',' << csv_num(s.cos_twin[p][k]) << ','
            << csv_num(s.norm_diff_twin[p][k]) << ',' << csv_num(s.cos_own_noise_free[p][k]) << '\n';
      }
    }
  }
  out.flush();
  if (!out) throw Error(ErrorCode::kIo, "cannot write " + csv_file.string());
}

void write_results_csv(const std::filesystem::path& csv_file, const DemoResult& r) {
  if (csv_file.has_parent_path()) std::filesystem::create_directories(csv_file.parent_path());
  std::ofstream out(csv_file);
  if (!out) throw Error(ErrorCode::kIo, "cannot write " + csv_file.string());
  out << "scheme,merge,exp_n,input,position,x_m,y_m,z_m,d_true_m,d_m,distance_error_m,status,observed_fraction,"
         "fx_per_m,fy_per_m,fz_per_m,force_norm_per_m,cos_vs_analytic,norm_diff_vs_analytic_per_m,cos_vs_twin,"
         "norm_diff_vs_twin_per_m,noise_free_status,noise_free_cos_vs_analytic,mae_band_m,mae_near_m,"
         "observed_band_fraction,noise_sensitivity_m,fuse_s,seeds,band_valid,cos_vs_analytic_mean,"
         "cos_vs_analytic_ci95_low,cos_vs_analytic_ci95_high,norm_diff_vs_analytic_mean_per_m,"
         "norm_diff_vs_analytic_ci95_low_per_m,norm_diff_vs_analytic_ci95_high_per_m,cos_vs_twin_mean,"
         "cos_vs_twin_ci95_low,cos_vs_twin_ci95_high,norm_diff_vs_twin_mean_per_m,norm_diff_vs_twin_ci95_low_per_m,"
         "norm_diff_vs_twin_ci95_high_per_m\n";
  const StudyResult& st = r.study;
  // The study's columns: at a named position, the mean over the seeds and its 95 % interval; in
  // the "grid" rows, the mean over the valid points and its interval over positions.
  auto intervals = [](const Interval& a, const Interval& b, const Interval& c, const Interval& d) {
    std::string text;
    for (const Interval* i : {&a, &b, &c, &d}) {
      text += ',' + csv_num(i->mean) + ',' + csv_num(i->low) + ',' + csv_num(i->high);
    }
    return text;
  };
  const std::string no_study = ",,,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan,nan";
  auto study_columns = [&](const std::string& scheme, size_t p) {
    const SchemeStudy* s = find_study_scheme(st, scheme);
    if (!s || p >= st.points.size()) return no_study;
    return ',' + std::to_string(st.seeds) + ',' + (st.validity[p].valid ? "1" : "0") +
           intervals(mean_interval(s->cos_analytic[p]), mean_interval(s->norm_diff_analytic[p]),
                     mean_interval(s->cos_twin[p]), mean_interval(s->norm_diff_twin[p]));
  };
  for (size_t p = 0; p < r.points.size(); ++p) {
    const auto& cp = r.points[p];
    const Eigen::Vector3d& F = r.analytic_force_W[p];
    out << "analytic,,,"
        << "exact," << cp.number << ',' << csv_num(cp.p_W.x()) << ',' << csv_num(cp.p_W.y()) << ','
        << csv_num(cp.p_W.z()) << ',' << csv_num(r.true_distance_m[p]) << ',' << csv_num(r.true_distance_m[p])
        << ",0,ok,1," << csv_num(F.x()) << ',' << csv_num(F.y()) << ',' << csv_num(F.z()) << ',' << csv_num(F.norm())
        << ",1,0,nan,nan,,nan,0,0,1,0,0" << no_study << "\n";
  }
  for (const auto& s : r.schemes) {
    for (size_t p = 0; p < s.points.size(); ++p) {
      const auto& cp = r.points[p];
      const PointOutcome& o = s.points[p];
      const ForceResult& f = o.force;
      const bool has_clean = p < s.noise_free_forces.size();
      out << s.spec.name << ',' << to_string(s.spec.merge) << ','
          << (s.spec.merge == MergeScheme::kExp ? csv_num(s.spec.exp_n) : "") << ','
          << (s.spec.noise_free || !r.noisy ? "noise-free" : "d435") << ',' << cp.number << ',' << csv_num(cp.p_W.x())
          << ',' << csv_num(cp.p_W.y()) << ',' << csv_num(cp.p_W.z()) << ',' << csv_num(r.true_distance_m[p]) << ','
          << csv_num(f.distance_m) << ',' << csv_num(o.distance_error_m) << ',' << status_text(f) << ','
          << csv_num(f.observed_fraction) << ',' << csv_num(f.force_W.x()) << ',' << csv_num(f.force_W.y()) << ','
          << csv_num(f.force_W.z()) << ',' << csv_num(f.force_W.norm()) << ',' << csv_num(o.vs_analytic.cosine) << ','
          << csv_num(o.vs_analytic.norm_diff) << ',' << csv_num(o.vs_twin.cosine) << ',' << csv_num(o.vs_twin.norm_diff)
          << ',' << (has_clean ? status_text(s.noise_free_forces[p]) : "") << ','
          << (has_clean ? csv_num(s.noise_free_vs_analytic[p].cosine) : "nan") << ',' << csv_num(s.mae_band_m) << ','
          << csv_num(s.mae_near_m) << ',' << csv_num(s.observed_band_fraction) << ',' << csv_num(s.noise_sensitivity_m)
          << ',' << csv_num(s.fuse_s) << study_columns(s.spec.name, p) << '\n';
    }
  }
  for (const auto& s : st.schemes) {  // the grid: every valid point of the study
    const SchemeOutcome* full = nullptr;
    for (const auto& o : r.schemes) {
      if (o.spec.name == s.name) full = &o;
    }
    if (!full) continue;
    out << s.name << ',' << to_string(full->spec.merge) << ','
        << (full->spec.merge == MergeScheme::kExp ? csv_num(full->spec.exp_n) : "") << ','
        << (r.noisy ? "d435" : "noise-free") << ",grid,nan,nan,nan,nan,nan,nan,,nan,nan,nan,nan,nan,nan,nan,nan,nan,,"
        << "nan," << csv_num(full->mae_band_m) << ',' << csv_num(full->mae_near_m) << ','
        << csv_num(full->observed_band_fraction) << ',' << csv_num(full->noise_sensitivity_m) << ','
        << csv_num(full->fuse_s) << ',' << st.seeds << ',' << valid_point_count(st)
        << intervals(over_points(st, s, Metric::kCosAnalytic), over_points(st, s, Metric::kNormDiffAnalytic),
                     over_points(st, s, Metric::kCosTwin), over_points(st, s, Metric::kNormDiffTwin))
        << '\n';
  }
  out.flush();
  if (!out) throw Error(ErrorCode::kIo, "cannot write " + csv_file.string());
}

void write_report_md(const std::filesystem::path& md_file, const DemoResult& r, const DemoOptions& options) {
  std::string md;
  auto line = [&](const std::string& text = "") { md += text + "\n"; };
  const ForceParams& fp = r.force;
  line("# forcefield demo: the merging-scheme experiment of Bien et al. 2024 (IV-A) in simulation");
  line();
  const StudyResult& st = r.study;
  line(
      format("Run: `forcefield demo%s%s%s` — %lld³ voxels (%s storage), %d frames, %s, %d noise seeds. Device: %s. "
             "Wall time %.1f s (rendering and writing the datasets %.1f s, the study %.1f s).",
             options.quick ? " --quick" : "", options.storage == VoxelStorage::kCompact16 ? " --storage compact16" : "",
             r.paper_literal ? " --paper-literal" : "", (long long)r.resolution, to_string(options.storage), r.frames,
             r.noisy ? "D435 noise" : "noise-free depth", st.seeds, r.device.c_str(), r.wall_s, r.render_s, st.wall_s));
  line();
  if (r.paper_literal) {
    line(
        "**Paper-literal run** (`--paper-literal`, docs/paper_literal.md): eq. 5 as printed (w = exp(−n·f/μ), up to eⁿ "
        "inside), eq. 3's w₀ = 1 for the first observation, d of the current voxel, hard Ψ, truncated cells "
        "unobserved and filled by the nearest-source wavefront, eq. 6's sign for d ≤ 0, eq. 16 over all control "
        "points.");
    line();
  }
  if (options.forget_rate > 0) {
    line(
        format("**Forgetting on** (`--forget-rate %g --forget-threshold-mu %g --forget-came %s`, docs/merging.md): "
               "every volume of this run forgets; the paper's experiment does not.",
               options.forget_rate, options.forget_threshold_mu, to_string(options.forget_came)));
    line();
  }
  line("## Settings");
  line();
  const Eigen::Vector3d corner_W = volume_min_corner_W(r.resolution);
  line(
      format("* Volume: %lld³ voxels of %.4f mm over a %.1f m cube, min corner (%.9g, %.9g, %.9g) m (half a voxel "
             "off -0.6 in x and y, so that x = 0 and y = 0 run through voxel centres), μ = %.2f m "
             "(the paper's 512 voxels, 1.2 m, μ = 0.15 m).",
             (long long)r.resolution, 1e3 * r.voxel_size_m, kVolumeSize_m, corner_W.x(), corner_W.y(), corner_W.z(),
             kTruncation_m));
  line(std::string("* Merge schemes (docs/merging.md): average, minimum, exp with n = 1 … 5, ") +
       (r.volume.exp_weight == ExpWeightReading::kAsPrinted
            ? "eq. 5 as printed, w = exp(n·|1 − f/μ|)/exp(n) = exp(−n·f/μ)"
            : "eq. 5 read as w = exp(−n·|f|/μ)") +
       (r.volume.first_weight_one ? ", eq. 3's w₀ = 1 for a voxel's first observation" : "") + "; no weight cap.");
  line(
      "* Twin (the paper's Gazebo digital twin): the same pipeline, average merging, on the noise-free rendering of "
      "the same trajectory.");
  line(
      format("* Force query (docs/forces.md), on the device (ForceQuery, backend kDevice: shaders/force.comp): n = %d, "
             "step s = %d (the paper's), σ = %.3g samples, v = %.2f, Ψ %s with F_max = %.0f 1/m, d %s, missing cells "
             "by %s%s, d ≤ 0 %s.",
             fp.n, fp.step, fp.sigma_samples, fp.min_observed_fraction,
             fp.clamp == ForceClamp::kHard ? "= min(1/d, F_max) (hard)" : "= F_max·tanh((1/d)/F_max)", fp.f_max,
             fp.distance == DistanceSampling::kNearest ? "of the voxel holding the point" : "trilinear",
             fp.fill == FillRule::kPlaneFit        ? "the plane fit"
             : fp.fill == FillRule::kNearestSource ? "the nearest-source wavefront (the paper's)"
                                                   : "the first-arrival wavefront",
             fp.truncated_as_unobserved ? ", cells at ±μ counted unobserved" : "",
             fp.inside == InsideForce::kAsPrinted ? "as eq. 6 prints it (−Ψ(1/|d|) along ∇C)" : "pushes out at F_max"));
  line("* Scene: " + r.scene_source + ".");
  for (const auto& s : r.scene_lines) line("  * " + s);
  line(
      format("* Noise sensitivity: each noisy scheme is also fused from the noise-free frames in a %.2f m box around "
             "(%.2f, %.2f, %.2f) m on the same voxel grid; the mean |difference| over band voxels observed in both.",
             2 * kDetailBoxHalfEdge_m, kDetailBoxCenter_W.x(), kDetailBoxCenter_W.y(), kDetailBoxCenter_W.z()));
  line(format("* Band: voxels with |sdf_true| < μ; \"near the cylinder\": band voxels within %.0f cm of the cylinder.",
              1e2 * kNearObjectDistance_m));
  line();
  line("## Control points (in the spirit of Fig. 3b)");
  line();
  line(
      "| # | where | position (x, y, z) [m] | true distance [cm] | true direction ∇sdf | analytic ‖F‖ [1/m] | frames "
      "seeing it within μ |");
  line("|---|---|---|---|---|---|---|");
  for (size_t p = 0; p < r.points.size(); ++p) {
    const auto& cp = r.points[p];
    line(format("| %d | %s | %s | %.2f | %s | %.2f | %d of %d (observed in %d) |", cp.number, cp.description.c_str(),
                vec(cp.p_W, 4).c_str(), 1e2 * r.true_distance_m[p], vec(r.true_gradient_W[p], 3).c_str(),
                r.analytic_force_W[p].norm(), r.frames_within_mu[p], r.frames, r.frames_observing[p]));
  }
  line();
  const double half_reach_m = 0.5 * (fp.n - 1) * fp.step * r.voxel_size_m;
  {
    std::string verdicts;
    for (size_t p = 0; p < r.points.size() && p < st.validity.size(); ++p) {
      const PointValidity& v = st.validity[p];
      verdicts += format("%s%d %s", verdicts.empty() ? "" : "; ", r.points[p].number,
                         v.valid ? "passes"
                                 : format("fails (in %d of %d volumes; up to %d of the %d cells at μ, %d unobserved, "
                                          "%d behind a surface in the twin)",
                                          v.volumes_failing, v.volumes_checked, v.max_cells_at_mu, fp.n * fp.n * fp.n,
                                          v.max_cells_unobserved, v.twin_cells_behind)
                                       .c_str());
    }
    line(format(
        "The neighbourhood reaches ±%.1f mm (%d cells, %d voxels apart). Geometry alone puts every cell of a point at "
        "1.5 … 5 cm on the free side of the surface, but whether a cell holds a distance below μ depends on the "
        "rays: a cell that no frame sees within μ of a surface stores μ, and a direction computed there comes from the "
        "truncation edge, not from the surface. The band-validity check (every cell observed and |tsdf| < μ in every "
        "volume of the study, and > 0 in the noise-free twin) says: %s. \"Frames seeing it within μ\": frames whose "
        "ray through the point meets a "
        "surface less than μ behind it (noise-free); the other observing frames see free space beyond μ and store μ "
        "there. Position history: position 3 was first 2 cm above the centre of the top face; after the first run "
        "(no frame saw it within μ, every scheme read d = μ) it was moved to its place here. Nothing else was moved.",
        1e3 * half_reach_m, fp.n, fp.step, verdicts.c_str()));
  }
  line();

  line("## TSDF accuracy per scheme");
  line();
  line(
      "| scheme | MAE in the band [mm] | MAE in the shell [mm] | MAE near the cylinder [mm] | mean \\|tsdf − twin\\| "
      "[mm] | "
      "mean \\|tsdf − minimum\\| [mm] | band voxels observed [%] | noise sensitivity [mm] |");
  line("|---|---|---|---|---|---|---|---|");
  for (const auto& s : r.schemes) {
    line(format("| %s | %s | %s | %s | %s | %s | %.1f | %s |", s.spec.name.c_str(), num(1e3 * s.mae_band_m, 2).c_str(),
                num(1e3 * s.mae_shell_m, 2).c_str(), num(1e3 * s.mae_near_m, 2).c_str(),
                s.spec.noise_free ? "" : num(1e3 * s.mae_vs_twin_m, 2).c_str(),
                num(1e3 * s.mae_vs_minimum_m, 2).c_str(), 1e2 * s.observed_band_fraction,
                num(1e3 * s.noise_sensitivity_m, 3).c_str()));
  }
  line();
  line(format(
      "MAE: mean |tsdf − sdf_true| over observed voxels of the band |sdf_true| < μ; the shell is |sdf_true| < %.0f cm, "
      "\"near the cylinder\" within %.0f cm of it. The projective TSDF stores the distance along the camera ray, "
      "which exceeds the Euclidean distance off the surface normal (and is cut at μ), so no scheme reaches 0 far "
      "from the surface. The differences to the twin and to minimum merging are over band voxels observed in both. "
      "Noise sensitivity: the same scheme fused from the noise-free frames in the box around the cylinder, mean "
      "|difference| over its band voxels observed in both.",
      1e2 * kSurfaceShell_m, 1e2 * kNearObjectDistance_m));
  line();
  line("## Time");
  line();
  line(
      format("Wall time %.1f s in all: rendering and writing the datasets %.1f s, the analytic distance of every voxel "
             "%.1f s, then per volume:",
             r.wall_s, r.render_s, r.band_s));
  line();
  line("| volume | fusion of all frames [s] | per frame [ms] | whole volume [s] |");
  line("|---|---|---|---|");
  for (const auto& s : r.schemes) {
    line(format("| %s | %.1f | %.0f | %.1f |", s.spec.name.c_str(), s.fuse_s, 1e3 * s.fuse_s / std::max(1, r.frames),
                s.total_s));
  }
  line();
  line(
      "\"Whole volume\": allocation, fusion, force query, readback, the measures above, the CPU cross-check, writing "
      "(if asked) and the noise-free box.");
  line();

  line("## Forces per control point");
  line();
  line(
      "F is Ψ(1/d) along ∇C (1/m). Cosine: cos ∠(F, F_ref), n/a when a force is zero. Δ‖F‖ = ‖F‖ − ‖F_ref‖: "
      "negative means the obstacle seems farther than it is. Status: ok, inside (d ≤ 0: F_max along ∇C), "
      "flat (zero gradient: no force), unobserved (too few observed cells: no force), filled (missing cells "
      "completed).");
  line();
  for (size_t p = 0; p < r.points.size(); ++p) {
    const auto& cp = r.points[p];
    line(format("### Position %d: %s, %s m", cp.number, cp.description.c_str(), vec(cp.p_W, 4).c_str()));
    line();
    line(
        "| scheme | status | d [cm] | d − d_true [mm] | F direction | ‖F‖ [1/m] | cos vs analytic | Δ‖F‖ vs analytic | "
        "cos vs twin | Δ‖F‖ vs twin |");
    line("|---|---|---|---|---|---|---|---|---|---|");
    line(format("| analytic | exact | %.2f | 0 | %s | %.2f | 1 | 0 | | |", 1e2 * r.true_distance_m[p],
                vec(r.true_gradient_W[p], 3).c_str(), r.analytic_force_W[p].norm()));
    for (const auto& s : r.schemes) {
      const PointOutcome& o = s.points[p];
      const Eigen::Vector3d dir = o.force.force_W.norm() > 0 ? Eigen::Vector3d(o.force.force_W.normalized())
                                                             : Eigen::Vector3d(kNaN, kNaN, kNaN);
      line(format("| %s | %s | %.2f | %.1f | %s | %.2f | %s | %s | %s | %s |", s.spec.name.c_str(),
                  status_text(o.force).c_str(), 1e2 * o.force.distance_m, 1e3 * o.distance_error_m,
                  o.force.force_W.norm() > 0 ? vec(dir, 3).c_str() : "none", o.force.force_W.norm(),
                  num(o.vs_analytic.cosine, 4).c_str(), num(o.vs_analytic.norm_diff, 2).c_str(),
                  s.spec.noise_free ? "" : num(o.vs_twin.cosine, 4).c_str(),
                  s.spec.noise_free ? "" : num(o.vs_twin.norm_diff, 2).c_str()));
    }
    line();
  }

  line("## Means over the positions");
  line();
  line("Over the positions where the reference has a force (a scheme without a force there scores cosine 0).");
  line();
  line(
      "| scheme | mean cos vs analytic | mean \\|Δ‖F‖\\| vs analytic [1/m] | mean cos vs twin | mean \\|Δ‖F‖\\| vs "
      "twin [1/m] | "
      "mean cos vs itself without noise |");
  line("|---|---|---|---|---|---|");
  for (const auto& s : r.schemes) {
    const Means t = means(r, s, Reference::kTwin), a = means(r, s, Reference::kAnalytic),
                o = means(r, s, Reference::kOwnNoiseFree);
    line(format("| %s | %s | %s | %s | %s | %s |", s.spec.name.c_str(), num(a.cosine, 4).c_str(),
                num(a.abs_norm_diff, 2).c_str(), s.spec.noise_free ? "" : num(t.cosine, 4).c_str(),
                s.spec.noise_free ? "" : num(t.abs_norm_diff, 2).c_str(), num(o.cosine, 4).c_str()));
  }
  line();
  if (r.noisy) {
    line("## The same schemes on noise-free depth (box around the cylinder)");
    line();
    line("Status and cosine against the analytic force, per position: what each scheme gives without noise.");
    line();
    std::string head = "| scheme |", rule = "|---|";
    for (const auto& cp : r.points) {
      head += " " + cp.label + " |";
      rule += "---|";
    }
    line(head);
    line(rule);
    for (const auto& s : r.schemes) {
      if (s.noise_free_forces.empty()) continue;
      std::string row = "| " + s.spec.name + " |";
      for (size_t p = 0; p < s.noise_free_forces.size(); ++p) {
        const ForceResult& f = s.noise_free_forces[p];
        row += " " + status_text(f) + ", " + num(s.noise_free_vs_analytic[p].cosine, 4) + " |";
      }
      line(row);
    }
    line();
  }
  line("## GPU against the CPU reference");
  line();
  line(
      format("CpuForceQuery (the literal eq. 6–15 reference, double precision) on each read-back volume at the same %d "
             "points (all volumes): "
             "max ‖F_gpu − F_cpu‖ = %.3g 1/m, max |d_gpu − d_cpu| = %.3g mm, %d status mismatches.",
             r.cpu_check_points, r.cpu_check_max_force_diff, 1e3 * r.cpu_check_max_distance_diff_m,
             r.cpu_check_status_mismatches));
  line();
  line(format("## The study: %d seeds × %zu control points", st.seeds, st.points.size()));
  line();
  {
    int by_group_valid[4] = {0, 0, 0, 0}, by_group[4] = {0, 0, 0, 0};
    const char* groups[4] = {"named", "side", "top", "rim"};
    for (size_t p = 0; p < st.points.size(); ++p) {
      for (int g = 0; g < 4; ++g) {
        if (st.points[p].group != groups[g]) continue;
        ++by_group[g];
        by_group_valid[g] += st.validity[p].valid;
      }
    }
    line(format(
        "Every noisy scheme is fused %d times, with the D435 noise seeded %llu … %llu (seed %llu is the run above), "
        "in the %lld³-voxel detail box (the full volume's voxel grid, so the same voxels and forces), and queried at "
        "the paper's four positions and a grid around the cylinder at 1.5, 3 and 5 cm: its side (12 azimuths, z = 6 "
        "and 8 cm), its top (the axis and 6 azimuths at r = 1.25 cm) and its rim (12 azimuths, 45° up and out, 1.5 and "
        "3 cm). A point counts only if it passes the band-validity check in every volume of the study (%d per point: "
        "every cell observed and |tsdf| < μ; in the noise-free twin also tsdf > 0, so that no cell lies in an "
        "occlusion shadow, the region behind the seen surface that a projective TSDF stores as inside). "
        "Valid: named %d of %d, side %d of %d, top %d of %d, rim %d of %d (the camera arc sees the −y side only: above "
        "the top face and on the far side's upper part the rays through a point's cells meet no surface within μ, "
        "so the cells hold μ; lower on the far side they lie in the cylinder's occlusion shadow).",
        st.seeds, st.seed_values.empty() ? 0ull : (unsigned long long)st.seed_values.front(),
        st.seed_values.empty() ? 0ull : (unsigned long long)st.seed_values.back(),
        st.seed_values.empty() ? 0ull : (unsigned long long)st.seed_values.front(), (long long)st.box_dims[0],
        st.validity.empty() ? 0 : st.validity[0].volumes_checked, by_group_valid[0], by_group[0], by_group_valid[1],
        by_group[1], by_group_valid[2], by_group[2], by_group_valid[3], by_group[3]));
    line();
    line(
        "Intervals are 95 % Student-t intervals. [over positions]: each valid point's value averaged over the seeds, "
        "then the interval over the points (what \"on average over positions\" generalises over). {over seeds}: "
        "each seed's mean over the valid points, the interval over the seeds (the noise alone). A missing force "
        "scores cosine 0.");
    line();
    line(
        "| scheme | cos vs analytic [positions] {seeds} | Δ‖F‖ vs analytic [1/m] | cos vs twin | Δ‖F‖ vs twin "
        "[1/m] | cos vs itself without noise | TSDF noise sensitivity [mm] {seeds} | MAE vs analytic [mm] {seeds} | "
        "mean \\|tsdf − twin\\| [mm] {seeds} |");
    line("|---|---|---|---|---|---|---|---|---|");
    auto pi = [](const Interval& i, int d, double scale = 1.0) {
      if (i.n < 2) return num(scale * i.mean, d);
      return num(scale * i.mean, d) + " [" + num(scale * i.low, d) + ", " + num(scale * i.high, d) + "]";
    };
    auto si = [](const Interval& i, int d, double scale = 1.0) {
      if (i.n < 2) return std::string("{n/a}");
      return "{" + num(scale * i.low, d) + ", " + num(scale * i.high, d) + "}";
    };
    for (const auto& s : st.schemes) {
      line("| " + s.name + " | " + pi(over_points(st, s, Metric::kCosAnalytic), 4) + " " +
           si(over_seeds(st, s, Metric::kCosAnalytic), 4) + " | " +
           pi(over_points(st, s, Metric::kNormDiffAnalytic), 2) + " | " + pi(over_points(st, s, Metric::kCosTwin), 4) +
           " " + si(over_seeds(st, s, Metric::kCosTwin), 4) + " | " + pi(over_points(st, s, Metric::kNormDiffTwin), 2) +
           " | " + pi(over_points(st, s, Metric::kCosOwnNoiseFree), 4) + " | " +
           pi(mean_interval(s.noise_sensitivity_m), 3, 1e3) + " | " + pi(mean_interval(s.mae_analytic_m), 2, 1e3) +
           " | " + pi(mean_interval(s.mae_twin_m), 3, 1e3) + " |");
    }
    line();
    line("The paper's positions over the seeds (mean cosine [95 % interval over seeds]; inside: seeds with d ≤ 0):");
    line();
    std::string head = "| scheme |", rule = "|---|";
    for (size_t p = 0; p < st.points.size(); ++p) {
      if (st.points[p].group != "named") continue;
      head += " " + st.points[p].label + (st.validity[p].valid ? "" : " (fails validity)") + " vs analytic | vs twin |";
      rule += "---|---|";
    }
    line(head);
    line(rule);
    for (const auto& s : st.schemes) {
      std::string row = "| " + s.name + " |";
      for (size_t p = 0; p < st.points.size(); ++p) {
        if (st.points[p].group != "named") continue;
        int inside = 0;
        for (uint32_t status : s.status[p]) inside += (status & force_status::kInsideObject) != 0;
        row += " " + pi(mean_interval(s.cos_analytic[p]), 3) + " | " + pi(mean_interval(s.cos_twin[p]), 3) +
               (inside ? format(", inside %d/%d", inside, st.seeds) : "") + " |";
      }
      line(row);
    }
    line();
    std::string failing;
    for (size_t p = 0; p < st.points.size(); ++p) {
      const PointValidity& v = st.validity[p];
      if (v.valid) continue;
      failing += format("%s%s (%d/%d volumes, ≤ %d at μ, ≤ %d unobserved, %d behind in the twin)",
                        failing.empty() ? "" : "; ", st.points[p].label.c_str(), v.volumes_failing, v.volumes_checked,
                        v.max_cells_at_mu, v.max_cells_unobserved, v.twin_cells_behind);
    }
    line("Points that fail the band-validity check (left out of every statistic): " +
         (failing.empty() ? std::string("none") : failing) + ".");
    line();
  }
  line("## Findings");
  line();
  line(
      "Generated from the study by the rules of docs/validation.md (\"Findings\"). A ranking claim is *reproduced* "
      "when the paired 95 % interval of the difference to every rival excludes 0 in its favour, *not reproduced* when "
      "a rival's excludes 0 against it, and *not decidable here* otherwise. Claims that compare forces are judged "
      "against each reference on its own: the analytic scene (the truth) and the twin (the paper's reference, "
      "average merging on noise-free depth).");
  line();
  const std::vector<Finding> findings = compare_with_paper(r);
  line("### Claims this experiment decides");
  line();
  for (const Finding& f : findings) {
    if (f.implied) continue;
    line("* **" + f.claim + "**" + (f.reference.empty() ? "" : " (against the " + f.reference + ")") + ": **" +
         f.verdict + "**. " + f.evidence);
  }
  line();
  line("### Findings the method implies in advance");
  line();
  line(
      "These follow from how a projective TSDF and the merge rules work, before any data; they are measured and "
      "listed, but agreeing with them is no evidence for the paper's method.");
  line();
  for (const Finding& f : findings) {
    if (!f.implied) continue;
    line("* **" + f.claim + "**" + (f.reference.empty() ? "" : " (against the " + f.reference + ")") + ": " +
         f.verdict + ". " + f.evidence);
  }
  line();
  line(
      "Note: the twin uses average merging, so comparisons against it favour schemes that behave like average "
      "merging without noise; the analytic columns have no such bias.");
  line();
  line("## Figures");
  line();
  line("![Fig. 2: TSDF slices](fig_slices.png)");
  line();
  line("![Fig. 3: forces](fig_forces.png)");
  line();
  line("![The study: means with 95 % intervals](fig_study.png)");
  line();
  line("## What differs from the paper's experiment");
  line();
  line(
      "* Simulation, not a robot: depth is ray-cast from an analytic scene and degraded by a D435 model (the depth "
      "stream's fx = 385 px, axial noise σ_z = z²·subpixel/(f·B), 1 mm steps, the left invalid band, occlusion "
      "shadows, dropped pixels at shadow edges and flying pixels at depth edges); poses are exact. A real D435 also "
      "has multipath, speckle of the projector, temporal correlation and pose errors from the arm's kinematics and "
      "hand-eye calibration, none of which is modelled.");
  line(
      "* The trajectory is an orbit arc (150°, 0.45 m out, 0.30 m up), not the arm's path; the control point is a "
      "fixed point, not the gripper's tip moved by the robot, and the positions' coordinates are ours.");
  line("* The twin is our own pipeline on noise-free depth with average merging, not Gazebo + KinectFusion.");
  line(
      "* Forces use this project's defaults where the paper is silent (σ = n/6, v = 0.5, tanh clamp, trilinear d, "
      "plane-fit completion; docs/forces.md).");
  line();
  line("## Files");
  line();
  line(
      "* `results.csv`: one row per (scheme, position) plus the analytic rows, with the study's mean and 95 % interval "
      "over the seeds at each position, and one \"grid\" row per scheme with the mean over the valid points and its "
      "interval over positions; distances in metres, forces in 1/m.");
  line("* `study.csv`: every measure of the study per scheme with its interval over positions and over seeds.");
  line("* `study_points.csv`: every (point, scheme, seed) of the study, with the point's band validity.");
  line(
      "* `fig_slices.png`, `fig_forces.png` (seed 1), `fig_study.png` (the study, error bars: 95 % intervals), this "
      "report.");
  if (options.write_datasets) {
    line(
        "* `dataset/` (noisy) and `dataset_twin/` (noise-free): the rendered frames in the layout `forcefield fuse` "
        "reads.");
  }
  if (options.write_volumes) {
    line("* `volumes/<scheme>/`: each volume as `forcefield fuse` writes it (tsdf.npy, weight.npy, volume.json).");
  } else {
    line(
        "* Volumes: not written (`--volumes` writes each to `volumes/<scheme>/`, " +
        format("%.0f MiB", 8.0 * double(r.resolution) * double(r.resolution) * double(r.resolution) / double(1 << 20)) +
        " each at this resolution); `forcefield fuse` on `dataset/` rebuilds any of them.");
  }
  if (md_file.has_parent_path()) std::filesystem::create_directories(md_file.parent_path());
  std::ofstream out(md_file);
  out << md;
  out.flush();
  if (!out) throw Error(ErrorCode::kIo, "cannot write " + md_file.string());
}

void write_outputs(DemoResult& result, const DemoOptions& options) {
  progress_message(options.show_progress, "demo: writing figures and the report");
  const double t0 = now_s();
  using Writer = void (*)(const std::filesystem::path&, const DemoResult&);
  auto write = [&](const char* name, Writer writer) {
    const auto file = options.out_dir / name;
    writer(file, result);
    result.files.push_back(file);
  };
  write("fig_slices.png", write_slice_figure);
  write("fig_forces.png", write_force_figure);
  write("results.csv", write_results_csv);
  if (!result.study.schemes.empty()) {
    write("fig_study.png", write_study_figure);
    write("study.csv", write_study_csv);
    write("study_points.csv", write_study_points_csv);
  }
  result.wall_s += now_s() - t0;
  const auto report = options.out_dir / "report.md";
  result.files.push_back(report);
  write_report_md(report, result, options);
}

}  // namespace forcefield::demo
