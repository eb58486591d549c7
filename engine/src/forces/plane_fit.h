#pragma once
// Private: FillRule::kPlaneFit of the optimised evaluator — the Gaussian-weighted least-squares
// plane through the observed cells, its normal equations summed row by row.
#include <cmath>
#include <cstddef>
#include <cstdint>

#include <Eigen/Core>

#include "forcefield/force.h"
#include "row_sums.h"
#include "workspace.h"

namespace forcefield::forces_detail {

// FillRule::kPlaneFit: minimise Σ_observed w_i (C_i − c₀ − g·x_i)², w_i = k_a k_b k_c, x_i the
// cell offset in samples, by Cholesky of the 4×4 normal equations. The moments are summed along
// each row first (Σ_c k_c·{1, c, c²} over the observed cells — a complete row's are fixed —
// and Σ_c k_c·{1, c}·C; unobserved cells hold 0), then over the rows. False when the normal
// matrix is singular (coplanar observed cells). Gives the slope per sample and c₀, the plane's
// value at the centre.
template <int N>
bool plane_fit(const ForceWorkspace::Impl& ws, Eigen::Vector3d& g_per_sample, double& c0) {
  constexpr int kH = (N - 1) / 2;
  const double* k = ws.k.data();
  const double* k1 = ws.k1.data();
  const double* k2 = ws.k2.data();
  double A[4][4] = {}, rhs[4] = {};
  const float* v = ws.value.data();
  const uint32_t* m = ws.observed.data();
  for (int a = 0; a < N; ++a) {
    const double x1 = double(a - kH);
    for (int b = 0; b < N; ++b, v += N, m += N) {
      const size_t row = size_t(a * N + b);
      const uint32_t count = ws.row_count[row];
      if (count == 0) continue;
      const double x2 = double(b - kH);
      const double v0 = ws.row_k[row];      // Σ_c k_c·C
      const double v1 = row_sum<N>(v, k1);  // Σ_c k_c·c·C
      double m0 = ws.full_m0, m1 = ws.full_m1, m2 = ws.full_m2;
      if (count != uint32_t(N)) mask_moments<N>(m, k, k1, k2, m0, m1, m2);
      const double w = k[a] * k[b];
      const double w0 = w * m0, w1 = w * m1;
      A[0][0] += w0;
      A[1][0] += x1 * w0;
      A[1][1] += x1 * x1 * w0;
      A[2][0] += x2 * w0;
      A[2][1] += x1 * x2 * w0;
      A[2][2] += x2 * x2 * w0;
      A[3][0] += w1;
      A[3][1] += x1 * w1;
      A[3][2] += x2 * w1;
      A[3][3] += w * m2;
      const double r0 = w * v0;
      rhs[0] += r0;
      rhs[1] += x1 * r0;
      rhs[2] += x2 * r0;
      rhs[3] += w * v1;
    }
  }
  double L[4][4] = {};
  for (int j = 0; j < 4; ++j) {  // A = L Lᵀ (lower triangle of A is filled)
    double pivot = A[j][j];
    for (int q = 0; q < j; ++q) pivot -= L[j][q] * L[j][q];
    if (!(pivot > kPlaneFitRelativePivot * A[j][j])) return false;
    L[j][j] = std::sqrt(pivot);
    for (int i = j + 1; i < 4; ++i) {
      double e = A[i][j];
      for (int q = 0; q < j; ++q) e -= L[i][q] * L[j][q];
      L[i][j] = e / L[j][j];
    }
  }
  double y[4], x[4];
  for (int i = 0; i < 4; ++i) {  // L y = rhs
    y[i] = rhs[i];
    for (int q = 0; q < i; ++q) y[i] -= L[i][q] * y[q];
    y[i] /= L[i][i];
  }
  for (int i = 3; i >= 0; --i) {  // Lᵀ x = y
    x[i] = y[i];
    for (int q = i + 1; q < 4; ++q) x[i] -= L[q][i] * x[q];
    x[i] /= L[i][i];
  }
  g_per_sample = Eigen::Vector3d(x[1], x[2], x[3]);
  c0 = x[0];
  return true;
}

}  // namespace forcefield::forces_detail
