// Force at control points (paper §III-A.3 and §III-B, eq. 6–8): gather the n³ neighbourhood with
// step s, complete its unobserved cells (wavefront fill or plane fit), take ∇C (convolution with
// K_x, K_y, K_z, or the plane's slope), read d, apply Ψ. docs/forces.md explains each choice.

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "forcefield/error.h"
#include "forcefield/force.h"
#include "forcefield/voxel_codec.h"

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

// ---------------------------------------------------------------------------------------------
// The evaluator. One implementation serves compute_forces_cpu (a VolumeData) and the host path
// (slabs in either voxel layout); a Source hides where voxels come from:
//   Source::Plane plane(i)                        the x-plane i (bounds checked by the caller)
//   void read(const Plane&, v, tsdf_m, weight)    voxel v = j·nz + k of that plane
// The math is the reference's (double precision, §III-A.3, eq. 6–15); sums are ordered for speed:
// the gradient uses the separability of K_x = dk ⊗ k ⊗ k (eq. 13–15) and the plane fit sums its
// moments row by row. Every per-point buffer lives in the ForceWorkspace: no allocation per point.

// Reads voxels of a VolumeData that covers the whole volume.
struct VolumeDataSource {
  const float* tsdf_m;
  const float* weight;
  int64_t plane_voxels;
  struct Plane {
    const float* tsdf_m;
    const float* weight;
  };
  Plane plane(int64_t i) const { return {tsdf_m + i * plane_voxels, weight + i * plane_voxels}; }
  static void read(const Plane& p, int64_t v, float& tsdf, float& w) {
    tsdf = p.tsdf_m[v];
    w = p.weight[v];
  }
};

// VoxelStorage::kFloat32: interleaved (tsdf_m, weight) floats.
struct Float32Voxels {
  static constexpr int64_t kBytes = 2 * sizeof(float);
  static void load(const std::byte* p, float& tsdf, float& w) {
    std::memcpy(&tsdf, p, sizeof(float));
    std::memcpy(&w, p + sizeof(float), sizeof(float));
  }
};

// VoxelStorage::kCompact16: one uint32 per voxel (forcefield/voxel_codec.h).
struct Compact16Voxels {
  static constexpr int64_t kBytes = sizeof(uint32_t);
  float mu_m;
  float scale;  // mu_m / 32767 in float, as decode_tsdf16 computes it
  explicit Compact16Voxels(float mu) : mu_m(mu), scale(mu / codec::kSnorm16Max) {}
  void load(const std::byte* p, float& tsdf, float& w) const {
    uint32_t raw;
    std::memcpy(&raw, p, sizeof raw);
    codec::decode_voxel16(raw, mu_m, tsdf, w);
  }
};

// Reads voxels straight from the slabs of a volume in host-visible memory, through one of the
// voxel loaders above: the only place that knows the layout.
template <typename Voxels>
struct SlabSource {
  std::span<const void* const> slabs;
  int64_t planes_per_slab;
  int64_t plane_voxels;
  Voxels voxels;
  struct Plane {
    const std::byte* base;
  };
  Plane plane(int64_t i) const {
    const int64_t slab = i / planes_per_slab;  // once per plane, not per voxel
    const auto* base = static_cast<const std::byte*>(slabs[static_cast<size_t>(slab)]);
    return {base + (i - slab * planes_per_slab) * plane_voxels * Voxels::kBytes};
  }
  void read(const Plane& p, int64_t v, float& tsdf, float& w) const { voxels.load(p.base + v * Voxels::kBytes, tsdf, w); }
};

// A voxel's value is usable when it was observed (weight > 0) with a finite tsdf and, if asked,
// is not truncated at ±μ (|tsdf| ≥ μ(1 − kTruncatedRelativeTolerance) in double). In float this
// is exactly weight > 0 && |tsdf| < limit, with limit = +∞ (rejects ∞ and NaN) or the smallest
// float ≥ the double threshold (so the comparison agrees with the double one for every float).
float usable_limit(double truncated_at_m, bool truncated_unobserved) {
  if (!truncated_unobserved) return std::numeric_limits<float>::infinity();
  float limit = static_cast<float>(truncated_at_m);
  if (double(limit) < truncated_at_m) limit = std::nextafter(limit, std::numeric_limits<float>::infinity());
  return limit;
}

inline bool usable_voxel(float tsdf_m, float weight, float limit) {
  return (weight > 0.0f) & (std::abs(tsdf_m) < limit);
}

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
  std::vector<Offset> offsets;     // ordered by d²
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

struct Source3 {  // an observed cell: coordinates in samples and linear index
  int16_t a, b, c;
  uint16_t index;
};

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

// Short vectors (GCC/Clang vector extensions: SSE2 on x86-64, NEON on arm64, scalar code
// elsewhere). Every operation on them is an element-wise IEEE operation, so results do not depend
// on the instruction set: the sums below have one fixed order.
using v4d = double __attribute__((vector_size(32)));
using v4f = float __attribute__((vector_size(16)));
using v4i = int32_t __attribute__((vector_size(16)));
using v4u = uint32_t __attribute__((vector_size(16)));

