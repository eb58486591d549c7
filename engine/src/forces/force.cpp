// Force at control points (paper §III-A.3 and §III-B, eq. 6–8): gather the n³ neighbourhood with
// step s, complete its unobserved cells (wavefront fill or plane fit), take ∇C (convolution with
// K_x, K_y, K_z, or the plane's slope), read d, apply Ψ. docs/forces.md explains each choice.

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>

#include "forcefield/error.h"
#include "forcefield/force.h"

namespace forcefield {
namespace {

[[noreturn]] void invalid(const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, message);
}

template <typename T>
std::string str(const T& value) {
  std::ostringstream os;
  os << value;
  return os.str();
}

void validate_volume(const VolumeConfig& config, const VolumeData& data) {
  validate(config);
  if (data.origin != std::array<int64_t, 3>{0, 0, 0} || data.dims != config.dims) {
    invalid("VolumeData must cover the whole volume (origin 0, dims = config.dims)");
  }
  const auto count = static_cast<size_t>(config.voxel_count());
  if (data.tsdf_m.size() != count || data.weight.size() != count) {
    invalid("VolumeData holds " + str(data.tsdf_m.size()) + " tsdf and " + str(data.weight.size()) +
            " weight values, the volume has " + str(count) + " voxels");
  }
}

// A voxel's value is usable when it was observed (weight > 0) with a finite tsdf and, if asked,
// is not truncated at ±μ.
bool usable_voxel(float tsdf_m, float weight, double truncated_at_m, bool truncated_unobserved) {
  if (!(weight > 0.0f) || !std::isfinite(tsdf_m)) return false;
  return !(truncated_unobserved && std::abs(double(tsdf_m)) >= truncated_at_m);
}

struct Neighbourhood {
  std::array<double, kMaxNeighbourhoodCells> value_m{};
  std::array<uint8_t, kMaxNeighbourhoodCells> observed{};
  uint32_t observed_count = 0;
};

// Reads voxels of a VolumeData that covers the whole volume.
struct VolumeDataSource {
  const VolumeConfig& config;
  const VolumeData& data;
  void read(int64_t i, int64_t j, int64_t k, float& tsdf_m, float& weight) const {
    const auto index = static_cast<size_t>(config.linear_index(i, j, k));
    tsdf_m = data.tsdf_m[index];
    weight = data.weight[index];
  }
};

template <typename Source>
class ForceEvaluator {
 public:
  ForceEvaluator(const VolumeConfig& config, const Source& data, const ForceParams& params)
      : config_(config),
        data_(data),
        params_(params),
        kernels_(gradient_kernels_3d(params.n, params.sigma_samples)),
        smooth_(smoothing_kernel_1d(params.n, params.sigma_samples)),
        min_cells_(min_observed_cells(params)),
        truncated_at_m_(config.truncation_distance_m * (1.0 - kTruncatedRelativeTolerance)) {}

