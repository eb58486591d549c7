// Kernels of eq. 9–15: normalisation, sign, exactness on polynomials, separability.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "forcefield/error.h"
#include "forcefield/force.h"

namespace forcefield {
namespace {

constexpr double kKernelTolerance = 1e-12;  // dimensionless, double rounding of ≤ 729 terms

struct KernelCase {
  int n;
  double sigma;
};
const std::vector<KernelCase> kCases = {{3, 0.5}, {3, 2.0}, {5, default_sigma_samples(5)},
                                        {7, 1.0}, {9, 3.0}, {9, 0.3}};

double apply_1d(const std::vector<double>& kernel, double (*f)(double)) {
  const int h = int(kernel.size() - 1) / 2;
  double sum = 0;
  for (int j = -h; j <= h; ++j) sum += kernel[size_t(j + h)] * f(j);
  return sum;
}

TEST(ForceKernels, SmoothingKernelSumsToOneAndIsSymmetric) {
  for (const auto& [n, sigma] : kCases) {
    const auto k = smoothing_kernel_1d(n, sigma);
    ASSERT_EQ(k.size(), size_t(n));
    double sum = 0;
    for (double v : k) sum += v;
    EXPECT_NEAR(sum, 1.0, kKernelTolerance) << "n=" << n << " σ=" << sigma;
    for (int i = 0; i < n; ++i) EXPECT_DOUBLE_EQ(k[size_t(i)], k[size_t(n - 1 - i)]);
  }
}

TEST(ForceKernels, DerivativeOfRampConstantAndQuadratic) {
  for (const auto& [n, sigma] : kCases) {
    const auto dk = derivative_kernel_1d(n, sigma);
    SCOPED_TRACE("n=" + std::to_string(n) + " sigma=" + std::to_string(sigma));
    EXPECT_NEAR(apply_1d(dk, [](double t) { return t; }), 1.0, kKernelTolerance);  // unit ramp
    EXPECT_NEAR(apply_1d(dk, [](double t) { return -3.0 * t + 7.0; }), -3.0, kKernelTolerance);
    EXPECT_NEAR(apply_1d(dk, [](double) { return 4.2; }), 0.0, kKernelTolerance);  // constant
    // f = 2t² − 0.5t + 1: the symmetric part drops out, f'(0) = −0.5 remains.
    EXPECT_NEAR(apply_1d(dk, [](double t) { return 2 * t * t - 0.5 * t + 1; }), -0.5, kKernelTolerance);
  }
}

TEST(ForceKernels, DerivativeKernelIsTheFlippedSampledGaussianDerivative) {
  // eq. 8 convolves with dG/dt (eq. 10); as correlation weights that is dG/dt(−j) ∝ +j·G(j).
  const int n = 7;
  const double sigma = 1.3;
  const auto dk = derivative_kernel_1d(n, sigma);
  const auto dG = [sigma](double t) {
    return -t / (std::sqrt(2 * std::numbers::pi) * sigma * sigma * sigma) * std::exp(-t * t / (2 * sigma * sigma));
  };
  const double eta = dk[size_t(n - 1)] / dG(-3.0);  // one common normalisation η > 0
  EXPECT_GT(eta, 0.0);
  for (int j = -3; j <= 3; ++j) EXPECT_NEAR(dk[size_t(j + 3)], eta * dG(-double(j)), kKernelTolerance);
}

TEST(ForceKernels, SizeThreeDerivativeIsTheCentralDifference) {
  for (double sigma : {0.2, 0.5, 5.0}) {
    const auto dk = derivative_kernel_1d(3, sigma);
    EXPECT_NEAR(dk[0], -0.5, kKernelTolerance);
    EXPECT_NEAR(dk[1], 0.0, kKernelTolerance);
    EXPECT_NEAR(dk[2], 0.5, kKernelTolerance);
  }
}

TEST(ForceKernels, ThreeDKernelsAreSeparableKroneckerProducts) {
  const int n = 5;
  const double sigma = 0.9;
  const auto k = smoothing_kernel_1d(n, sigma);
  const auto dk = derivative_kernel_1d(n, sigma);
  const GradientKernels K = gradient_kernels_3d(n, sigma);
  ASSERT_EQ(K.n, n);
  ASSERT_EQ(K.x.size(), size_t(n * n * n));
  for (size_t a = 0; a < size_t(n); ++a) {
    for (size_t b = 0; b < size_t(n); ++b) {
      for (size_t c = 0; c < size_t(n); ++c) {
        const size_t i = (a * n + b) * n + c;           // documented order: z offset fastest
        EXPECT_DOUBLE_EQ(K.x[i], dk[a] * k[b] * k[c]);  // eq. 13
        EXPECT_DOUBLE_EQ(K.y[i], k[a] * dk[b] * k[c]);  // eq. 14
        EXPECT_DOUBLE_EQ(K.z[i], k[a] * k[b] * dk[c]);  // eq. 15
      }
    }
  }
}

// Σ K[i]·f(offset_i) over the cube of offsets −h … h.
Eigen::Vector3d apply_3d(const GradientKernels& K, const auto& f) {
  const int h = (K.n - 1) / 2;
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  size_t i = 0;
  for (int a = -h; a <= h; ++a) {
    for (int b = -h; b <= h; ++b) {
      for (int c = -h; c <= h; ++c, ++i) {
        const double v = f(double(a), double(b), double(c));
        g += Eigen::Vector3d(K.x[i], K.y[i], K.z[i]) * v;
      }
    }
  }
  return g;
}

TEST(ForceKernels, EachThreeDKernelDifferentiatesAlongItsAxisOnly) {
  for (const auto& [n, sigma] : kCases) {
    const GradientKernels K = gradient_kernels_3d(n, sigma);
    SCOPED_TRACE("n=" + std::to_string(n));
    const auto x = apply_3d(K, [](double a, double, double) { return a; });
    const auto y = apply_3d(K, [](double, double b, double) { return b; });
    const auto z = apply_3d(K, [](double, double, double c) { return c; });
    EXPECT_LT((x - Eigen::Vector3d::UnitX()).norm(), kKernelTolerance);
    EXPECT_LT((y - Eigen::Vector3d::UnitY()).norm(), kKernelTolerance);
    EXPECT_LT((z - Eigen::Vector3d::UnitZ()).norm(), kKernelTolerance);
    // Any quadratic field gives its exact gradient at the centre (odd moments vanish).
    const auto q = apply_3d(K, [](double a, double b, double c) {
      return 0.3 * a - 1.2 * b + 2.0 * c + a * a - 0.7 * b * c + 0.4 * a * c + 3 * c * c + 5;
    });
    EXPECT_LT((q - Eigen::Vector3d(0.3, -1.2, 2.0)).norm(), kKernelTolerance);
  }
}

TEST(ForceKernels, InvalidSizesAndSigmasThrow) {
  for (int n : {-1, 0, 1, 2, 4, kMaxNeighbourhoodSize + 2}) {
    try {
      smoothing_kernel_1d(n, 1.0);
      ADD_FAILURE() << "n=" << n << " accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      EXPECT_NE(std::string(e.what()).find("n"), std::string::npos);
    }
  }
  for (double sigma : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    EXPECT_THROW(derivative_kernel_1d(3, sigma), Error);
    EXPECT_THROW(gradient_kernels_3d(3, sigma), Error);
  }
}

}  // namespace
}  // namespace forcefield
