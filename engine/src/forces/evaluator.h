#pragma once
// Private: the optimised evaluator of the force at one control point (§III-A.3, §III-B eq. 6–15):
// gather the n³ neighbourhood with step s (computing each row's kernel sums while it is in L1),
// complete it (plane_fit.h or wavefront_fill.h), take ∇C from the row sums (row_sums.h), read d,
// apply Ψ and set the status bits. One instantiation per n (every row loop has a compile-time
// length) and per voxel source (voxel_sources.h), all in the translation unit that calls
// evaluate_all(), so the gather inlines the source's loads. The math is CpuForceQuery's
// (double precision); only the order of the sums differs. Every per-point buffer lives in the
// ForceWorkspace: no allocation per point.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <span>

#include <Eigen/Core>

#include "check.h"
#include "forcefield/force.h"
#include "plane_fit.h"
#include "row_sums.h"
#include "voxel_sources.h"
#include "wavefront_fill.h"
#include "workspace.h"

namespace forcefield::forces_detail {

template <int N>
class Evaluator {
 public:
  static constexpr int kH = (N - 1) / 2;
  static constexpr int kCells = N * N * N;

  Evaluator(const VolumeConfig& config, const ForceParams& params, ForceWorkspace::Impl& ws)
      : config_(config),
        params_(params),
        ws_(ws),
        min_cells_(min_observed_cells(params)),
        limit_(usable_limit(config.truncation_distance_m * (1.0 - kTruncatedRelativeTolerance),
                            params.truncated_as_unobserved)) {
    ws_.prepare(params);
  }