  ForceResult operator()(const Eigen::Vector3d& p_W) const {
    ForceResult r;
    const double beta = config_.voxel_size_m;
    // Voxel coordinates: voxel i spans [i, i + 1), its centre is at i + ½.
    const Eigen::Vector3d u = (p_W - config_.min_corner_m) / beta;
    std::array<int64_t, 3> centre{};
    for (int a = 0; a < 3; ++a) {
      if (!(u[a] >= 0.0 && u[a] < double(config_.dims[a]))) {
        r.status = force_status::kOutsideVolume;
        return r;
      }
      centre[a] = static_cast<int64_t>(std::floor(u[a]));
    }

    const int n = params_.n;
    const int cells = n * n * n;
    Neighbourhood nb = gather(centre);
    r.observed_count = nb.observed_count;
    r.observed_fraction = double(nb.observed_count) / double(cells);
    if (nb.observed_count < min_cells_) {  // §III-A.3: below v the fill does not run
      r.status = force_status::kInsufficientlyObserved;
      return r;
    }
    const double spacing_m = double(params_.step) * beta;
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    const auto values = std::span<double>(nb.value_m.data(), size_t(cells));
    const auto observed = std::span<const uint8_t>(nb.observed.data(), size_t(cells));
    if (nb.observed_count < uint32_t(cells)) {
      r.filled = 1;
      if (params_.fill == FillRule::kPlaneFit) {
        Eigen::Vector3d g_per_sample;
        if (plane_fit(values, observed, g_per_sample)) {
          g = g_per_sample / spacing_m;
        } else {  // degenerate cell layout (only possible for v < ½): no direction; d still read
          wavefront_fill(n, spacing_m, FillRule::kNearestSource, values, observed);
        }
      } else {
        wavefront_fill(n, spacing_m, params_.fill, values, observed);
      }
    }
    if (!r.filled || params_.fill != FillRule::kPlaneFit) {
      // eq. 7–8: ∇C at the centre cell, per sample → per metre.
      for (size_t i = 0; i < size_t(cells); ++i) {
        g += Eigen::Vector3d(kernels_.x[i], kernels_.y[i], kernels_.z[i]) * nb.value_m[i];
      }
      g /= spacing_m;
    }
    r.gradient_W = g;

    const size_t centre_cell = size_t(cells / 2);  // offsets (0, 0, 0)
    double d_m = nb.value_m[centre_cell];
    if (params_.distance == DistanceSampling::kTrilinear) {
      if (!trilinear(u, d_m)) {
        d_m = nb.value_m[centre_cell];
        r.status |= force_status::kDistanceFallback;
      }
    }
    r.distance_m = d_m;

    const double g_norm = g.norm();
    if (!(g_norm >= kMinGradientNorm)) {  // flat neighbourhood: no direction
      r.status |= force_status::kZeroGradient;
      if (d_m <= 0.0) r.status |= force_status::kInsideObject;
      return r;
    }
    const Eigen::Vector3d g_hat = g / g_norm;  // away from the obstacle: the TSDF grows that way
    // eq. 6: F = Ψ(∇C / (d ‖∇C‖)); at or inside a surface (d ≤ 0) push out at F_max.
    r.force_W = clamp_force(d_m, params_.clamp, params_.f_max) * g_hat;
    r.status |= force_status::kOk;
    if (d_m <= 0.0) r.status |= force_status::kInsideObject;
    return r;
  }

 private:
  bool usable(int64_t i, int64_t j, int64_t k, float& tsdf_m) const {
    if (i < 0 || j < 0 || k < 0 || i >= config_.dims[0] || j >= config_.dims[1] ||
        k >= config_.dims[2]) {
      return false;  // outside the volume counts as unobserved
    }
    float weight = 0.0f;
    data_.read(i, j, k, tsdf_m, weight);
    return usable_voxel(tsdf_m, weight, truncated_at_m_,
                        params_.truncated_as_unobserved != 0);
  }

  // FillRule::kPlaneFit: minimise Σ_observed w_i (C_i − c₀ − g·x_i)², w_i = k_a k_b k_c, x_i the
  // cell offset in samples, by Cholesky of the 4×4 normal equations; then give every unobserved
  // cell the plane's value. False when the normal matrix is singular (coplanar observed cells).
  bool plane_fit(std::span<double> values_m, std::span<const uint8_t> observed,
                 Eigen::Vector3d& g_per_sample) const {
    const int n = params_.n, h = (n - 1) / 2;
    double A[4][4] = {}, rhs[4] = {};
    size_t cell = 0;
    for (int a = 0; a < n; ++a) {
      for (int b = 0; b < n; ++b) {
        for (int c = 0; c < n; ++c, ++cell) {
          if (!observed[cell]) continue;
          const double w = smooth_[size_t(a)] * smooth_[size_t(b)] * smooth_[size_t(c)];
          const double x[4] = {1.0, double(a - h), double(b - h), double(c - h)};
          for (int i = 0; i < 4; ++i) {
            rhs[i] += w * x[i] * values_m[cell];
            for (int j = 0; j <= i; ++j) A[i][j] += w * x[i] * x[j];
          }
        }
      }
    }
    double L[4][4] = {};
    for (int j = 0; j < 4; ++j) {  // A = L Lᵀ (lower triangle of A is filled)
      double pivot = A[j][j];
      for (int k = 0; k < j; ++k) pivot -= L[j][k] * L[j][k];
      if (!(pivot > kPlaneFitRelativePivot * A[j][j])) return false;
      L[j][j] = std::sqrt(pivot);
      for (int i = j + 1; i < 4; ++i) {
        double v = A[i][j];
        for (int k = 0; k < j; ++k) v -= L[i][k] * L[j][k];
        L[i][j] = v / L[j][j];
      }
    }
    double y[4], x[4];
    for (int i = 0; i < 4; ++i) {  // L y = rhs
      y[i] = rhs[i];
      for (int k = 0; k < i; ++k) y[i] -= L[i][k] * y[k];
      y[i] /= L[i][i];
    }
    for (int i = 3; i >= 0; --i) {  // Lᵀ x = y
      x[i] = y[i];
      for (int k = i + 1; k < 4; ++k) x[i] -= L[k][i] * x[k];
      x[i] /= L[i][i];
    }
    g_per_sample = Eigen::Vector3d(x[1], x[2], x[3]);
    cell = 0;
    for (int a = 0; a < n; ++a) {
      for (int b = 0; b < n; ++b) {
        for (int c = 0; c < n; ++c, ++cell) {
          if (!observed[cell]) values_m[cell] = x[0] + x[1] * (a - h) + x[2] * (b - h) + x[3] * (c - h);
        }
      }
    }
    return true;
  }

