// The host force path (compute_forces_from_slabs, what ForceQuery runs on CPU devices) and the
// optimised reference behind it:
//  * the slab loaders (float32 interleaved pairs and compact16 words, several slabs) give exactly
//    what compute_forces_cpu gives on the same voxels, for every fill rule, both distance
//    samplings, both Ψ shapes, both truncation modes, n = 3 … 15 and s = 1, 2;
//  * the reference itself (separable gradient, row-summed plane fit, source-list wavefront fill)
//    still computes the literal formulas of eq. 6–15 and §III-A.3: a direct transcription of them
//    (Σ K·C over n³ cells, the plane fit's normal equations cell by cell, the wavefront fill with
//    coordinates by division) agrees to rounding;
//  * the compact16 loader decodes with codec::decode_voxel16 across slab boundaries;
//  * a reused workspace gives what a fresh one gives, and allocates nothing in steady state.

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <new>
#include <random>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "forcefield/error.h"
#include "forcefield/force.h"
#include "forcefield/voxel_codec.h"

// Counting global allocation (this test binary only), for the steady-state test below. The
// replacements pair malloc with free, which GCC cannot see through once they are inlined.
namespace {
std::atomic<long> g_allocations{0};
}  // namespace
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
void* operator new(std::size_t size) {
  ++g_allocations;
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
// Every form that can reach the replaced deletes is replaced too (the nothrow and array forms:
// libstdc++'s stable_sort buffer uses new(nothrow)), so ASan sees matching pairs.
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  ++g_allocations;
  return std::malloc(size ? size : 1);
}
void* operator new[](std::size_t size) { return operator new(size); }
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept { return operator new(size, std::nothrow); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

namespace forcefield {
namespace {

// The optimised reference against the literal formulas: the same sums in another order.
constexpr double kLiteralDistanceToleranceM = 1e-12;   // d, metres
constexpr double kLiteralGradientTolerance = 1e-11;    // ‖Δ∇C‖, m/m (‖∇C‖ ≈ 1)
constexpr double kLiteralPlaneFitTolerance = 1e-9;     // ‖Δ∇C‖, m/m: a 4×4 solve amplifies rounding
constexpr double kLiteralForceCosineTolerance = 1e-12;  // 1 − cos between the force directions
constexpr double kLiteralForceRelTolerance = 1e-9;     // |Δ|F|| / |F|

// ---------------------------------------------------------------------------------------------
// Test volumes: a sphere on a plane, with noise, varied weights, random holes, an unobserved
// block (an occluded region), voxels at ±μ, and (float32 only) non-finite values with weight.
struct TestVolume {
  VolumeConfig config;
  VolumeData data;  // what the reference reads (for compact16: the decoded voxels)
};

TestVolume noisy_scene(VoxelStorage storage, uint32_t seed) {
  TestVolume v;
  v.config.dims = {37, 33, 41};  // not cubic, not a multiple of anything: axes cannot swap unseen
  v.config.voxel_size_m = 0.01;
  v.config.min_corner_m = Eigen::Vector3d(-0.2, -0.15, -0.05);
  v.config.truncation_distance_m = 0.08;
  v.config.storage = storage;
  v.data = VolumeData::box({0, 0, 0}, v.config.dims);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0), noise(-0.002, 0.002);
  const double mu = v.config.truncation_distance_m;
  const Eigen::Vector3d centre(-0.02, 0.01, 0.1);
  for (int64_t i = 0; i < v.config.dims[0]; ++i) {
    for (int64_t j = 0; j < v.config.dims[1]; ++j) {
      for (int64_t k = 0; k < v.config.dims[2]; ++k) {
        const Eigen::Vector3d p = v.config.voxel_center_m(i, j, k);
        const double sdf = std::min((p - centre).norm() - 0.07, p.z() - 0.0);
        const auto index = size_t(v.config.linear_index(i, j, k));
        float tsdf = float(std::clamp(sdf + noise(rng), -mu, mu));
        float weight = float(0.5 + 20.0 * unit(rng));
        if (unit(rng) < 0.15) weight = 0.0f;                                // random holes
        if (i >= 20 && i < 28 && j >= 5 && j < 14 && k >= 9) weight = 0.0f;  // an occluded block
        if (unit(rng) < 0.02) tsdf = float(unit(rng) < 0.5 ? mu : -mu);     // truncated voxels
        if (storage == VoxelStorage::kFloat32 && unit(rng) < 0.003) {
          tsdf = unit(rng) < 0.5 ? std::numeric_limits<float>::quiet_NaN() : std::numeric_limits<float>::infinity();
        }
        if (weight == 0.0f) tsdf = float(mu);
        v.data.tsdf_m[index] = tsdf;
        v.data.weight[index] = weight;
      }
    }
  }
  if (storage == VoxelStorage::kCompact16) {  // the reference reads what the encoding keeps
    for (size_t i = 0; i < v.data.tsdf_m.size(); ++i) {
      const uint32_t raw = codec::encode_voxel16(v.data.tsdf_m[i], v.data.weight[i], float(mu));
      codec::decode_voxel16(raw, float(mu), v.data.tsdf_m[i], v.data.weight[i]);
    }
  }
  return v;
}

// The volume in TsdfVolume's slab layout: x-planes of ny·nz voxels, planes_per_slab per slab
// (the last slab may hold fewer), each voxel as config.storage says.
struct Slabs {
  std::vector<std::vector<std::byte>> bytes;
  std::vector<const void*> pointers;
  int64_t planes_per_slab = 0;
};

Slabs to_slabs(const VolumeConfig& config, const VolumeData& data, int64_t planes_per_slab) {
  Slabs s;
  s.planes_per_slab = planes_per_slab;
  const int64_t plane_voxels = config.dims[1] * config.dims[2];
  const size_t voxel_bytes = config.storage == VoxelStorage::kCompact16 ? 4 : 8;
  const auto mu = float(config.truncation_distance_m);
  for (int64_t first = 0; first < config.dims[0]; first += planes_per_slab) {
    const int64_t planes = std::min(planes_per_slab, config.dims[0] - first);
    std::vector<std::byte> slab(size_t(planes * plane_voxels) * voxel_bytes);
    for (int64_t v = 0; v < planes * plane_voxels; ++v) {
      const size_t index = size_t(first * plane_voxels + v);
      std::byte* dst = slab.data() + size_t(v) * voxel_bytes;
      if (config.storage == VoxelStorage::kCompact16) {
        const uint32_t raw = codec::encode_voxel16(data.tsdf_m[index], data.weight[index], mu);
        std::memcpy(dst, &raw, 4);
      } else {
        std::memcpy(dst, &data.tsdf_m[index], 4);
        std::memcpy(dst + 4, &data.weight[index], 4);
      }
    }
    s.bytes.push_back(std::move(slab));
  }
  for (const auto& b : s.bytes) s.pointers.push_back(b.data());
  return s;
}

std::vector<Eigen::Vector3d> random_points(const VolumeConfig& c, int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.04, 1.04);  // a few land outside the volume
  const Eigen::Vector3d extent = c.voxel_size_m * Eigen::Vector3d(double(c.dims[0]), double(c.dims[1]), double(c.dims[2]));
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < count; ++i) p.push_back(c.min_corner_m + Eigen::Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(extent));
  return p;
}