  template <typename Source>
  ForceResult operator()(const Source& src, const Eigen::Vector3d& p_W) const {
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

    const uint32_t observed_count = gather(src, centre);
    r.observed_count = observed_count;
    r.observed_fraction = double(observed_count) / double(kCells);
    if (observed_count < min_cells_) {  // §III-A.3: below v the fill does not run
      r.status = force_status::kInsufficientlyObserved;
      return r;
    }
    const double spacing_m = double(params_.step) * beta;
    const size_t centre_cell = size_t(kCells / 2);  // offsets (0, 0, 0)
    double centre_value = ws_.value[centre_cell];   // after completion, below
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    if (observed_count == uint32_t(kCells)) {
      // eq. 7–8: ∇C at the centre cell, per sample → per metre.
      g = gradient_from_rows<N>(ws_.row_k.data(), ws_.row_dk.data(), ws_.k.data(), ws_.dk.data()) / spacing_m;
    } else {
      r.filled = 1;
      bool wavefront = params_.fill != FillRule::kPlaneFit;
      if (!wavefront) {
        Eigen::Vector3d g_per_sample;
        double c0 = 0.0;
        if (plane_fit<N>(ws_, g_per_sample, c0)) {
          g = g_per_sample / spacing_m;
          // The plane's value at offset (0, 0, 0) is c₀; only the centre cell is read after this.
          if (!ws_.observed[centre_cell]) centre_value = c0;
        } else {  // degenerate cell layout (only possible for v < ½): no direction; d still read
          wavefront = true;
        }
      }
      if (wavefront) {
        auto& f = ws_.filled;
        f.assign(size_t(kCells) + kCellPadding, 0.0);  // row_sums reads up to 3 cells past a row
        for (size_t i = 0; i < size_t(kCells); ++i) f[i] = ws_.value[i];
        const FillRule rule = params_.fill == FillRule::kPlaneFit ? FillRule::kNearestSource : params_.fill;
        wavefront_fill_impl(N, spacing_m, rule, std::span<double>(f.data(), size_t(kCells)),
                            std::span<const uint32_t>(ws_.observed.data(), size_t(kCells)), ws_.sources);
        centre_value = f[centre_cell];
        if (params_.fill != FillRule::kPlaneFit) {  // eq. 7–8 on the completed neighbourhood
          for (int row = 0; row < N * N; ++row) {
            row_sums<N>(f.data() + row * N, ws_.k.data(), ws_.dk.data(), ws_.row_k[size_t(row)],
                        ws_.row_dk[size_t(row)]);
          }
          g = gradient_from_rows<N>(ws_.row_k.data(), ws_.row_dk.data(), ws_.k.data(), ws_.dk.data()) / spacing_m;
        }
      }
    }
    r.gradient_W = g;

    double d_m = centre_value;
    if (params_.distance == DistanceSampling::kTrilinear) {
      if (!trilinear(src, u, d_m)) {
        d_m = centre_value;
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
    // eq. 6: F = Ψ(∇C / (d ‖∇C‖)); at or inside a surface (d ≤ 0) push out at F_max, or, as
    // printed (InsideForce::kAsPrinted), along ĝ/d: −Ψ(1/|d|)·ĝ for d < 0.
    if (params_.inside == InsideForce::kAsPrinted && d_m < 0.0) {
      r.force_W = -clamp_force(-d_m, params_.clamp, params_.f_max) * g_hat;
    } else {
      r.force_W = clamp_force(d_m, params_.clamp, params_.f_max) * g_hat;
    }
    r.status |= force_status::kOk;
    if (d_m <= 0.0) r.status |= force_status::kInsideObject;
    return r;
  }

 private:
  // Trilinear d over the 8 voxel centres around p (u in voxel coordinates). Corners with weight 0
  // are skipped; false when a weighted corner is outside the volume or not usable.
  template <typename Source>
  bool trilinear(const Source& src, const Eigen::Vector3d& u, double& d_m) const {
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
      if (idx[0] < 0 || idx[1] < 0 || idx[2] < 0 || idx[0] >= config_.dims[0] || idx[1] >= config_.dims[1] ||
          idx[2] >= config_.dims[2]) {
        return false;  // outside the volume counts as unobserved
      }
      float tsdf_m = 0.0f, weight = 0.0f;
      src.read(src.plane(idx[0]), idx[1] * config_.dims[2] + idx[2], tsdf_m, weight);
      if (!usable_voxel(tsdf_m, weight, limit_)) return false;
      sum += w * double(tsdf_m);
    }
    d_m = sum;
    return true;
  }

  // §III-A.3: N³ cells at offsets (a − h, b − h, c − h)·s around the centre voxel, C order with
  // c fastest. Cells outside the volume are unobserved. Every cell is written (value 0 and mask 0
  // where unobserved), so nothing needs clearing between points, and each row's sums R_k, R_dk
  // are taken while it is in L1. Returns the observed count.
  template <typename Source>
  uint32_t gather(const Source& src, const std::array<int64_t, 3>& centre) const {
    const int64_t s = params_.step;
    // Offsets o ∈ [lo, hi] along each axis land inside the volume.
    std::array<int, 3> lo{}, hi{};
    for (int axis = 0; axis < 3; ++axis) {
      lo[axis] = N;
      hi[axis] = -1;
      for (int o = 0; o < N; ++o) {
        const int64_t idx = centre[axis] + s * (o - kH);
        if (idx >= 0 && idx < config_.dims[axis]) {
          lo[axis] = std::min(lo[axis], o);
          hi[axis] = o;
        }
      }
    }
    const bool full_rows = lo[2] == 0 && hi[2] == N - 1;
    const int64_t nz = config_.dims[2];
    float* value = ws_.value.data();
    uint32_t* observed = ws_.observed.data();
    const float limit = limit_;
    // Row b of every plane starts at voxel row_start[b] of that plane.
    int64_t row_start[N];
    for (int b = 0; b < N; ++b) row_start[b] = (centre[1] + s * (b - kH)) * nz + centre[2] + s * (lo[2] - kH);
    uint32_t total = 0;
    for (int a = 0; a < N; ++a) {
      float* plane_value = value + a * N * N;
      uint32_t* plane_observed = observed + a * N * N;
      if (a < lo[0] || a > hi[0]) {
        std::fill_n(plane_value, N * N, 0.0f);
        std::fill_n(plane_observed, N * N, 0u);
        for (int b = 0; b < N; ++b) {
          ws_.row_count[size_t(a * N + b)] = 0;
          ws_.row_k[size_t(a * N + b)] = ws_.row_dk[size_t(a * N + b)] = 0.0;
        }
        continue;
      }
      const auto plane = src.plane(centre[0] + s * (a - kH));
      for (int b = 0; b < N; ++b) {
        float* row_value = plane_value + b * N;
        uint32_t* row_observed = plane_observed + b * N;
        const size_t row = size_t(a * N + b);
        uint32_t count = 0;
        if (b < lo[1] || b > hi[1] || lo[2] > hi[2]) {
          std::fill_n(row_value, N, 0.0f);
          std::fill_n(row_observed, N, 0u);
          ws_.row_k[row] = ws_.row_dk[row] = 0.0;
        } else if (full_rows) {
          count =
              gather_row(src, plane, row_start[b], s, limit, row_value, row_observed, ws_.row_k[row], ws_.row_dk[row]);
        } else {
          for (int c = 0; c < lo[2]; ++c) row_value[c] = 0.0f, row_observed[c] = 0;
          for (int c = hi[2] + 1; c < N; ++c) row_value[c] = 0.0f, row_observed[c] = 0;
          int64_t v = row_start[b];
          for (int c = lo[2]; c <= hi[2]; ++c, v += s) {
            float tsdf_m, weight;
            src.read(plane, v, tsdf_m, weight);
            const bool ok = usable_voxel(tsdf_m, weight, limit);
            row_value[c] = ok ? tsdf_m : 0.0f;
            row_observed[c] = uint32_t(ok);
            count += uint32_t(ok);
          }
          row_sums<N>(row_value, ws_.k.data(), ws_.dk.data(), ws_.row_k[row], ws_.row_dk[row]);
        }
        ws_.row_count[row] = uint8_t(count);
        total += count;
      }
    }
    return total;
  }

  // A complete row of N cells from voxel v on, s apart, four at a time: each cell's value if
  // usable, else 0 (masking the bits: no branch), its mask, and the row sums Σ_c k_c·C and
  // Σ_c dk_c·C in the order of row_sums() (cell c in lane c mod 4). The last group of
  // four may write up to 3 cells past the row: they belong to the next row (written after) or
  // to the padding. Returns the observed count.
  template <typename Source>
  uint32_t gather_row(const Source& src, const typename Source::Plane& plane, int64_t v, int64_t s, float limit,
                      float* value, uint32_t* observed, double& sum_k, double& sum_dk) const {
    constexpr int kGroups = (N + 3) / 4;
    const v4f lim = {limit, limit, limit, limit};
    const v4f zero = {0.0f, 0.0f, 0.0f, 0.0f};
    const v4i abs_mask = {0x7fffffff, 0x7fffffff, 0x7fffffff, 0x7fffffff};
    const double* k = ws_.k.data();    // zero past N
    const double* dk = ws_.dk.data();  // zero past N
    v4i count = {0, 0, 0, 0};
    v4d acc_k = {0.0, 0.0, 0.0, 0.0}, acc_dk = {0.0, 0.0, 0.0, 0.0};
    // Unrolled completely (kGroups ≤ 4): GCC counts the slab loaders' atomic loads
    // (voxel_sources.h) as calls and would otherwise keep this a loop with the accumulators in
    // memory — the host path ran 1.5–2× slower that way.
#pragma GCC unroll 4
    for (int g = 0; g < kGroups; ++g) {
      v4f t, w;
      src.template load4<N>(plane, v, s, 4 * g, t, w);
      const v4i ok = (w > zero) & (((v4f)((v4i)t & abs_mask)) < lim);  // lanes: −1 usable, 0 not
      const v4f masked = (v4f)((v4i)t & ok);
      const v4i one = -ok;
      std::memcpy(value + 4 * g, &masked, sizeof masked);
      std::memcpy(observed + 4 * g, &one, sizeof one);
      if (4 * g + 4 <= N) {
        count += one;
      } else {
        for (int l = 0; 4 * g + l < N; ++l) count[l] += one[l];
      }
      const v4d x = __builtin_convertvector(masked, v4d);
      v4d kg, dkg;  // past N the kernels are 0
      load4d(k + 4 * g, kg);
      load4d(dk + 4 * g, dkg);
      acc_k += kg * x;
      acc_dk += dkg * x;
    }
    sum_k = lane_sum(acc_k);
    sum_dk = lane_sum(acc_dk);
    return uint32_t(count[0] + count[1] + count[2] + count[3]);
  }

  const VolumeConfig& config_;
  const ForceParams& params_;
  ForceWorkspace::Impl& ws_;
  uint32_t min_cells_;
  float limit_;
};

template <int N, typename Source>
void evaluate_n(const VolumeConfig& config, const Source& source, std::span<const Eigen::Vector3d> p_cp_W,
                const ForceParams& params, std::span<ForceResult> out, ForceWorkspace::Impl& ws) {
  const Evaluator<N> evaluate(config, params, ws);
  for (size_t i = 0; i < p_cp_W.size(); ++i) out[i] = evaluate(source, p_cp_W[i]);
}

// One instantiation per neighbourhood size: every loop over a row has a compile-time length.
template <typename Source>
void evaluate_all(const VolumeConfig& config, const Source& source, std::span<const Eigen::Vector3d> p_cp_W,
                  const ForceParams& params, std::span<ForceResult> out, ForceWorkspace::Impl& ws) {
  static_assert(kMaxNeighbourhoodSize == 15, "instantiate every odd n up to kMaxNeighbourhoodSize");
  switch (params.n) {
    case 3: return evaluate_n<3>(config, source, p_cp_W, params, out, ws);
    case 5: return evaluate_n<5>(config, source, p_cp_W, params, out, ws);
    case 7: return evaluate_n<7>(config, source, p_cp_W, params, out, ws);
    case 9: return evaluate_n<9>(config, source, p_cp_W, params, out, ws);
    case 11: return evaluate_n<11>(config, source, p_cp_W, params, out, ws);
    case 13: return evaluate_n<13>(config, source, p_cp_W, params, out, ws);
    case 15: return evaluate_n<15>(config, source, p_cp_W, params, out, ws);
    default: invalid("ForceParams.n must be odd and in [3, " + str(kMaxNeighbourhoodSize) + "], got " + str(params.n));
  }
}

}  // namespace forcefield::forces_detail
