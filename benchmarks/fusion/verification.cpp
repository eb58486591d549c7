#include "verification.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numeric>
#include <random>
#include <string>

namespace bench_fusion {

Agreement compare_volumes(const ff::VolumeData& test, const ff::VolumeData& ref, double weight_rel_tolerance) {
  Agreement a;
  a.voxels = static_cast<int64_t>(ref.weight.size());
  for (size_t v = 0; v < ref.weight.size(); ++v) {
    const bool t_obs = test.weight[v] > 0, r_obs = ref.weight[v] > 0;
    const double diff = std::abs(double(test.tsdf_m[v]) - double(ref.tsdf_m[v]));
    const double wdiff = std::abs(double(test.weight[v]) - double(ref.weight[v]));
    const bool ok = t_obs == r_obs && diff <= kAgreeToleranceM &&
                    wdiff <= weight_rel_tolerance * std::max(1.0, double(ref.weight[v]));
    a.agree += ok;
    if (t_obs || r_obs) {
      ++a.observed_either;
      a.agree_observed += ok;
    }
    if (t_obs && r_obs) a.max_abs_diff_m = std::max(a.max_abs_diff_m, diff);
  }
  return a;
}

int64_t count_changed(const std::vector<float>& before, const std::vector<float>& after) {
  int64_t n = 0;
  for (size_t v = 0; v < after.size(); ++v) n += before[v] != after[v];
  return n;
}

json analytic_check(const ff::VolumeData& data, const ff::VolumeConfig& c, const ff::Scene& scene, bool& passed) {
  const int64_t voxels = c.voxel_count();
  int64_t observed = 0;
  for (float w : data.weight) observed += w > 0;
  std::mt19937_64 rng(12345);
  std::uniform_int_distribution<int64_t> pick(0, voxels - 1);
  const bool all = observed <= kAnalyticSamples;
  const double s = c.voxel_size_m, mu = c.truncation_distance_m;
  int64_t sampled = 0, band = 0, band_sign_ok = 0;
  std::vector<double> near_abs_err_m;
  auto visit = [&](int64_t v) {
    const int64_t k = v % c.dims[2], j = (v / c.dims[2]) % c.dims[1], i = v / (c.dims[1] * c.dims[2]);
    const double d = scene.signed_distance(c.voxel_center_m(i, j, k));
    const double t = data.tsdf_m[static_cast<size_t>(v)];
    ++sampled;
    if (std::abs(d) >= s && std::abs(d) <= 0.5 * mu) {
      ++band;
      band_sign_ok += (d > 0) == (t > 0);
    }
    if (std::abs(d) <= 0.5 * s) near_abs_err_m.push_back(std::abs(t - d));
  };
  if (all) {
    for (int64_t v = 0; v < voxels; ++v) {
      if (data.weight[static_cast<size_t>(v)] > 0) visit(v);
    }
  } else {
    for (int64_t tries = 0; sampled < kAnalyticSamples && tries < 100 * kAnalyticSamples; ++tries) {
      const int64_t v = pick(rng);
      if (data.weight[static_cast<size_t>(v)] > 0) visit(v);
    }
  }
  std::sort(near_abs_err_m.begin(), near_abs_err_m.end());
  const size_t near = near_abs_err_m.size();
  json j;
  j["method"] = "observed voxels (all, or a uniform sample) vs the scene's exact signed distance d";
  j["observed_fraction"] = to_d(observed) / to_d(voxels);
  j["sampled_voxels"] = sampled;
  j["band_voxels"] = band;
  j["band_definition"] = "1 voxel <= |d| <= mu/2";
  j["band_sign_agreement"] = band ? to_d(band_sign_ok) / to_d(band) : 0.0;
  j["near_surface_voxels"] = near;
  j["near_surface_definition"] = "|d| <= voxel/2";
  // Informational: the projective distance of a voxel on a surface seen at a grazing angle (the
  // far table) is off by the depth change across the pixel it lands in, plus the noise.
  j["near_surface_mean_abs_error_m"] =
      near ? std::accumulate(near_abs_err_m.begin(), near_abs_err_m.end(), 0.0) / to_d(near) : 0.0;
  j["near_surface_median_abs_error_m"] = near ? near_abs_err_m[near / 2] : 0.0;
  j["criteria"] = "observed > 0 and band sign agreement >= 90 %";
  passed = observed > 0 && band > 0 && to_d(band_sign_ok) >= kMinSignAgreement * to_d(band);
  j["passed"] = passed;
  return j;
}

std::vector<Eigen::Vector3d> zero_crossings(const ff::VolumeData& data, const ff::VolumeConfig& c) {
  const double mu = c.truncation_distance_m;
  const int64_t nx = c.dims[0], ny = c.dims[1], nz = c.dims[2];
  auto at = [&](int64_t i, int64_t j, int64_t k) { return static_cast<size_t>((i * ny + j) * nz + k); };
  // A voxel takes part when observed and not clamped at ±μ (a clamped value says only "beyond").
  auto usable = [&](size_t v) { return data.weight[v] > 0 && std::abs(data.tsdf_m[v]) < mu * (1 - 1e-6); };
  std::vector<Eigen::Vector3d> out;
  for (int64_t i = 0; i < nx; ++i) {
    for (int64_t j = 0; j < ny; ++j) {
      for (int64_t k = 0; k < nz; ++k) {
        const size_t v = at(i, j, k);
        if (!usable(v)) continue;
        const double t0 = data.tsdf_m[v];
        const int64_t next[3][3] = {{i + 1, j, k}, {i, j + 1, k}, {i, j, k + 1}};
        for (const auto& n : next) {
          if (n[0] >= nx || n[1] >= ny || n[2] >= nz) continue;
          const size_t u = at(n[0], n[1], n[2]);
          if (!usable(u)) continue;
          const double t1 = data.tsdf_m[u];
          if ((t0 > 0) == (t1 > 0) || t0 == t1) continue;
          const double a = t0 / (t0 - t1);
          out.push_back((1 - a) * c.voxel_center_m(i, j, k) + a * c.voxel_center_m(n[0], n[1], n[2]));
        }
      }
    }
  }
  return out;
}

double median_abs_distance_m(const std::vector<Eigen::Vector3d>& points, const ff::Scene& scene) {
  if (points.empty()) return INFINITY;
  std::vector<double> d;
  d.reserve(points.size());
  for (const auto& p : points) d.push_back(std::abs(scene.signed_distance(p)));
  auto mid = d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2);
  std::nth_element(d.begin(), mid, d.end());
  return *mid;
}