  // §III-A.3: n³ cells at offsets (a − h, b − h, c − h)·s around the centre voxel.
  Neighbourhood gather(const std::array<int64_t, 3>& centre) const {
    Neighbourhood nb;
    const int n = params_.n, h = (n - 1) / 2;
    const int64_t s = params_.step;
    size_t cell = 0;
    for (int a = 0; a < n; ++a) {
      for (int b = 0; b < n; ++b) {
        for (int c = 0; c < n; ++c, ++cell) {
          float tsdf_m = 0.0f;
          if (usable(centre[0] + s * (a - h), centre[1] + s * (b - h), centre[2] + s * (c - h),
                     tsdf_m)) {
            nb.value_m[cell] = tsdf_m;
            nb.observed[cell] = 1;
            ++nb.observed_count;
          }
        }
      }
    }
    return nb;
  }

  // Trilinear d over the 8 voxel centres around p (u in voxel coordinates). Corners with weight 0
  // are skipped; false when a weighted corner is outside the volume or not usable.
  bool trilinear(const Eigen::Vector3d& u, double& d_m) const {
    const Eigen::Vector3d t = u - Eigen::Vector3d::Constant(0.5);
    std::array<int64_t, 3> i0{};
    Eigen::Vector3d f;
    for (int a = 0; a < 3; ++a) {
      const double fl = std::floor(t[a]);
      i0[a] = static_cast<int64_t>(fl);
      f[a] = t[a] - fl;
    }
    double sum = 0.0;
    for (int corner = 0; corner < 8; ++corner) {
      double w = 1.0;
      std::array<int64_t, 3> idx{};
      for (int a = 0; a < 3; ++a) {
        const int bit = (corner >> (2 - a)) & 1;
        idx[a] = i0[a] + bit;
        w *= bit ? f[a] : 1.0 - f[a];
      }
      if (w == 0.0) continue;
      float tsdf_m = 0.0f;
      if (!usable(idx[0], idx[1], idx[2], tsdf_m)) return false;
      sum += w * double(tsdf_m);
    }
    d_m = sum;
    return true;
  }

  const VolumeConfig& config_;
  const Source& data_;
  const ForceParams& params_;
  GradientKernels kernels_;
  std::vector<double> smooth_;  // k of eq. 11, the plane fit's weights
  uint32_t min_cells_;
  double truncated_at_m_;
};

}  // namespace

