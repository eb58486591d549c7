#pragma once
// Private: the optimised §III-A.3 wavefront fill shared by the public wavefront_fill() and the
// evaluator (which passes its 0/1 uint32 mask and reuses a source list from its workspace).
#include <cstdint>
#include <span>
#include <vector>

#include "forcefield/force.h"

namespace forcefield::forces_detail {

struct Source3 {  // an observed cell: coordinates in samples and linear index
  int16_t a, b, c;
  uint16_t index;
};

/// wavefront_fill() without the argument checks: rule is kNearestSource or kMinArrival, the
/// spans hold n³ cells; `sources` is scratch. Throws when no cell is observed. Instantiated for
/// uint8_t and uint32_t masks.
template <typename Mask>
void wavefront_fill_impl(int n, double spacing_m, FillRule rule, std::span<double> values_m,
                         std::span<const Mask> observed, std::vector<Source3>& sources);

}  // namespace forcefield::forces_detail
