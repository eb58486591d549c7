#pragma once
// Private: what a ForceWorkspace holds — the 1-D kernels of the last (n, σ) and the scratch of one
// neighbourhood — so that the optimised evaluator allocates nothing per point or per call.
#include <array>
#include <cstdint>
#include <vector>

#include "forcefield/force.h"
#include "row_sums.h"
#include "wavefront_fill.h"

namespace forcefield {

struct ForceWorkspace::Impl {
  // 1-D kernels for (n, sigma): k (eq. 11), dk (eq. 12), and k·j, k·j² (j = offset in samples)
  // for the plane fit's moments; full_m* = Σ_j k_j·{1, j, j²}, the moments of a complete row.
  // Padded with zeros to a multiple of 4 for the 4-wide row sums.
  int n = 0;
  double sigma = 0.0;
  alignas(32) std::array<double, kMaxNeighbourhoodSize + 1> k{}, dk{}, k1{}, k2{};
  double full_m0 = 0, full_m1 = 0, full_m2 = 0;

  // One neighbourhood: the gathered tsdf (floats, exact; 0 where unobserved), the observed mask,
  // and per row (a, b): observed cells and the row sums Σ_c k_c·C, Σ_c dk_c·C.
  alignas(64) std::array<float, kMaxNeighbourhoodCells + forces_detail::kCellPadding> value{};
  alignas(64) std::array<uint32_t, kMaxNeighbourhoodCells + forces_detail::kCellPadding> observed{};  // 1 = observed
  std::array<uint8_t, kMaxNeighbourhoodSize * kMaxNeighbourhoodSize> row_count{};
  std::array<double, kMaxNeighbourhoodSize * kMaxNeighbourhoodSize> row_k{}, row_dk{};
  // The wavefront fill's double copy and source list.
  std::vector<double> filled;
  std::vector<forces_detail::Source3> sources;

  Impl();
  /// Fills the kernels for (p.n, p.sigma_samples) unless they already are (p is validated).
  void prepare(const ForceParams& p);
};

}  // namespace forcefield