void validate(const ForceParams& p) {
  if (p.n < 3 || p.n % 2 == 0 || p.n > kMaxNeighbourhoodSize) {
    invalid("ForceParams.n must be odd and in [3, " + str(kMaxNeighbourhoodSize) + "], got " +
            str(p.n));
  }
  if (p.step < 1) invalid("ForceParams.step must be >= 1, got " + str(p.step));
  if (!std::isfinite(p.sigma_samples) || p.sigma_samples <= 0) {
    invalid("ForceParams.sigma_samples must be finite and > 0, got " + str(p.sigma_samples));
  }
  if (!std::isfinite(p.min_observed_fraction) || p.min_observed_fraction <= 0 ||
      p.min_observed_fraction > 1) {
    invalid("ForceParams.min_observed_fraction must be in (0, 1], got " +
            str(p.min_observed_fraction));
  }
  if (!std::isfinite(p.f_max) || p.f_max <= 0) {
    invalid("ForceParams.f_max must be finite and > 0, got " + str(p.f_max));
  }
  if (p.clamp != ForceClamp::kHard && p.clamp != ForceClamp::kTanh) {
    invalid("ForceParams.clamp: unknown value " + str(static_cast<uint32_t>(p.clamp)));
  }
  if (p.distance != DistanceSampling::kTrilinear && p.distance != DistanceSampling::kNearest) {
    invalid("ForceParams.distance: unknown value " + str(static_cast<uint32_t>(p.distance)));
  }
  if (p.fill != FillRule::kNearestSource && p.fill != FillRule::kMinArrival &&
      p.fill != FillRule::kPlaneFit) {
    invalid("ForceParams.fill: unknown value " + str(static_cast<uint32_t>(p.fill)));
  }
  if (p.truncated_as_unobserved > 1) {
    invalid("ForceParams.truncated_as_unobserved must be 0 or 1, got " +
            str(p.truncated_as_unobserved));
  }
}

uint32_t min_observed_cells(const ForceParams& p) {
  validate(p);
  const double cells = double(p.n) * p.n * p.n;
  // The 1e-9 keeps v·n³ that is an integer up to rounding (v = 1/3, n = 3) at that integer.
  return static_cast<uint32_t>(std::ceil(p.min_observed_fraction * cells - 1e-9));
}

double clamp_force(double d_m, ForceClamp shape, double f_max) {
  if (!std::isfinite(f_max) || f_max <= 0) invalid("f_max must be finite and > 0, got " + str(f_max));
  // Both shapes return F_max for d ≤ 0 (at or inside a surface) and never divide by a d that
  // could overflow 1/d.
  switch (shape) {
    case ForceClamp::kHard:
      return d_m <= 1.0 / f_max ? f_max : 1.0 / d_m;
    case ForceClamp::kTanh:
      if (d_m <= 0.0) return f_max;
      // tanh(x) = 1 in double for x ≥ 20; the cap keeps x finite for tiny d.
      return f_max * std::tanh(std::min(1.0 / (d_m * f_max), 20.0));
  }
  invalid("unknown force clamp shape " + str(static_cast<uint32_t>(shape)));
}

void wavefront_fill(int n, double spacing_m, FillRule rule, std::span<double> values_m,
                    std::span<const uint8_t> observed) {
  if (n < 1 || n > kMaxNeighbourhoodSize) invalid("wavefront_fill: n out of range, got " + str(n));
  const size_t cells = size_t(n) * size_t(n) * size_t(n);
  if (values_m.size() != cells || observed.size() != cells) {
    invalid("wavefront_fill: values and mask must hold n³ = " + str(cells) + " cells");
  }
  if (!std::isfinite(spacing_m) || spacing_m <= 0) {
    invalid("wavefront_fill: spacing_m must be finite and > 0, got " + str(spacing_m));
  }
  if (rule != FillRule::kNearestSource && rule != FillRule::kMinArrival) {
    invalid("wavefront_fill: unknown rule " + str(static_cast<uint32_t>(rule)));
  }
  const auto coords = [n](size_t i) {
    const int c = int(i % size_t(n)), b = int((i / size_t(n)) % size_t(n)), a = int(i / size_t(n * n));
    return std::array<int, 3>{a, b, c};
  };
  bool any_source = false;
  for (size_t i = 0; i < cells; ++i) any_source = any_source || observed[i] != 0;
  if (!any_source) invalid("wavefront_fill: no observed cell to fill from");

  // Brute force over every (unobserved, observed) pair, as the paper does. Scanning sources in
  // ascending index with a strict '<' makes ties go to the lowest linear index.
  for (size_t u = 0; u < cells; ++u) {
    if (observed[u]) continue;
    const auto cu = coords(u);
    int best_d2 = std::numeric_limits<int>::max();
    double best_key = std::numeric_limits<double>::infinity();
    size_t best = 0;
    for (size_t o = 0; o < cells; ++o) {
      if (!observed[o]) continue;
      const auto co = coords(o);
      const int dx = cu[0] - co[0], dy = cu[1] - co[1], dz = cu[2] - co[2];
      const int d2 = dx * dx + dy * dy + dz * dz;  // squared distance in samples, exact
      if (rule == FillRule::kNearestSource) {
        if (d2 < best_d2) best_d2 = d2, best = o;
      } else {
        const double key = values_m[o] + spacing_m * std::sqrt(double(d2));
        if (key < best_key) best_key = key, best_d2 = d2, best = o;
      }
    }
    values_m[u] = spacing_m * std::sqrt(double(best_d2)) + values_m[best];
  }
}