struct ParamCase {
  std::string name;
  ForceParams params;
  int points;
};

// Every fill rule × n = 3 … 15 × s = 1, 2, each with one of the 8 (Ψ, d, truncation) combinations
// in turn, plus every combination in full at n = 5, s = 2. The brute-force wavefront fill is
// O(n⁶): fewer points at large n.
std::vector<ParamCase> param_cases() {
  std::vector<ParamCase> cases;
  const auto make = [](int n, int s, FillRule fill, int combo) {
    ForceParams p;
    p.n = n;
    p.step = s;
    p.sigma_samples = default_sigma_samples(n);
    p.fill = fill;
    p.clamp = combo & 1 ? ForceClamp::kHard : ForceClamp::kTanh;
    p.distance = combo & 2 ? DistanceSampling::kNearest : DistanceSampling::kTrilinear;
    p.truncated_as_unobserved = combo & 4 ? 1u : 0u;
    p.min_observed_fraction = combo & 4 ? 0.3 : 0.5;
    const bool wavefront = fill != FillRule::kPlaneFit;
    const int points = n <= 7 ? 120 : (wavefront && n >= 11 ? 12 : 40);
    return ParamCase{"n=" + std::to_string(n) + " s=" + std::to_string(s) + " fill=" +
                         std::to_string(int(fill)) + " combo=" + std::to_string(combo),
                     p, points};
  };
  int combo = 0;
  for (FillRule fill : {FillRule::kNearestSource, FillRule::kMinArrival, FillRule::kPlaneFit}) {
    for (int n = 3; n <= kMaxNeighbourhoodSize; n += 2) {
      for (int s : {1, 2}) cases.push_back(make(n, s, fill, combo++ % 8));
    }
    for (int c = 0; c < 8; ++c) cases.push_back(make(5, 2, fill, c));
  }
  return cases;
}

