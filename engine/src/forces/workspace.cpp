// ForceWorkspace: the evaluator's kernels per (n, σ) and its per-neighbourhood scratch.

#include "workspace.h"

namespace forcefield {

ForceWorkspace::Impl::Impl() {
  filled.reserve(kMaxNeighbourhoodCells + forces_detail::kCellPadding);
  sources.reserve(kMaxNeighbourhoodCells);
}

void ForceWorkspace::Impl::prepare(const ForceParams& p) {
  if (p.n == n && p.sigma_samples == sigma) return;
  const std::vector<double> ks = smoothing_kernel_1d(p.n, p.sigma_samples);
  const std::vector<double> dks = derivative_kernel_1d(p.n, p.sigma_samples);
  const int h = (p.n - 1) / 2;
  k.fill(0.0), dk.fill(0.0), k1.fill(0.0), k2.fill(0.0);
  full_m0 = full_m1 = full_m2 = 0;
  for (size_t c = 0; c < size_t(p.n); ++c) {
    const double j = double(int(c) - h);
    k[c] = ks[c];
    dk[c] = dks[c];
    k1[c] = ks[c] * j;
    k2[c] = ks[c] * j * j;
    full_m0 += k[c];
    full_m1 += k1[c];
    full_m2 += k2[c];
  }
  n = p.n;
  sigma = p.sigma_samples;
}

ForceWorkspace::ForceWorkspace() : impl_(std::make_unique<Impl>()) {}
ForceWorkspace::~ForceWorkspace() = default;
ForceWorkspace::ForceWorkspace(ForceWorkspace&&) noexcept = default;
ForceWorkspace& ForceWorkspace::operator=(ForceWorkspace&&) noexcept = default;

}  // namespace forcefield