ForceResult compute_force_cpu(const VolumeConfig& config, const VolumeData& data,
                              const Eigen::Vector3d& p_cp_W, const ForceParams& params) {
  return compute_forces_cpu(config, data, std::span<const Eigen::Vector3d>(&p_cp_W, 1), params)[0];
}

std::vector<ForceResult> compute_forces_cpu(const VolumeConfig& config, const VolumeData& data,
                                            std::span<const Eigen::Vector3d> p_cp_W,
                                            const ForceParams& params) {
  validate(params);
  validate_volume(config, data);
  if (p_cp_W.size() > kMaxControlPoints) {
    invalid(str(p_cp_W.size()) + " control points exceed kMaxControlPoints = " +
            str(kMaxControlPoints));
  }
  for (size_t i = 0; i < p_cp_W.size(); ++i) {
    if (!p_cp_W[i].allFinite()) invalid("control point " + str(i) + " is not finite");
  }
  const VolumeDataSource source{config, data};
  const ForceEvaluator<VolumeDataSource> evaluate(config, source, params);
  std::vector<ForceResult> results;
  results.reserve(p_cp_W.size());
  for (const Eigen::Vector3d& p : p_cp_W) results.push_back(evaluate(p));
  return results;
}

namespace {
// Reads voxels straight from the slabs of a volume in host-visible memory.
struct SlabSource {
  const VolumeConfig& config;
  std::span<const float* const> slabs;
  int64_t planes_per_slab;
  void read(int64_t i, int64_t j, int64_t k, float& tsdf_m, float& weight) const {
    const int64_t slab = i / planes_per_slab;
    const int64_t local_i = i - slab * planes_per_slab;
    const float* voxel = slabs[static_cast<size_t>(slab)] + 2 * ((local_i * config.dims[1] + j) * config.dims[2] + k);
    tsdf_m = voxel[0];
    weight = voxel[1];
  }
};
}  // namespace

std::vector<ForceResult> compute_forces_from_slabs(const VolumeConfig& config, std::span<const float* const> slabs,
                                                   int64_t planes_per_slab, std::span<const Eigen::Vector3d> p_cp_W,
                                                   const ForceParams& params) {
  validate(params);
  validate(config);
  if (planes_per_slab <= 0 || static_cast<int64_t>(slabs.size()) * planes_per_slab < config.dims[0]) {
    invalid("compute_forces_from_slabs: the slabs do not cover the volume");
  }
  if (p_cp_W.size() > kMaxControlPoints) {
    invalid(str(p_cp_W.size()) + " control points exceed kMaxControlPoints = " + str(kMaxControlPoints));
  }
  for (size_t i = 0; i < p_cp_W.size(); ++i) {
    if (!p_cp_W[i].allFinite()) invalid("control point " + str(i) + " is not finite");
  }
  const SlabSource source{config, slabs, planes_per_slab};
  const ForceEvaluator<SlabSource> evaluate(config, source, params);
  std::vector<ForceResult> results;
  results.reserve(p_cp_W.size());
  for (const Eigen::Vector3d& p : p_cp_W) results.push_back(evaluate(p));
  return results;
}

}  // namespace forcefield