void expect_identical(const ForceResult& a, const ForceResult& b, const std::string& where) {
  EXPECT_EQ(a.status, b.status) << where;
  EXPECT_EQ(a.filled, b.filled) << where;
  EXPECT_EQ(a.observed_count, b.observed_count) << where;
  EXPECT_EQ(a.observed_fraction, b.observed_fraction) << where;
  EXPECT_EQ(a.distance_m, b.distance_m) << where;
  EXPECT_EQ(a.gradient_W, b.gradient_W) << where;
  EXPECT_EQ(a.force_W, b.force_W) << where;
}

// ---------------------------------------------------------------------------------------------
// The literal formulas, transcribed cell by cell without any reordering (this was the reference
// before the host path was optimised): gather n³ cells, threshold, complete, Σ K·C, d, Ψ.
namespace literal {

bool usable(const VolumeConfig& c, const VolumeData& d, const ForceParams& p, int64_t i, int64_t j, int64_t k,
            double& value) {
  if (i < 0 || j < 0 || k < 0 || i >= c.dims[0] || j >= c.dims[1] || k >= c.dims[2]) return false;
  const auto index = size_t(c.linear_index(i, j, k));
  const float tsdf = d.tsdf_m[index], weight = d.weight[index];
  if (!(weight > 0.0f) || !std::isfinite(tsdf)) return false;
  if (p.truncated_as_unobserved &&
      std::abs(double(tsdf)) >= c.truncation_distance_m * (1.0 - kTruncatedRelativeTolerance)) {
    return false;
  }
  value = tsdf;
  return true;
}

void wavefront(int n, double spacing, FillRule rule, std::vector<double>& v, const std::vector<uint8_t>& obs) {
  const auto coords = [n](size_t i) {
    return std::array<int, 3>{int(i / size_t(n * n)), int((i / size_t(n)) % size_t(n)), int(i % size_t(n))};
  };
  for (size_t u = 0; u < v.size(); ++u) {
    if (obs[u]) continue;
    const auto cu = coords(u);
    int best_d2 = std::numeric_limits<int>::max();
    double best_key = std::numeric_limits<double>::infinity();
    size_t best = 0;
    for (size_t o = 0; o < v.size(); ++o) {
      if (!obs[o]) continue;
      const auto co = coords(o);
      const int d2 = (cu[0] - co[0]) * (cu[0] - co[0]) + (cu[1] - co[1]) * (cu[1] - co[1]) +
                     (cu[2] - co[2]) * (cu[2] - co[2]);
      if (rule == FillRule::kNearestSource) {
        if (d2 < best_d2) best_d2 = d2, best = o;
      } else {
        const double key = v[o] + spacing * std::sqrt(double(d2));
        if (key < best_key) best_key = key, best_d2 = d2, best = o;
      }
    }
    v[u] = spacing * std::sqrt(double(best_d2)) + v[best];
  }
}

struct Result {
  ForceResult r;
  bool plane_fit = false;  // ∇C came from the plane fit (a 4×4 solve: looser tolerance)
};

Result compute(const VolumeConfig& c, const VolumeData& d, const Eigen::Vector3d& p_W, const ForceParams& p) {
  Result out;
  ForceResult& r = out.r;
  const Eigen::Vector3d u = (p_W - c.min_corner_m) / c.voxel_size_m;
  std::array<int64_t, 3> centre{};
  for (int a = 0; a < 3; ++a) {
    if (!(u[a] >= 0.0 && u[a] < double(c.dims[a]))) {
      r.status = force_status::kOutsideVolume;
      return out;
    }
    centre[a] = int64_t(std::floor(u[a]));
  }
  const int n = p.n, h = (n - 1) / 2;
  const size_t cells = size_t(n * n * n);
  std::vector<double> value(cells, 0.0);
  std::vector<uint8_t> obs(cells, 0);
  uint32_t count = 0;
  for (int a = 0, cell = 0; a < n; ++a) {
    for (int b = 0; b < n; ++b) {
      for (int cc = 0; cc < n; ++cc, ++cell) {
        double v = 0;
        if (usable(c, d, p, centre[0] + p.step * (a - h), centre[1] + p.step * (b - h), centre[2] + p.step * (cc - h),
                   v)) {
          value[size_t(cell)] = v, obs[size_t(cell)] = 1, ++count;
        }
      }
    }
  }
  r.observed_count = count;
  r.observed_fraction = double(count) / double(cells);
  if (count < min_observed_cells(p)) {
    r.status = force_status::kInsufficientlyObserved;
    return out;
  }
  const double spacing = double(p.step) * c.voxel_size_m;
  const std::vector<double> k = smoothing_kernel_1d(n, p.sigma_samples);
  const GradientKernels K = gradient_kernels_3d(n, p.sigma_samples);
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  bool have_g = false;
  if (count < cells) {
    r.filled = 1;
    bool fit_ok = false;
    if (p.fill == FillRule::kPlaneFit) {
      Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
      Eigen::Vector4d rhs = Eigen::Vector4d::Zero();
      for (int a = 0, cell = 0; a < n; ++a) {
        for (int b = 0; b < n; ++b) {
          for (int cc = 0; cc < n; ++cc, ++cell) {
            if (!obs[size_t(cell)]) continue;
            const double w = k[size_t(a)] * k[size_t(b)] * k[size_t(cc)];
            const Eigen::Vector4d x(1.0, a - h, b - h, cc - h);
            A += w * x * x.transpose();
            rhs += w * x * value[size_t(cell)];
          }
        }
      }
      // The same singularity test as the reference: a Cholesky pivot below 1e-5 of its diagonal.
      Eigen::Matrix4d L = Eigen::Matrix4d::Zero();
      fit_ok = true;
      for (int j = 0; j < 4 && fit_ok; ++j) {
        double pivot = A(j, j);
        for (int q = 0; q < j; ++q) pivot -= L(j, q) * L(j, q);
        if (!(pivot > kPlaneFitRelativePivot * A(j, j))) {
          fit_ok = false;
          break;
        }
        L(j, j) = std::sqrt(pivot);
        for (int i = j + 1; i < 4; ++i) {
          double e = A(i, j);
          for (int q = 0; q < j; ++q) e -= L(i, q) * L(j, q);
          L(i, j) = e / L(j, j);
        }
      }
      if (fit_ok) {
        const Eigen::Vector4d x = A.llt().solve(rhs);
        g = x.tail<3>() / spacing;
        have_g = true;
        out.plane_fit = true;
        for (int a = 0, cell = 0; a < n; ++a) {
          for (int b = 0; b < n; ++b) {
            for (int cc = 0; cc < n; ++cc, ++cell) {
              if (!obs[size_t(cell)]) value[size_t(cell)] = x[0] + x[1] * (a - h) + x[2] * (b - h) + x[3] * (cc - h);
            }
          }
        }
      }
    }
    if (!fit_ok) {
      wavefront(n, spacing, p.fill == FillRule::kPlaneFit ? FillRule::kNearestSource : p.fill, value, obs);
      have_g = p.fill == FillRule::kPlaneFit;  // a singular fit: no direction
    }
  }
  if (!have_g) {
    for (size_t i = 0; i < cells; ++i) g += Eigen::Vector3d(K.x[i], K.y[i], K.z[i]) * value[i];
    g /= spacing;
  }
  r.gradient_W = g;
  double dist = value[cells / 2];
  if (p.distance == DistanceSampling::kTrilinear) {
    const Eigen::Vector3d t = u - Eigen::Vector3d::Constant(0.5);
    double sum = 0.0;
    bool ok = true;
    for (int corner = 0; corner < 8 && ok; ++corner) {
      double w = 1.0;
      std::array<int64_t, 3> idx{};
      for (int a = 0; a < 3; ++a) {
        const int bit = (corner >> (2 - a)) & 1;
        const double fl = std::floor(t[a]);
        idx[a] = int64_t(fl) + bit;
        w *= bit ? t[a] - fl : 1.0 - (t[a] - fl);
      }
      if (w == 0.0) continue;
      double v = 0;
      if (!usable(c, d, p, idx[0], idx[1], idx[2], v)) ok = false;
      sum += w * v;
    }
    if (ok) {
      dist = sum;
    } else {
      r.status |= force_status::kDistanceFallback;
    }
  }
  r.distance_m = dist;
  if (!(g.norm() >= kMinGradientNorm)) {
    r.status |= force_status::kZeroGradient;
    if (dist <= 0.0) r.status |= force_status::kInsideObject;
    return out;
  }
  r.force_W = clamp_force(dist, p.clamp, p.f_max) * g.normalized();
  r.status |= force_status::kOk;
  if (dist <= 0.0) r.status |= force_status::kInsideObject;
  return out;
}

}  // namespace literal

