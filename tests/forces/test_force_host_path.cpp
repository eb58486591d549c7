// The host force path (compute_forces_from_slabs, what ForceQuery runs on CPU devices) and the
// optimised evaluator behind it (compute_forces_cpu over a VolumeData), against CpuForceQuery,
// the literal reference (forcefield/cpu_force_query.h):
//  * the slab loaders (float32 interleaved pairs and compact16 words, several slabs) give exactly
//    what compute_forces_cpu gives on the same voxels, bit for bit, and agree with the literal
//    reference to rounding, for every fill rule, both distance samplings, both Ψ shapes, both
//    truncation modes, n = 3 … 15 and s = 1, 2;
//  * the optimised evaluator (separable gradient, row-summed plane fit, source-list wavefront
//    fill) still computes the literal formulas of eq. 6–15 and §III-A.3: CpuForceQuery's direct
//    transcription (Σ K·C over n³ cells, the plane fit's normal equations cell by cell, the
//    wavefront fill by brute force with coordinates by division) agrees to rounding;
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

#include <Eigen/Core>

#include "force_parity.h"
#include "forcefield/cpu_force_query.h"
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

// The optimised paths against the literal reference: the same sums in another order, within the
// tolerances of force_parity.h (|Δd| ≤ 1e-12 m, ‖Δ∇C‖ ≤ 1e-11 m/m or 1e-9 m/m through the plane
// fit, 1 − cos ≤ 1e-12, |Δ|F||/|F| ≤ 1e-9; status, fill flag and observed count identical).
using parity::expect_matches_literal;
using parity::through_plane_fit;