// Room after the last cell for the 4-wide stores of a row's last group.
constexpr size_t kCellPadding = 4;

}  // namespace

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
  alignas(64) std::array<float, kMaxNeighbourhoodCells + kCellPadding> value{};
  alignas(64) std::array<uint32_t, kMaxNeighbourhoodCells + kCellPadding> observed{};  // 1 = observed
  std::array<uint8_t, kMaxNeighbourhoodSize * kMaxNeighbourhoodSize> row_count{};
  std::array<double, kMaxNeighbourhoodSize * kMaxNeighbourhoodSize> row_k{}, row_dk{};
  // The wavefront fill's double copy and source list.
  std::vector<double> filled;
  std::vector<Source3> sources;

  Impl() {
    filled.reserve(kMaxNeighbourhoodCells + kCellPadding);
    sources.reserve(kMaxNeighbourhoodCells);
  }

  void prepare(const ForceParams& p) {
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
};

ForceWorkspace::ForceWorkspace() : impl_(std::make_unique<Impl>()) {}
ForceWorkspace::~ForceWorkspace() = default;
ForceWorkspace::ForceWorkspace(ForceWorkspace&&) noexcept = default;
ForceWorkspace& ForceWorkspace::operator=(ForceWorkspace&&) noexcept = default;

namespace {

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
inline void mask_moments(const uint32_t* m, const double* k, const double* k1, const double* k2, double& m0,
                         double& m1, double& m2) {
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
                            params.truncated_as_unobserved != 0)) {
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
    double centre_value = ws_.value[centre_cell];  // after completion, below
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
        if (plane_fit(g_per_sample, c0)) {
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
    // eq. 6: F = Ψ(∇C / (d ‖∇C‖)); at or inside a surface (d ≤ 0) push out at F_max.
    r.force_W = clamp_force(d_m, params_.clamp, params_.f_max) * g_hat;
    r.status |= force_status::kOk;
    if (d_m <= 0.0) r.status |= force_status::kInsideObject;
    return r;
  }

 private:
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
          count = gather_row(src, plane, row_start[b], s, limit, row_value, row_observed, ws_.row_k[row],
                             ws_.row_dk[row]);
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
    for (int g = 0; g < kGroups; ++g) {
      v4f t, w;
      load4(src, plane, v, s, 4 * g, t, w);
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

  // Cells c0 … c0 + 3 of a row (clamped to the last cell) as a tsdf vector and a weight vector.
  template <typename Source>
  static void load4(const Source& src, const typename Source::Plane& plane, int64_t v, int64_t s, int c0, v4f& t,
                    v4f& w) {
    if constexpr (std::is_same_v<Source, SlabSource<Float32Voxels>>) {
      // Interleaved pairs: two 8-byte loads per half, then split tsdf and weight lanes.
      double lo[2], hi[2];  // bit containers for (tsdf, weight) pairs
      const std::byte* base = plane.base;
      std::memcpy(&lo[0], base + (v + std::min(c0 + 0, N - 1) * s) * 8, 8);
      std::memcpy(&lo[1], base + (v + std::min(c0 + 1, N - 1) * s) * 8, 8);
      std::memcpy(&hi[0], base + (v + std::min(c0 + 2, N - 1) * s) * 8, 8);
      std::memcpy(&hi[1], base + (v + std::min(c0 + 3, N - 1) * s) * 8, 8);
      v4f a, b;
      std::memcpy(&a, lo, sizeof a);
      std::memcpy(&b, hi, sizeof b);
      t = __builtin_shufflevector(a, b, 0, 2, 4, 6);
      w = __builtin_shufflevector(a, b, 1, 3, 5, 7);
    } else if constexpr (std::is_same_v<Source, SlabSource<Compact16Voxels>>) {
      // codec::decode_voxel16 on four words at once, the same integer and float steps; an
      // unobserved voxel's tsdf is not set to μ here (its weight 0 makes it unusable anyway).
      v4u raw;
      for (int l = 0; l < 4; ++l) std::memcpy(&raw[l], plane.base + (v + std::min(c0 + l, N - 1) * s) * 4, 4);
      const v4u h = raw >> 16;
      const v4u weight_bits = ((h + (112u << 10)) << 13) & (v4u)(h != 0u);
      std::memcpy(&w, &weight_bits, sizeof w);
      const v4i q = (v4i)(raw << 16) >> 16;  // the low half, sign-extended
      t = __builtin_convertvector(q, v4f) * src.voxels.scale;
    } else {
      for (int l = 0; l < 4; ++l) {
        float tsdf_m, weight;
        src.read(plane, v + std::min(c0 + l, N - 1) * s, tsdf_m, weight);
        t[l] = tsdf_m;
        w[l] = weight;
      }
    }
  }

  // FillRule::kPlaneFit: minimise Σ_observed w_i (C_i − c₀ − g·x_i)², w_i = k_a k_b k_c, x_i the
  // cell offset in samples, by Cholesky of the 4×4 normal equations. The moments are summed along
  // each row first (Σ_c k_c·{1, c, c²} over the observed cells — a complete row's are fixed —
  // and Σ_c k_c·{1, c}·C; unobserved cells hold 0), then over the rows. False when the normal
  // matrix is singular (coplanar observed cells). Gives the slope per sample and c₀, the plane's
  // value at the centre.
  bool plane_fit(Eigen::Vector3d& g_per_sample, double& c0) const {
    const double* k = ws_.k.data();
    const double* k1 = ws_.k1.data();
    const double* k2 = ws_.k2.data();
    double A[4][4] = {}, rhs[4] = {};
    const float* v = ws_.value.data();
    const uint32_t* m = ws_.observed.data();
    for (int a = 0; a < N; ++a) {
      const double x1 = double(a - kH);
      for (int b = 0; b < N; ++b, v += N, m += N) {
        const size_t row = size_t(a * N + b);
        const uint32_t count = ws_.row_count[row];
        if (count == 0) continue;
        const double x2 = double(b - kH);
        const double v0 = ws_.row_k[row];    // Σ_c k_c·C
        const double v1 = row_sum<N>(v, k1);  // Σ_c k_c·c·C
        double m0 = ws_.full_m0, m1 = ws_.full_m1, m2 = ws_.full_m2;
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

  const VolumeConfig& config_;
  const ForceParams& params_;
  ForceWorkspace::Impl& ws_;
  uint32_t min_cells_;
  float limit_;
};

void check_points(std::span<const Eigen::Vector3d> p_cp_W) {
  if (p_cp_W.size() > kMaxControlPoints) {
    invalid(str(p_cp_W.size()) + " control points exceed kMaxControlPoints = " + str(kMaxControlPoints));
  }
  for (size_t i = 0; i < p_cp_W.size(); ++i) {
    if (!p_cp_W[i].allFinite()) invalid("control point " + str(i) + " is not finite");
  }
}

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
  std::vector<Source3> sources;
  sources.reserve(cells);
  wavefront_fill_impl<uint8_t>(n, spacing_m, rule, values_m, observed, sources);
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
  check_points(p_cp_W);
  const VolumeDataSource source{data.tsdf_m.data(), data.weight.data(), config.dims[1] * config.dims[2]};
  ForceWorkspace workspace;
  std::vector<ForceResult> results(p_cp_W.size());
  evaluate_all(config, source, p_cp_W, params, results, workspace.impl());
  return results;
}

void compute_forces_from_slabs(const VolumeConfig& config, std::span<const void* const> slabs,
                               int64_t planes_per_slab, std::span<const Eigen::Vector3d> p_cp_W,
                               const ForceParams& params, std::span<ForceResult> out,
                               ForceWorkspace& workspace) {
  validate(params);
  validate(config);
  if (planes_per_slab <= 0 || static_cast<int64_t>(slabs.size()) * planes_per_slab < config.dims[0]) {
    invalid("compute_forces_from_slabs: the slabs do not cover the volume");
  }
  for (int64_t s = 0; s * planes_per_slab < config.dims[0]; ++s) {
    if (slabs[size_t(s)] == nullptr) invalid("compute_forces_from_slabs: slab " + str(s) + " is null");
  }
  check_points(p_cp_W);
  if (out.size() != p_cp_W.size()) {
    invalid("compute_forces_from_slabs: " + str(out.size()) + " results for " + str(p_cp_W.size()) + " points");
  }
  const int64_t plane_voxels = config.dims[1] * config.dims[2];
  switch (config.storage) {
    case VoxelStorage::kFloat32:
      evaluate_all(config, SlabSource<Float32Voxels>{slabs, planes_per_slab, plane_voxels, {}}, p_cp_W, params, out,
                   workspace.impl());
      return;
    case VoxelStorage::kCompact16:
      evaluate_all(config,
                   SlabSource<Compact16Voxels>{slabs, planes_per_slab, plane_voxels,
                                               Compact16Voxels(static_cast<float>(config.truncation_distance_m))},
                   p_cp_W, params, out, workspace.impl());
      return;
  }
  invalid("compute_forces_from_slabs: unknown voxel storage " + str(static_cast<uint32_t>(config.storage)));
}

std::vector<ForceResult> compute_forces_from_slabs(const VolumeConfig& config, std::span<const void* const> slabs,
                                                   int64_t planes_per_slab, std::span<const Eigen::Vector3d> p_cp_W,
                                                   const ForceParams& params) {
  ForceWorkspace workspace;
  std::vector<ForceResult> results(p_cp_W.size());
  compute_forces_from_slabs(config, slabs, planes_per_slab, p_cp_W, params, results, workspace);
  return results;
}

}  // namespace forcefield