// ---------------------------------------------------------------------------------------------

class HostPath : public testing::TestWithParam<VoxelStorage> {};

// The host path reads the slabs in place; the reference reads the same voxels from a VolumeData.
// Both run one implementation, so they must agree bit for bit, whatever the layout.
TEST_P(HostPath, SlabsGiveExactlyTheReferenceOnTheSameVoxels) {
  const TestVolume v = noisy_scene(GetParam(), 7);
  const Slabs slabs = to_slabs(v.config, v.data, 5);  // 8 slabs, the last with 2 planes
  ASSERT_EQ(slabs.pointers.size(), 8u);
  ForceWorkspace workspace;  // reused across every case, as ForceQuery does
  int ok = 0, filled = 0, statuses = 0;
  for (const ParamCase& pc : param_cases()) {
    const auto points = random_points(v.config, pc.points, uint32_t(pc.points + pc.params.n));
    std::vector<ForceResult> host(points.size());
    compute_forces_from_slabs(v.config, slabs.pointers, slabs.planes_per_slab, points, pc.params, host, workspace);
    const auto cpu = compute_forces_cpu(v.config, v.data, points, pc.params);
    for (size_t i = 0; i < points.size(); ++i) {
      expect_identical(host[i], cpu[i], pc.name + " point " + std::to_string(i));
      ok += (cpu[i].status & force_status::kOk) != 0;
      filled += cpu[i].filled != 0;
      statuses |= int(cpu[i].status);
    }
  }
  // The scene exercises what it should: forces, completed neighbourhoods and every status.
  EXPECT_GT(ok, 1000);
  EXPECT_GT(filled, 500);
  EXPECT_EQ(statuses, 63) << "status bits seen: " << statuses;
}