json surface_points_check(const std::vector<Eigen::Vector3d>& points, const ff::Scene& scene, double voxel_m,
                          double reference_median_m, bool& passed) {
  std::vector<double> d, signed_d, by_axis[3];
  d.reserve(points.size());
  signed_d.reserve(points.size());
  for (const auto& p : points) {
    signed_d.push_back(scene.signed_distance(p));
    d.push_back(std::abs(signed_d.back()));
    // Signed distance along the surface normal, grouped by the normal's dominant world axis: a
    // voxel-convention mismatch shows as a bias of a fraction of a voxel along one axis.
    Eigen::Vector3d n = scene.sdf_gradient(p);
    Eigen::Index axis = 0;
    n.cwiseAbs().maxCoeff(&axis);
    by_axis[axis].push_back(signed_d.back() * (n[axis] > 0 ? 1.0 : -1.0));
  }
  json bias = json::object();
  for (int a = 0; a < 3; ++a) {
    auto& v = by_axis[a];
    if (v.empty()) continue;
    std::sort(v.begin(), v.end());
    bias[std::string(1, "xyz"[a])] = {{"points", v.size()}, {"median_m", v[v.size() / 2]}};
  }
  std::sort(d.begin(), d.end());
  std::sort(signed_d.begin(), signed_d.end());
  json j;
  j["method"] = "surface points extracted by the engine vs the scene's exact signed distance";
  j["points"] = d.size();
  const double median = d.empty() ? INFINITY : d[d.size() / 2];
  j["median_abs_distance_m"] = d.empty() ? json(nullptr) : json(median);
  j["p90_abs_distance_m"] = d.empty() ? json(nullptr) : json(d[d.size() * 9 / 10]);
  // A bias (points consistently in front of or behind the surface) shows a convention mismatch.
  j["median_signed_distance_m"] = signed_d.empty() ? json(nullptr) : json(signed_d[signed_d.size() / 2]);
  j["median_offset_along_normal_by_axis_m"] = bias;  // sign: + = the point lies towards +axis of the surface
  j["reference_median_abs_distance_m"] = std::isfinite(reference_median_m) ? json(reference_median_m) : json(nullptr);
  j["reference_definition"] =
      "median |d| of the CPU reference's zero crossings along grid edges, fused from the same frames";
  j["criteria"] = ">= 100 points, median |d| <= reference median + voxel/4";
  const double floor_m = std::isfinite(reference_median_m) ? reference_median_m : 0.0;
  passed = static_cast<int64_t>(d.size()) >= kMinSurfacePoints && median <= floor_m + 0.25 * voxel_m;
  j["passed"] = passed;
  return j;
}

