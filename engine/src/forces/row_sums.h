#pragma once
// Private: the short-vector sums of the optimised evaluator — a row's kernel sums Σ_c k_c·C and
// Σ_c dk_c·C, the plane fit's mask moments, and ∇C from the row sums by the separability of
// eq. 13–15. Every sum has one fixed order (cell c in lane c mod 4, the lanes added at the end),
// the same in every caller, which is what makes the host path bit-identical to compute_forces_cpu.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include <Eigen/Core>

namespace forcefield::forces_detail {

// Short vectors (GCC/Clang vector extensions: SSE2 on x86-64, NEON on arm64, scalar code
// elsewhere). Every operation on them is an element-wise IEEE operation, so results do not depend
// on the instruction set: the sums below have one fixed order.
using v4d = double __attribute__((vector_size(32)));
using v4f = float __attribute__((vector_size(16)));
using v4i = int32_t __attribute__((vector_size(16)));
using v4u = uint32_t __attribute__((vector_size(16)));

// Room after the last cell for the 4-wide stores of a row's last group.
inline constexpr size_t kCellPadding = 4;

// (Passed by reference: by value, a 32-byte vector's ABI depends on whether AVX is enabled.)
inline void load4d(const double* p, v4d& x) { std::memcpy(&x, p, sizeof x); }
inline void load4d(const float* p, v4d& x) {
  v4f f;
  std::memcpy(&f, p, sizeof f);
  x = __builtin_convertvector(f, v4d);
}
inline double lane_sum(const v4d& x) { return (x[0] + x[1]) + (x[2] + x[3]); }

// Σ_c w1_c·v_c and Σ_c w2_c·v_c over a row of N cells: cell c goes to lane c mod 4, the lanes are
// added at the end — one fixed order, the same as gather_row's. w is zero past N; v may be read
// up to 3 cells past the row (finite values: the next row or the padding).
template <int N, typename T>
inline void row_sums(const T* v, const double* w1, const double* w2, double& s1, double& s2) {
  v4d a1 = {0.0, 0.0, 0.0, 0.0}, a2 = {0.0, 0.0, 0.0, 0.0};
  for (int c = 0; c < N; c += 4) {
    v4d x, k1, k2;
    load4d(v + c, x);
    load4d(w1 + c, k1);
    load4d(w2 + c, k2);
    a1 += k1 * x;
    a2 += k2 * x;
  }
  s1 = lane_sum(a1);
  s2 = lane_sum(a2);
}

// Σ_c w_c·v_c alone, in the same lane order.
template <int N, typename T>
inline double row_sum(const T* v, const double* w) {
  v4d a = {0.0, 0.0, 0.0, 0.0};
  for (int c = 0; c < N; c += 4) {
    v4d x, k;
    load4d(v + c, x);
    load4d(w + c, k);
    a += k * x;
  }
  return lane_sum(a);
}

// The moments Σ_c k_c·m_c·{1, c, c²} of a row's observed mask m (0/1; past N the kernels are 0).
template <int N>
inline void mask_moments(const uint32_t* m, const double* k, const double* k1, const double* k2, double& m0, double& m1,
                         double& m2) {
  v4d a0 = {0.0, 0.0, 0.0, 0.0}, a1 = a0, a2 = a0;
  for (int c = 0; c < N; c += 4) {
    v4u mu;
    std::memcpy(&mu, m + c, sizeof mu);
    const v4d x = __builtin_convertvector((v4i)mu, v4d);
    v4d w0, w1, w2;
    load4d(k + c, w0);
    load4d(k1 + c, w1);
    load4d(k2 + c, w2);
    a0 += w0 * x;
    a1 += w1 * x;
    a2 += w2 * x;
  }
  m0 = lane_sum(a0);
  m1 = lane_sum(a1);
  m2 = lane_sum(a2);
}

// ∇C per sample at the centre cell from the row sums R_k = Σ_c k_c C_abc and R_dk = Σ_c dk_c C_abc
// (eq. 13–15 applied separably): (Σ_a dk_a Σ_b k_b R_k, Σ_a k_a Σ_b dk_b R_k, Σ_a k_a Σ_b k_b R_dk).
// The same sums as Σ K_x·C etc., in another order.
template <int N>
Eigen::Vector3d gradient_from_rows(const double* row_k, const double* row_dk, const double* k, const double* dk) {
  double gx = 0, gy = 0, gz = 0;
  for (int a = 0; a < N; ++a, row_k += N, row_dk += N) {
    double p_kk = 0, p_dkk = 0, p_kdk = 0;
    for (int b = 0; b < N; ++b) {
      p_kk += k[b] * row_k[b];
      p_dkk += dk[b] * row_k[b];
      p_kdk += k[b] * row_dk[b];
    }
    gx += dk[a] * p_kk;
    gy += k[a] * p_dkk;
    gz += k[a] * p_kdk;
  }
  return {gx, gy, gz};
}

}  // namespace forcefield::forces_detail