INSTANTIATE_TEST_SUITE_P(Layouts, HostPath, testing::Values(VoxelStorage::kFloat32, VoxelStorage::kCompact16),
                         [](const testing::TestParamInfo<VoxelStorage>& layout) {
                           return std::string(to_string(layout.param));
                         });

// The optimised reference still computes the literal formulas.
TEST(ForceReference, AgreesWithTheLiteralFormulas) {
  const TestVolume v = noisy_scene(VoxelStorage::kFloat32, 11);
  int compared = 0, fits = 0;
  for (const ParamCase& pc : param_cases()) {
    const auto points = random_points(v.config, pc.points, uint32_t(3 * pc.points + pc.params.step));
    const auto fast = compute_forces_cpu(v.config, v.data, points, pc.params);
    for (size_t i = 0; i < points.size(); ++i) {
      const literal::Result lit = literal::compute(v.config, v.data, points[i], pc.params);
      const ForceResult& a = fast[i];
      const ForceResult& b = lit.r;
      const std::string where = pc.name + " point " + std::to_string(i);
      ASSERT_EQ(a.status, b.status) << where << " |g| " << a.gradient_W.norm() << " vs " << b.gradient_W.norm();
      ASSERT_EQ(a.filled, b.filled) << where;
      ASSERT_EQ(a.observed_count, b.observed_count) << where;
      EXPECT_NEAR(a.distance_m, b.distance_m, kLiteralDistanceToleranceM) << where;
      const double g_tol = lit.plane_fit ? kLiteralPlaneFitTolerance : kLiteralGradientTolerance;
      EXPECT_LE((a.gradient_W - b.gradient_W).norm(), g_tol) << where;
      if (b.status & force_status::kOk) {
        EXPECT_GE(a.force_W.normalized().dot(b.force_W.normalized()), 1.0 - kLiteralForceCosineTolerance) << where;
        EXPECT_LE(std::abs(a.force_W.norm() - b.force_W.norm()), kLiteralForceRelTolerance * b.force_W.norm()) << where;
      } else {
        EXPECT_EQ(a.force_W, Eigen::Vector3d::Zero()) << where;
      }
      ++compared;
      fits += lit.plane_fit;
    }
  }
  EXPECT_GT(compared, 3000);
  EXPECT_GT(fits, 300);
}