json peer_voxel_check(const PeerVoxels& p, const ff::VolumeData& ref, const ff::VolumeConfig& c, bool& passed) {
  const double mu = c.truncation_distance_m;
  int64_t observed_either = 0, agree_observed = 0, band = 0, agree_band = 0, weight_mismatch = 0;
  int64_t peer_only = 0, ref_only = 0, cover_ref = 0, cover_peer = 0, same_weight = 0, same_weight_agree = 0;
  double max_band_diff = 0;
  std::vector<float> band_diff;
  for (size_t v = 0; v < ref.weight.size(); ++v) {
    const bool r_obs = ref.weight[v] > 0, p_obs = p.data.weight[v] > 0;
    if (r_obs && std::abs(ref.tsdf_m[v]) <= 0.5 * mu) {
      ++cover_ref;
      cover_peer += p_obs;
    }
    if (!p.stored[v] || !(r_obs || p_obs)) continue;
    ++observed_either;
    const double diff = std::abs(double(p.data.tsdf_m[v]) - double(ref.tsdf_m[v]));
    const bool same_w = std::abs(double(p.data.weight[v]) - double(ref.weight[v])) <=
                        kAgreeWeightRelTolerance * std::max(1.0, double(ref.weight[v]));
    const bool ok = r_obs && p_obs && same_w && diff <= kPeerAgreeToleranceM;
    agree_observed += ok;
    peer_only += p_obs && !r_obs;
    ref_only += r_obs && !p_obs;
    weight_mismatch += r_obs && p_obs && !same_w;
    if (r_obs && p_obs && same_w) {
      ++same_weight;
      same_weight_agree += ok;
    }
    if (r_obs && std::abs(ref.tsdf_m[v]) < mu * (1 - 1e-6)) {
      ++band;
      agree_band += ok;
      if (p_obs) {
        band_diff.push_back(static_cast<float>(diff));
        max_band_diff = std::max(max_band_diff, diff);
      }
    }
  }
  double median_band_diff = NAN;
  if (!band_diff.empty()) {
    auto mid = band_diff.begin() + static_cast<std::ptrdiff_t>(band_diff.size() / 2);
    std::nth_element(band_diff.begin(), mid, band_diff.end());
    median_band_diff = *mid;
  }
  json j;
  j["method"] = "the peer's voxels on our grid vs the CPU reference's (same frames), voxels the peer stores";
  j["stored_voxels_inside_cube"] = p.stored_inside;
  j["stored_voxels_outside_cube"] = p.stored_outside;
  j["observed_either"] = observed_either;
  j["agree_fraction_observed"] = observed_either ? to_d(agree_observed) / to_d(observed_either) : 0.0;
  j["band_voxels"] = band;
  j["band_definition"] = "reference observed, |tsdf| < mu (not clamped)";
  j["agree_fraction_band"] = band ? to_d(agree_band) / to_d(band) : 0.0;
  j["median_abs_diff_band_m"] = std::isfinite(median_band_diff) ? json(median_band_diff) : json(nullptr);
  j["max_abs_diff_band_m"] = max_band_diff;
  j["peer_only_observed"] = peer_only;
  j["reference_only_observed"] = ref_only;
  j["weight_mismatch"] = weight_mismatch;
  j["both_observed_same_weight"] = same_weight;
  j["agree_fraction_same_weight"] = same_weight ? to_d(same_weight_agree) / to_d(same_weight) : 0.0;
  j["sparse"] = p.sparse;
  j["coverage_definition"] = "reference observed, |tsdf| <= mu/2";
  j["coverage"] = cover_ref ? to_d(cover_peer) / to_d(cover_ref) : 0.0;
  j["tolerance_m"] = kPeerAgreeToleranceM;
  j["criteria"] =
      std::string("agree_fraction_band >= 0.98, agree_fraction_same_weight >= 0.99, coverage >= 0.99") +
      (p.sparse ? " (sparse: agree_fraction_observed reported, not judged)" : ", agree_fraction_observed >= 0.99");
  passed = observed_either > 0 && band > 0 && same_weight > 0 && to_d(agree_band) >= kPeerMinAgreeBand * to_d(band) &&
           to_d(same_weight_agree) >= kPeerMinAgreeObserved * to_d(same_weight) &&
           to_d(cover_peer) >= kPeerMinCoverage * to_d(cover_ref) &&
           (p.sparse || to_d(agree_observed) >= kPeerMinAgreeObserved * to_d(observed_either));
  j["passed"] = passed;
  return j;
}

}  // namespace bench_fusion