// ---------------------------------------------------------------------------------------------
// Test volumes: a sphere on a plane, with noise, varied weights, random holes, an unobserved
// block (an occluded region), voxels at ±μ, and (float32 only) non-finite values with weight.
struct TestVolume {
  VolumeConfig config;
  VolumeData data;  // what compute_forces_cpu and CpuForceQuery read (for compact16: the decoded voxels)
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
        if (unit(rng) < 0.15) weight = 0.0f;                                 // random holes
        if (i >= 20 && i < 28 && j >= 5 && j < 14 && k >= 9) weight = 0.0f;  // an occluded block
        if (unit(rng) < 0.02) tsdf = float(unit(rng) < 0.5 ? mu : -mu);      // truncated voxels
        if (storage == VoxelStorage::kFloat32 && unit(rng) < 0.003) {
          tsdf = unit(rng) < 0.5 ? std::numeric_limits<float>::quiet_NaN() : std::numeric_limits<float>::infinity();
        }
        if (weight == 0.0f) tsdf = float(mu);
        v.data.tsdf_m[index] = tsdf;
        v.data.weight[index] = weight;
      }
    }
  }
  if (storage == VoxelStorage::kCompact16) {  // the references read what the encoding keeps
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
  const Eigen::Vector3d extent =
      c.voxel_size_m * Eigen::Vector3d(double(c.dims[0]), double(c.dims[1]), double(c.dims[2]));
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < count; ++i)
    p.push_back(c.min_corner_m + Eigen::Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(extent));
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
    p.truncated_as_unobserved = (combo & 4) != 0;
    p.min_observed_fraction = combo & 4 ? 0.3 : 0.5;
    const bool wavefront = fill != FillRule::kPlaneFit;
    const int points = n <= 7 ? 120 : (wavefront && n >= 11 ? 12 : 40);
    return ParamCase{"n=" + std::to_string(n) + " s=" + std::to_string(s) + " fill=" + std::to_string(int(fill)) +
                         " combo=" + std::to_string(combo),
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

class HostPath : public testing::TestWithParam<VoxelStorage> {};

// The host path reads the slabs in place; compute_forces_cpu reads the same voxels from a
// VolumeData. Both run one implementation, so they must agree bit for bit, whatever the layout;
// and both agree with the literal reference to rounding.
TEST_P(HostPath, SlabsGiveExactlyTheOptimisedEvaluatorAndMatchTheReference) {
  const TestVolume v = noisy_scene(GetParam(), 7);
  const Slabs slabs = to_slabs(v.config, v.data, 5);  // 8 slabs, the last with 2 planes
  ASSERT_EQ(slabs.pointers.size(), 8u);
  const CpuForceQuery reference(v.config, v.data);
  ForceWorkspace workspace;  // reused across every case, as ForceQuery does
  int ok = 0, filled = 0, statuses = 0;
  for (const ParamCase& pc : param_cases()) {
    const auto points = random_points(v.config, pc.points, uint32_t(pc.points + pc.params.n));
    std::vector<ForceResult> host(points.size());
    compute_forces_from_slabs(v.config, slabs.pointers, slabs.planes_per_slab, points, pc.params, host, workspace);
    const auto cpu = compute_forces_cpu(v.config, v.data, points, pc.params);
    const auto literal = reference.compute(points, pc.params);
    for (size_t i = 0; i < points.size(); ++i) {
      const std::string where = pc.name + " point " + std::to_string(i);
      expect_identical(host[i], cpu[i], where);
      ASSERT_TRUE(expect_matches_literal(host[i], literal[i], pc.params, where));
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

// The optimised evaluator still computes the literal formulas.
TEST(OptimisedEvaluator, AgreesWithTheLiteralReference) {
  const TestVolume v = noisy_scene(VoxelStorage::kFloat32, 11);
  const CpuForceQuery reference(v.config, v.data);
  int compared = 0, fits = 0;
  for (const ParamCase& pc : param_cases()) {
    const auto points = random_points(v.config, pc.points, uint32_t(3 * pc.points + pc.params.step));
    const auto fast = compute_forces_cpu(v.config, v.data, points, pc.params);
    const auto literal = reference.compute(points, pc.params);
    for (size_t i = 0; i < points.size(); ++i) {
      ASSERT_TRUE(expect_matches_literal(fast[i], literal[i], pc.params, pc.name + " point " + std::to_string(i)));
      ++compared;
      fits += through_plane_fit(literal[i], pc.params) && !(literal[i].status & force_status::kZeroGradient);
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
  const CpuForceQuery reference(config, decoded);  // re-encodes each decoded voxel: unchanged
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
        expect_matches_literal(host, reference.compute(pt, p), p, "voxel " + std::to_string(index));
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
  EXPECT_THROW(compute_forces_from_slabs(bad_storage, slabs.pointers, 5, points, ForceParams{}, out, workspace), Error);
  // Each voxel is one atomic load of its 8-byte word: a slab that is not 8-byte aligned is refused.
  std::vector<const void*> misaligned = slabs.pointers;
  misaligned[1] = static_cast<const std::byte*>(misaligned[1]) + 4;
  EXPECT_THROW(compute_forces_from_slabs(v.config, misaligned, 5, points, ForceParams{}, out, workspace), Error);
}

// read_voxels_from_slabs reads each voxel as stored (the loads of the host path), in both
// storages and across slab boundaries, and validates like compute_forces_from_slabs.
TEST(HostPath, ReadVoxelsGivesEachVoxelAsStored) {
  for (const VoxelStorage storage : {VoxelStorage::kFloat32, VoxelStorage::kCompact16}) {
    const TestVolume v = noisy_scene(storage, 4);
    const Slabs slabs = to_slabs(v.config, v.data, 5);
    const auto mu = float(v.config.truncation_distance_m);
    std::vector<std::array<int64_t, 3>> ijk;
    for (int64_t i = 0; i < v.config.dims[0]; i += 3) {
      for (int64_t j = 0; j < v.config.dims[1]; j += 2) {
        for (int64_t k = 0; k < v.config.dims[2]; ++k) ijk.push_back({i, j, k});
      }
    }
    std::vector<VoxelSample> out(ijk.size());
    read_voxels_from_slabs(v.config, slabs.pointers, slabs.planes_per_slab, ijk, out);
    for (size_t n = 0; n < ijk.size(); ++n) {
      const auto index = size_t(v.config.linear_index(ijk[n][0], ijk[n][1], ijk[n][2]));
      float tsdf = v.data.tsdf_m[index], weight = v.data.weight[index];
      if (storage == VoxelStorage::kCompact16) {
        codec::decode_voxel16(codec::encode_voxel16(tsdf, weight, mu), mu, tsdf, weight);
      }
      // Bits, not values: the noisy scene holds NaN distances on purpose.
      ASSERT_EQ(std::memcmp(&out[n].tsdf_m, &tsdf, 4), 0) << to_string(storage) << " voxel " << index;
      ASSERT_EQ(std::memcmp(&out[n].weight, &weight, 4), 0) << to_string(storage) << " voxel " << index;
    }
    std::vector<VoxelSample> short_out(ijk.size() - 1);
    EXPECT_THROW(read_voxels_from_slabs(v.config, slabs.pointers, 5, ijk, short_out), Error);
    const std::array<int64_t, 3> outside{0, 0, v.config.dims[2]};
    EXPECT_THROW(read_voxels_from_slabs(v.config, slabs.pointers, 5, std::span(&outside, 1), std::span(out.data(), 1)),
                 Error);
    const std::vector<const void*> too_few(slabs.pointers.begin(), slabs.pointers.end() - 1);
    EXPECT_THROW(read_voxels_from_slabs(v.config, too_few, 5, ijk, out), Error);
  }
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