// The compact16 loader on a hand-built slab pair: a ramp along z encoded with encode_voxel16, one
// voxel unobserved (raw 0), one with a tiny weight (kept observed by the codec's clamp).
TEST(HostPath, Compact16LoaderDecodesEveryVoxelAcrossSlabs) {
  VolumeConfig config;
  config.dims = {8, 6, 9};
  config.voxel_size_m = 0.01;
  config.min_corner_m = Eigen::Vector3d::Zero();
  config.truncation_distance_m = 0.05;
  config.storage = VoxelStorage::kCompact16;
  const auto mu = float(config.truncation_distance_m);
  const int64_t planes_per_slab = 3;  // slabs of 3, 3 and 2 planes
  std::vector<std::vector<uint32_t>> words;
  VolumeData decoded = VolumeData::box({0, 0, 0}, config.dims);
  for (int64_t first = 0; first < config.dims[0]; first += planes_per_slab) {
    std::vector<uint32_t>& slab = words.emplace_back();
    for (int64_t i = first; i < std::min(first + planes_per_slab, config.dims[0]); ++i) {
      for (int64_t j = 0; j < config.dims[1]; ++j) {
        for (int64_t k = 0; k < config.dims[2]; ++k) {
          float tsdf = 0.01f * float(k) - 0.03f + 0.001f * float(i);  // ramp along z, a little along x
          float weight = 1.0f + float(j);
          if (i == 3 && j == 2 && k == 4) weight = 0.0f;   // unobserved, in the second slab
          if (i == 2 && j == 3 && k == 4) weight = 1e-9f;  // rounds below binary16: clamped to 2^-14
          const uint32_t raw = codec::encode_voxel16(tsdf, weight, mu);
          slab.push_back(raw);
          const auto index = size_t(config.linear_index(i, j, k));
          codec::decode_voxel16(raw, mu, decoded.tsdf_m[index], decoded.weight[index]);
        }
      }
    }
  }
  std::vector<const void*> pointers;
  for (const auto& s : words) pointers.push_back(s.data());
  ASSERT_EQ(pointers.size(), 3u);
  EXPECT_GT(decoded.weight[size_t(config.linear_index(2, 3, 4))], 0.0f);
  EXPECT_EQ(decoded.weight[size_t(config.linear_index(3, 2, 4))], 0.0f);

  ForceParams p;
  p.n = 3;
  p.step = 1;
  p.distance = DistanceSampling::kNearest;
  ForceWorkspace workspace;
  // Every voxel centre: d (nearest) is the decoded value itself; the 3×3×3 around (2, 3, 4) spans
  // slabs 0 and 1 and holds the unobserved voxel (3, 2, 4).
  for (int64_t i = 0; i < config.dims[0]; ++i) {
    for (int64_t j = 0; j < config.dims[1]; ++j) {
      for (int64_t k = 0; k < config.dims[2]; ++k) {
        const Eigen::Vector3d pt = config.voxel_center_m(i, j, k);
        ForceResult host;
        compute_forces_from_slabs(config, pointers, planes_per_slab, std::span(&pt, 1), p, std::span(&host, 1),
                                  workspace);
        const auto index = size_t(config.linear_index(i, j, k));
        const ForceResult ref = compute_force_cpu(config, decoded, pt, p);
        expect_identical(host, ref, "voxel " + std::to_string(index));
        const bool d_read = (host.status & (force_status::kOk | force_status::kZeroGradient)) != 0;
        if (d_read && decoded.weight[index] > 0.0f) {
          EXPECT_EQ(host.distance_m, double(decoded.tsdf_m[index])) << "voxel " << index;
        }
      }
    }
  }
  const Eigen::Vector3d across = config.voxel_center_m(2, 3, 4);
  ForceResult r;
  compute_forces_from_slabs(config, pointers, planes_per_slab, std::span(&across, 1), p, std::span(&r, 1), workspace);
  EXPECT_EQ(r.observed_count, 26u);  // (3, 2, 4) is unobserved
  EXPECT_EQ(r.filled, 1u);
  ASSERT_TRUE(r.status & force_status::kOk);
  EXPECT_NEAR(r.gradient_W.z(), 1.0, 1e-3);  // the ramp: 1 m/m along z (quantised to μ/32767)
  EXPECT_NEAR(r.gradient_W.x(), 0.1, 1e-3);
  EXPECT_NEAR(r.gradient_W.y(), 0.0, 1e-3);
}

