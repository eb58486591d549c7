// Gaussian smoothing and derivative kernels, 1-D (eq. 9–12) and 3-D (eq. 13–15).

#include <cmath>
#include <string>

#include "forcefield/error.h"
#include "forcefield/force.h"

namespace forcefield {
namespace {

void check_kernel_args(int n, double sigma_samples) {
  if (n < 3 || n % 2 == 0 || n > kMaxNeighbourhoodSize) {
    throw Error(ErrorCode::kInvalidArgument, "kernel size n must be odd and in [3, " +
                                                 std::to_string(kMaxNeighbourhoodSize) + "], got " + std::to_string(n));
  }
  if (!std::isfinite(sigma_samples) || sigma_samples <= 0) {
    throw Error(ErrorCode::kInvalidArgument,
                "sigma_samples must be finite and > 0, got " + std::to_string(sigma_samples));
  }
}

// eq. 9 without its constant factor 1/(√(2π)σ), which every normalisation below cancels.
double gaussian(double t, double sigma) { return std::exp(-t * t / (2.0 * sigma * sigma)); }

}  // namespace

std::vector<double> smoothing_kernel_1d(int n, double sigma_samples) {
  check_kernel_args(n, sigma_samples);
  const int h = (n - 1) / 2;
  std::vector<double> k(static_cast<size_t>(n));
  double sum = 0.0;
  for (int j = -h; j <= h; ++j) sum += gaussian(j, sigma_samples);
  // eq. 11 with η = 1 / Σ G: the weights sum to 1.
  for (int j = -h; j <= h; ++j) k[static_cast<size_t>(j + h)] = gaussian(j, sigma_samples) / sum;
  return k;
}

std::vector<double> derivative_kernel_1d(int n, double sigma_samples) {
  check_kernel_args(n, sigma_samples);
  const int h = (n - 1) / 2;
  // eq. 8 is a convolution, (C * dG)(0) = Σ_j C(j)·dG/dt(−j), and dG/dt(−j) ∝ +j·G(j) (eq. 10).
  // As correlation weights dk_j ∝ j·G(j); eq. 12's η is chosen so that Σ_j dk_j·j = 1 (a unit
  // ramp returns +1). A sum-to-1 η is impossible: Σ_j dk_j = 0 for the antisymmetric kernel.
  double second_moment = 0.0;
  for (int j = -h; j <= h; ++j) second_moment += double(j) * double(j) * gaussian(j, sigma_samples);
  std::vector<double> dk(static_cast<size_t>(n));
  for (int j = -h; j <= h; ++j) {
    dk[static_cast<size_t>(j + h)] = double(j) * gaussian(j, sigma_samples) / second_moment;
  }
  return dk;
}

GradientKernels gradient_kernels_3d(int n, double sigma_samples) {
  const std::vector<double> k = smoothing_kernel_1d(n, sigma_samples);
  const std::vector<double> dk = derivative_kernel_1d(n, sigma_samples);
  GradientKernels K;
  K.n = n;
  const size_t cells = static_cast<size_t>(n) * n * n;
  K.x.resize(cells);
  K.y.resize(cells);
  K.z.resize(cells);
  for (size_t a = 0; a < size_t(n); ++a) {
    for (size_t b = 0; b < size_t(n); ++b) {
      for (size_t c = 0; c < size_t(n); ++c) {
        const size_t i = (a * size_t(n) + b) * size_t(n) + c;
        K.x[i] = dk[a] * k[b] * k[c];  // eq. 13: (dk_x ⊗ k_y) ⊗ k_z
        K.y[i] = k[a] * dk[b] * k[c];  // eq. 14: (dk_y ⊗ k_x) ⊗ k_z, laid out on (x, y, z)
        K.z[i] = k[a] * k[b] * dk[c];  // eq. 15: (dk_z ⊗ k_x) ⊗ k_y, laid out on (x, y, z)
      }
    }
  }
  return K;
}

}  // namespace forcefield
