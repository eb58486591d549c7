// §III-A.3 wavefront fill of an n³ neighbourhood (both distance rules), the optimised search:
// a √ table, distance shells for the nearest source, a source list for the first arrival.

#include "wavefront_fill.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <mutex>
#include <utility>

#include "check.h"

namespace forcefield::forces_detail {
namespace {

// Squared sample distances in an n³ neighbourhood stay below 3·14² + 1.
constexpr int kMaxSquaredSampleDistance = 3 * (kMaxNeighbourhoodSize - 1) * (kMaxNeighbourhoodSize - 1);

// sqrt of every squared sample distance, so the wavefront fill takes no sqrt per pair
// (std::sqrt is correctly rounded: the table holds exactly what the loop would compute).
const std::array<double, kMaxSquaredSampleDistance + 1>& sqrt_table() {
  static const auto table = [] {
    std::array<double, kMaxSquaredSampleDistance + 1> t{};
    for (size_t i = 0; i < t.size(); ++i) t[i] = std::sqrt(double(i));
    return t;
  }();
  return table;
}

// Every offset (da, db, dc) between two cells of an n³ neighbourhood, grouped in shells of equal
// squared length d² (ascending): the wavefront fill visits the sources around a cell nearest
// first. Built once per n.
struct OffsetShells {
  struct Offset {
    int8_t a, b, c;
  };
  std::vector<Offset> offsets;        // ordered by d²
  std::vector<uint32_t> shell_begin;  // shell i: offsets [shell_begin[i], shell_begin[i + 1])
  std::vector<int32_t> shell_d2;
};

const OffsetShells& offset_shells(int n) {
  static std::array<std::once_flag, kMaxNeighbourhoodSize + 1> once;
  static std::array<OffsetShells, kMaxNeighbourhoodSize + 1> tables;
  std::call_once(once[size_t(n)], [n] {
    OffsetShells& t = tables[size_t(n)];
    std::vector<std::pair<int, OffsetShells::Offset>> all;
    for (int a = -(n - 1); a <= n - 1; ++a) {
      for (int b = -(n - 1); b <= n - 1; ++b) {
        for (int c = -(n - 1); c <= n - 1; ++c) {
          all.push_back({a * a + b * b + c * c, {int8_t(a), int8_t(b), int8_t(c)}});
        }
      }
    }
    std::stable_sort(all.begin(), all.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
    for (size_t i = 0; i < all.size(); ++i) {
      if (i == 0 || all[i].first != all[i - 1].first) {
        t.shell_begin.push_back(uint32_t(i));
        t.shell_d2.push_back(all[i].first);
      }
      t.offsets.push_back(all[i].second);
    }
    t.shell_begin.push_back(uint32_t(all.size()));
  });
  return tables[size_t(n)];
}

}  // namespace

// §III-A.3 wavefront fill; see wavefront_fill(). Both rules pick the source the paper's brute
// force over every (unobserved, observed) pair picks, and fill spacing·√d² + C(source) (√ from a
// table, bit-identical to std::sqrt):
//  * nearest source: the sources around each unobserved cell are visited in shells of increasing
//    distance; the first shell holding an observed cell wins, and within it the lowest index —
//    the brute force's tie rule. Usually the first shell or two: ≈ 100× faster at n = 15.
//  * min arrival (least C(o) + spacing·√d², ties to the lowest index): brute force over the list
//    of observed cells in ascending index with a strict '<'. A distance-ordered search cannot
//    stop early here, since a far source with a low value can still win.
template <typename Mask>
void wavefront_fill_impl(int n, double spacing_m, FillRule rule, std::span<double> values_m,
                         std::span<const Mask> observed, std::vector<Source3>& sources) {
  sources.clear();
  for (size_t i = 0, a = 0; a < size_t(n); ++a) {
    for (size_t b = 0; b < size_t(n); ++b) {
      for (size_t c = 0; c < size_t(n); ++c, ++i) {
        if (observed[i]) sources.push_back({int16_t(a), int16_t(b), int16_t(c), uint16_t(i)});
      }
    }
  }
  if (sources.empty()) invalid("wavefront_fill: no observed cell to fill from");
  const auto& root = sqrt_table();
  const OffsetShells& shells = offset_shells(n);
  for (size_t u = 0, ua = 0; ua < size_t(n); ++ua) {
    for (size_t ub = 0; ub < size_t(n); ++ub) {
      for (size_t uc = 0; uc < size_t(n); ++uc, ++u) {
        if (observed[u]) continue;
        int best_d2 = 0;
        size_t best = std::numeric_limits<size_t>::max();
        if (rule == FillRule::kNearestSource) {
          for (size_t shell = 0; best == std::numeric_limits<size_t>::max(); ++shell) {
            // (a source exists, so some shell holds one before the offsets run out)
            for (uint32_t i = shells.shell_begin[shell]; i < shells.shell_begin[shell + 1]; ++i) {
              const OffsetShells::Offset& off = shells.offsets[i];
              const int a = int(ua) + off.a, b = int(ub) + off.b, c = int(uc) + off.c;
              if (a < 0 || b < 0 || c < 0 || a >= n || b >= n || c >= n) continue;
              const size_t o = (size_t(a) * size_t(n) + size_t(b)) * size_t(n) + size_t(c);
              if (observed[o] && o < best) best = o, best_d2 = shells.shell_d2[shell];
            }
          }
        } else {
          double best_key = std::numeric_limits<double>::infinity();
          for (const Source3& o : sources) {
            const int dx = int(ua) - o.a, dy = int(ub) - o.b, dz = int(uc) - o.c;
            const int d2 = dx * dx + dy * dy + dz * dz;  // squared distance in samples, exact
            const double key = values_m[o.index] + spacing_m * root[size_t(d2)];
            if (key < best_key) best_key = key, best_d2 = d2, best = o.index;
          }
        }
        values_m[u] = spacing_m * root[size_t(best_d2)] + values_m[best];
      }
    }
  }
}

template void wavefront_fill_impl<uint8_t>(int, double, FillRule, std::span<double>, std::span<const uint8_t>,
                                           std::vector<Source3>&);
template void wavefront_fill_impl<uint32_t>(int, double, FillRule, std::span<double>, std::span<const uint32_t>,
                                            std::vector<Source3>&);

}  // namespace forcefield::forces_detail

namespace forcefield {

using forces_detail::invalid;
using forces_detail::str;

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
  std::vector<forces_detail::Source3> sources;
  sources.reserve(cells);
  forces_detail::wavefront_fill_impl<uint8_t>(n, spacing_m, rule, values_m, observed, sources);
}

}  // namespace forcefield
