// CpuForceQuery: the literal reference of the force pass. Every step is the formula as the paper
// writes it, cell by cell, in double precision; nothing is reordered, tabulated or vectorised, so
// that a reader can check it against §III-A.3 and eq. 6–18 line by line. The optimised evaluator
// (evaluator.h) and the GPU pass (shaders/force.comp) are tested against it.

#include "forcefield/cpu_force_query.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "check.h"
#include "forcefield/voxel_codec.h"

namespace forcefield {
namespace {

// One n³ neighbourhood in C order with the z offset fastest: cell (a, b, c) sits at offsets
// (a − h, b − h, c − h)·s voxels from the centre voxel, h = (n − 1)/2.
struct Neighbourhood {
  int n = 0;
  std::vector<double> value_m;    // the cell's tsdf where observed, else 0 until completed
  std::vector<uint8_t> observed;  // 1 = observed (usable) before the completion
  uint32_t observed_count = 0;

  size_t cells() const { return value_m.size(); }
  std::array<int, 3> offsets(size_t cell) const {  // (a, b, c) of a linear cell index
    return {int(cell / size_t(n * n)), int((cell / size_t(n)) % size_t(n)), int(cell % size_t(n))};
  }
};

// §III-A.3, the paper's brute force: every unobserved cell u takes ‖u − o‖·spacing + C(o) from
// one observed source o. kNearestSource: o minimises ‖u − o‖; kMinArrival: o minimises
// C(o) + ‖u − o‖·spacing. Ties go to the lowest linear index (strict '<' in index order). Only
// cells observed in the first place are sources.
void wavefront_fill(Neighbourhood& nb, double spacing_m, FillRule rule) {
  for (size_t u = 0; u < nb.cells(); ++u) {
    if (nb.observed[u]) continue;
    const auto cu = nb.offsets(u);
    int best_d2 = std::numeric_limits<int>::max();
    double best_key = std::numeric_limits<double>::infinity();
    size_t best = 0;
    for (size_t o = 0; o < nb.cells(); ++o) {
      if (!nb.observed[o]) continue;
      const auto co = nb.offsets(o);
      const int d2 = (cu[0] - co[0]) * (cu[0] - co[0]) + (cu[1] - co[1]) * (cu[1] - co[1]) +
                     (cu[2] - co[2]) * (cu[2] - co[2]);  // squared distance in samples, exact
      if (rule == FillRule::kNearestSource) {
        if (d2 < best_d2) best_d2 = d2, best = o;
      } else {
        const double key = nb.value_m[o] + spacing_m * std::sqrt(double(d2));
        if (key < best_key) best_key = key, best_d2 = d2, best = o;
      }
    }
    nb.value_m[u] = spacing_m * std::sqrt(double(best_d2)) + nb.value_m[best];
  }
}

// FillRule::kPlaneFit: the plane C ≈ c₀ + g·x minimising Σ_observed w (C − c₀ − g·x)² with
// w = k_a·k_b·k_c (eq. 11) and x the cell's offset in samples, from the 4×4 normal equations
// A·[c₀, g] = rhs solved by Cholesky. False when A is singular: a pivot at or below
// kPlaneFitRelativePivot of its diagonal entry. Then unobserved cells take the plane's value.
bool plane_fit(Neighbourhood& nb, const std::vector<double>& k, Eigen::Vector3d& g_per_sample) {
  const int h = (nb.n - 1) / 2;
  Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
  Eigen::Vector4d rhs = Eigen::Vector4d::Zero();
  for (size_t cell = 0; cell < nb.cells(); ++cell) {
    if (!nb.observed[cell]) continue;
    const auto [a, b, c] = nb.offsets(cell);
    const double w = k[size_t(a)] * k[size_t(b)] * k[size_t(c)];
    const Eigen::Vector4d x(1.0, a - h, b - h, c - h);
    A += w * x * x.transpose();
    rhs += w * x * nb.value_m[cell];
  }
  Eigen::Matrix4d L = Eigen::Matrix4d::Zero();  // A = L·Lᵀ
  for (int j = 0; j < 4; ++j) {
    double pivot = A(j, j);
    for (int q = 0; q < j; ++q) pivot -= L(j, q) * L(j, q);
    if (!(pivot > kPlaneFitRelativePivot * A(j, j))) return false;
    L(j, j) = std::sqrt(pivot);
    for (int i = j + 1; i < 4; ++i) {
      double e = A(i, j);
      for (int q = 0; q < j; ++q) e -= L(i, q) * L(j, q);
      L(i, j) = e / L(j, j);
    }
  }
  Eigen::Vector4d y, x;
  for (int i = 0; i < 4; ++i) {  // L·y = rhs
    y[i] = rhs[i];
    for (int q = 0; q < i; ++q) y[i] -= L(i, q) * y[q];
    y[i] /= L(i, i);
  }
  for (int i = 3; i >= 0; --i) {  // Lᵀ·x = y
    x[i] = y[i];
    for (int q = i + 1; q < 4; ++q) x[i] -= L(q, i) * x[q];
    x[i] /= L(i, i);
  }
  g_per_sample = x.tail<3>();
  for (size_t cell = 0; cell < nb.cells(); ++cell) {
    if (nb.observed[cell]) continue;
    const auto [a, b, c] = nb.offsets(cell);
    nb.value_m[cell] = x[0] + x[1] * (a - h) + x[2] * (b - h) + x[3] * (c - h);
  }
  return true;
}

}  // namespace

CpuForceQuery::CpuForceQuery(const VolumeConfig& config, const VolumeData& data) : config_(config), data_(data) {
  forces_detail::validate_volume(config, data);
}

// §III-A.3: a voxel is observed when its weight is > 0 and its tsdf finite; cells outside the
// volume are unobserved; with truncated_as_unobserved, |tsdf| ≥ μ(1 − kTruncatedRelativeTolerance)
// is unobserved too. A compact16 volume is read through the codec, as the device stores it.
bool CpuForceQuery::usable(int64_t i, int64_t j, int64_t k, const ForceParams& params, double& value_m) const {
  if (i < 0 || j < 0 || k < 0 || i >= config_.dims[0] || j >= config_.dims[1] || k >= config_.dims[2]) return false;
  const auto index = size_t(config_.linear_index(i, j, k));
  float tsdf = data_.tsdf_m[index], weight = data_.weight[index];
  if (config_.storage == VoxelStorage::kCompact16) {
    const auto mu = float(config_.truncation_distance_m);
    codec::decode_voxel16(codec::encode_voxel16(tsdf, weight, mu), mu, tsdf, weight);
  }
  if (!(weight > 0.0f) || !std::isfinite(tsdf)) return false;
  if (params.truncated_as_unobserved &&
      std::abs(double(tsdf)) >= config_.truncation_distance_m * (1.0 - kTruncatedRelativeTolerance)) {
    return false;
  }
  value_m = tsdf;
  return true;
}

ForceResult CpuForceQuery::compute_point(const Eigen::Vector3d& p_W, const ForceParams& p) const {
  ForceResult r;
  // The voxel holding p: voxel i spans [i, i + 1) in voxel coordinates u = (p − min corner)/β.
  const Eigen::Vector3d u = (p_W - config_.min_corner_m) / config_.voxel_size_m;
  std::array<int64_t, 3> centre{};
  for (int a = 0; a < 3; ++a) {
    if (!(u[a] >= 0.0 && u[a] < double(config_.dims[a]))) {
      r.status = force_status::kOutsideVolume;
      return r;
    }
    centre[a] = int64_t(std::floor(u[a]));
  }

  // §III-A.3: gather the n³ cells with step s.
  const int n = p.n, h = (n - 1) / 2;
  Neighbourhood nb;
  nb.n = n;
  nb.value_m.assign(size_t(n * n * n), 0.0);
  nb.observed.assign(size_t(n * n * n), 0);
  for (size_t cell = 0; cell < nb.cells(); ++cell) {
    const auto [a, b, c] = nb.offsets(cell);
    double v = 0.0;
    if (usable(centre[0] + p.step * (a - h), centre[1] + p.step * (b - h), centre[2] + p.step * (c - h), p, v)) {
      nb.value_m[cell] = v;
      nb.observed[cell] = 1;
      ++nb.observed_count;
    }
  }
  r.observed_count = nb.observed_count;
  r.observed_fraction = double(nb.observed_count) / double(nb.cells());
  // Threshold v: below ceil(v·n³) observed cells nothing is completed and there is no force.
  if (nb.observed_count < min_observed_cells(p)) {
    r.status = force_status::kInsufficientlyObserved;
    return r;
  }

  // Complete the missing cells (FillRule), then ∇C (eq. 7–8) per sample → per metre.
  const double spacing_m = double(p.step) * config_.voxel_size_m;
  const std::vector<double> k = smoothing_kernel_1d(n, p.sigma_samples);  // eq. 11
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  bool have_g = false;
  if (nb.observed_count < nb.cells()) {
    r.filled = 1;
    bool fitted = false;
    if (p.fill == FillRule::kPlaneFit) {
      Eigen::Vector3d g_per_sample;
      fitted = plane_fit(nb, k, g_per_sample);
      if (fitted) g = g_per_sample / spacing_m, have_g = true;  // the plane's slope is ∇C
    }
    if (!fitted) {
      // The wavefront rules, or a singular plane fit: then d comes from a nearest-source fill and
      // there is no direction (g stays 0: kZeroGradient).
      wavefront_fill(nb, spacing_m, p.fill == FillRule::kPlaneFit ? FillRule::kNearestSource : p.fill);
      have_g = p.fill == FillRule::kPlaneFit;
    }
  }
  if (!have_g) {
    // eq. 7–8 with the 3-D kernels of eq. 13–15: ∇C = (Σ K_x·C, Σ K_y·C, Σ K_z·C) / (s·β).
    const GradientKernels K = gradient_kernels_3d(n, p.sigma_samples);
    for (size_t cell = 0; cell < nb.cells(); ++cell) {
      g += Eigen::Vector3d(K.x[cell], K.y[cell], K.z[cell]) * nb.value_m[cell];
    }
    g /= spacing_m;
  }
  r.gradient_W = g;

  // d: the centre cell (after completion), or trilinear over the 8 voxel centres around p, where
  // corners of weight exactly 0 are skipped and any other unusable corner falls back to the centre.
  double d_m = nb.value_m[nb.cells() / 2];
  if (p.distance == DistanceSampling::kTrilinear) {
    const Eigen::Vector3d t = u - Eigen::Vector3d::Constant(0.5);
    double sum = 0.0;
    bool ok = true;
    for (int corner = 0; corner < 8 && ok; ++corner) {
      double w = 1.0;
      std::array<int64_t, 3> idx{};
      for (int a = 0; a < 3; ++a) {
        const int bit = (corner >> (2 - a)) & 1;
        const double fl = std::floor(t[a]);
        idx[a] = int64_t(fl) + bit;
        w *= bit ? t[a] - fl : 1.0 - (t[a] - fl);
      }
      if (w == 0.0) continue;
      double v = 0.0;
      if (!usable(idx[0], idx[1], idx[2], p, v)) ok = false;
      sum += w * v;
    }
    if (ok) {
      d_m = sum;
    } else {
      r.status |= force_status::kDistanceFallback;
    }
  }
  r.distance_m = d_m;

  // eq. 6: F = Ψ(1/d)·∇C/‖∇C‖; a flat neighbourhood has no direction and no force.
  if (!(g.norm() >= kMinGradientNorm)) {
    r.status |= force_status::kZeroGradient;
    if (d_m <= 0.0) r.status |= force_status::kInsideObject;
    return r;
  }
  // eq. 6 as printed is Ψ(ĝ/d): for d < 0 the vector points along −ĝ (InsideForce::kAsPrinted);
  // by default a point at or inside a surface is pushed out at F_max.
  if (p.inside == InsideForce::kAsPrinted && d_m < 0.0) {
    r.force_W = -clamp_force(-d_m, p.clamp, p.f_max) * g.normalized();
  } else {
    r.force_W = clamp_force(d_m, p.clamp, p.f_max) * g.normalized();
  }
  r.status |= force_status::kOk;
  if (d_m <= 0.0) r.status |= force_status::kInsideObject;
  return r;
}

std::vector<ForceResult> CpuForceQuery::compute(std::span<const Eigen::Vector3d> p_cp_W,
                                                const ForceParams& params) const {
  validate(params);
  forces_detail::check_points(p_cp_W);
  std::vector<ForceResult> out;
  out.reserve(p_cp_W.size());
  for (const Eigen::Vector3d& p : p_cp_W) out.push_back(compute_point(p, params));
  return out;
}

ForceResult CpuForceQuery::compute(const Eigen::Vector3d& p_cp_W, const ForceParams& params) const {
  return compute(std::span<const Eigen::Vector3d>(&p_cp_W, 1), params)[0];
}

CpuForceQueryResult CpuForceQuery::query(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params,
                                         const Eigen::Matrix4d& T_W_R, double f_max) const {
  CpuForceQueryResult r;
  r.points = compute(p_cp_W, params);
  r.wrench = combine_wrench(r.points, p_cp_W, T_W_R, f_max, params.wrench_mean);  // eq. 16–18
  return r;
}

}  // namespace forcefield