TEST(HostPath, SlabsMustCoverTheVolumeAndResultsMatchThePoints) {
  const TestVolume v = noisy_scene(VoxelStorage::kFloat32, 3);
  const Slabs slabs = to_slabs(v.config, v.data, 5);
  const auto points = random_points(v.config, 4, 1);
  ForceWorkspace workspace;
  std::vector<ForceResult> out(points.size());
  const std::vector<const void*> too_few(slabs.pointers.begin(), slabs.pointers.end() - 1);
  EXPECT_THROW(compute_forces_from_slabs(v.config, too_few, 5, points, ForceParams{}, out, workspace), Error);
  std::vector<const void*> with_null = slabs.pointers;
  with_null[2] = nullptr;
  EXPECT_THROW(compute_forces_from_slabs(v.config, with_null, 5, points, ForceParams{}, out, workspace), Error);
  std::vector<ForceResult> short_out(points.size() - 1);
  EXPECT_THROW(compute_forces_from_slabs(v.config, slabs.pointers, 5, points, ForceParams{}, short_out, workspace),
               Error);
  VolumeConfig bad_storage = v.config;
  bad_storage.storage = static_cast<VoxelStorage>(7);
  EXPECT_THROW(compute_forces_from_slabs(bad_storage, slabs.pointers, 5, points, ForceParams{}, out, workspace),
               Error);
}

// One workspace reused across changing (n, σ, rule) gives what a fresh workspace gives, run after
// run, and allocates nothing once it has seen the parameters.
TEST(HostPath, ReusedWorkspaceIsDeterministicAndAllocationFree) {
  const TestVolume v = noisy_scene(VoxelStorage::kFloat32, 5);
  const Slabs slabs = to_slabs(v.config, v.data, 6);
  const auto points = random_points(v.config, 64, 9);
  std::vector<ForceParams> sequence;
  for (int n : {15, 3, 7, 15}) {
    for (FillRule fill : {FillRule::kPlaneFit, FillRule::kMinArrival}) {
      ForceParams p;
      p.n = n;
      p.sigma_samples = n == 7 ? 1.3 : default_sigma_samples(n);
      p.fill = fill;
      sequence.push_back(p);
    }
  }
  ForceWorkspace reused;
  std::vector<ForceResult> out(points.size());
  for (int run = 0; run < 2; ++run) {
    for (const ForceParams& p : sequence) {
      compute_forces_from_slabs(v.config, slabs.pointers, slabs.planes_per_slab, points, p, out, reused);
      const auto fresh = compute_forces_from_slabs(v.config, slabs.pointers, slabs.planes_per_slab, points, p);
      for (size_t i = 0; i < points.size(); ++i) expect_identical(out[i], fresh[i], "point " + std::to_string(i));
    }
  }
  for (const FillRule fill : {FillRule::kPlaneFit, FillRule::kNearestSource}) {
    ForceParams p;
    p.n = 15;
    p.step = 2;
    p.sigma_samples = default_sigma_samples(15);
    p.fill = fill;
    compute_forces_from_slabs(v.config, slabs.pointers, slabs.planes_per_slab, points, p, out, reused);  // warm
    const long before = g_allocations.load();
    for (int q = 0; q < 5; ++q) {
      compute_forces_from_slabs(v.config, slabs.pointers, slabs.planes_per_slab, points, p, out, reused);
    }
    EXPECT_EQ(g_allocations.load() - before, 0) << "fill " << int(fill);
  }
}

}  // namespace
}  // namespace forcefield
