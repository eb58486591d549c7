// The paper-literal readings (docs/paper_literal.md): each switch against the formula as printed on
// a small analytic case, and each changes its own quantity and nothing else — on the CPU reference
// and on the GPU (shaders/merge.glsl, shaders/force.comp), the two agreeing.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "forcefield/cpu_force_query.h"
#include "forcefield/cpu_projective_integrator.h"
#include "forcefield/cpu_tsdf_volume.h"
#include "forcefield/error.h"
#include "forcefield/force.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "integration_parity.h"
#include "test_scenes.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using testing::analytic_scenes;
using testing::kAllowedDisagreementFraction;
using testing::small_camera;
using testing::small_volume;
using testing::three_views;

constexpr double kMu = 0.05;             // μ of small_volume(), metres
constexpr double kExpN = 3.0;            // n of eq. 5
constexpr double kExact = 1e-12;         // double arithmetic of one formula
constexpr double kFloatVoxelRel = 1e-6;  // a distance stored as a float voxel, relative
// ---------------------------------------------------------------------------------------------
// eq. 5 and eq. 3 on the CPU reference: the formulas as printed.

TEST(PaperLiteralMerge, Eq5AsPrintedIsExpOfMinusNfOverMuAndDiffersOnlyForNegativeF) {
  for (double f : {-kMu, -0.6 * kMu, -0.01, -1e-4, 0.0, 1e-4, 0.02, kMu}) {
    const double printed = std::exp(kExpN * std::abs(1.0 - f / kMu)) / std::exp(kExpN);  // eq. 5 verbatim
    EXPECT_NEAR(observation_weight(MergeScheme::kExp, f, kMu, kExpN, ExpWeightReading::kAsPrinted), printed,
                kExact * printed)
        << f;
    const double ours = observation_weight(MergeScheme::kExp, f, kMu, kExpN, ExpWeightReading::kMagnitude);
    EXPECT_NEAR(ours, std::exp(-kExpN * std::abs(f) / kMu), kExact) << f;
    if (f >= 0) {
      EXPECT_EQ(ours, observation_weight(MergeScheme::kExp, f, kMu, kExpN, ExpWeightReading::kAsPrinted)) << f;
    } else {
      EXPECT_GT(printed, 1.0) << "as printed, an observation behind the surface weighs more than one on it";
    }
  }
  // Average and minimum do not use eq. 5.
  EXPECT_EQ(observation_weight(MergeScheme::kAverage, -0.03, kMu, kExpN, ExpWeightReading::kAsPrinted), 1.0);
  EXPECT_EQ(observation_weight(MergeScheme::kMinimum, -0.03, kMu, kExpN, ExpWeightReading::kAsPrinted), 1.0);
}

TEST(PaperLiteralMerge, Eq3GivesTheFirstObservationWeightOneAndChangesNothingAfter) {
  VolumeConfig literal = small_volume(MergeScheme::kExp);
  literal.exp_n = kExpN;
  literal.first_weight_one = true;
  VolumeConfig ours = literal;
  ours.first_weight_one = false;
  const double f1 = 0.03, f2 = -0.01;
  double t_lit = kMu, w_lit = 0, t_ours = kMu, w_ours = 0;
  merge_observation(literal, f1, t_lit, w_lit);
  merge_observation(ours, f1, t_ours, w_ours);
  EXPECT_EQ(t_lit, f1);
  EXPECT_NEAR(t_ours, f1, kExact);  // (0·μ + w·f)/w
  EXPECT_EQ(w_lit, 1.0);            // eq. 3: w₀ = 1
  EXPECT_NEAR(w_ours, std::exp(-kExpN * f1 / kMu), kExact);
  // The second observation merges by eq. 1–2 in both readings, from the stored weight.
  merge_observation(literal, f2, t_lit, w_lit);
  merge_observation(ours, f2, t_ours, w_ours);
  const double w2 = std::exp(-kExpN * std::abs(f2) / kMu);
  EXPECT_NEAR(t_lit, (1.0 * f1 + w2 * f2) / (1.0 + w2), kExact);
  EXPECT_NEAR(w_lit, 1.0 + w2, kExact);
  EXPECT_NEAR(t_ours, (std::exp(-kExpN * f1 / kMu) * f1 + w2 * f2) / (std::exp(-kExpN * f1 / kMu) + w2), kExact);
  // Average and minimum store weight 1 for a first observation anyway: the switch changes nothing.
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum}) {
    VolumeConfig a = small_volume(scheme), b = a;
    b.first_weight_one = true;
    double ta = kMu, wa = 0, tb = kMu, wb = 0;
    for (double f : {0.02, -0.01, 0.04}) {
      merge_observation(a, f, ta, wa);
      merge_observation(b, f, tb, wb);
      EXPECT_EQ(ta, tb);
      EXPECT_EQ(wa, wb);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// The same readings on the GPU: parity with the reference, and their effect confined to the
// voxels the formula changes.

class PaperLiteralGpu : public testing::VulkanTest {};

struct Fused {
  VolumeData gpu, cpu;
};

Fused fuse_both(Engine& engine, const Scene& scene, const VolumeConfig& config) {
  TsdfVolume gpu(engine, config);
  CpuTsdfVolume cpu(config);
  testing::fuse_three_views(engine, scene, gpu, cpu);
  return {gpu.read_all(), cpu.read_all()};
}

int64_t disagreements(const VolumeData& gpu, const VolumeData& cpu) { return testing::compare(gpu, cpu).disagreements; }

/// Per voxel of `config`: did any of the three views observe it with f < kBehindMarginM (behind a
/// surface, or so close to it that float rounding on the GPU may put it behind)?
constexpr double kBehindMarginM = 1e-6;
std::vector<uint8_t> seen_behind_a_surface(const VolumeConfig& config, const Scene& scene) {
  std::vector<uint8_t> out(size_t(config.voxel_count()), 0);
  const Intrinsics K = small_camera();
  for (const auto& T_W_C : three_views()) {
    const DepthImage depth = render_depth(scene, K, T_W_C, 0.1, 3.0);
    const Eigen::Matrix4d T_C_W = T_W_C.inverse();
    for (int64_t i = 0; i < config.dims[0]; ++i) {
      for (int64_t j = 0; j < config.dims[1]; ++j) {
        for (int64_t k = 0; k < config.dims[2]; ++k) {
          const Observation o =
              observe_voxel(config.voxel_center_m(i, j, k), T_C_W, depth, K, {0.1, 3.0}, config.truncation_distance_m);
          if (o.valid && o.sdf_m < kBehindMarginM) out[size_t(config.linear_index(i, j, k))] = 1;
        }
      }
    }
  }
  return out;
}

TEST_F(PaperLiteralGpu, Eq5AsPrintedMatchesTheReferenceAndChangesOnlyVoxelsSeenBehindASurface) {
  const auto scenes = analytic_scenes();
  const Scene& scene = scenes[1].scene;  // the sphere before a wall
  VolumeConfig ours = small_volume(MergeScheme::kExp);
  ours.exp_n = kExpN;
  VolumeConfig printed = ours;
  printed.exp_weight = ExpWeightReading::kAsPrinted;
  const Fused a = fuse_both(*engine, scene, ours), b = fuse_both(*engine, scene, printed);
  const double allowed = kAllowedDisagreementFraction * double(a.gpu.tsdf_m.size());
  EXPECT_LE(double(disagreements(b.gpu, b.cpu)), allowed);
  const std::vector<uint8_t> behind = seen_behind_a_surface(ours, scene);
  int64_t changed_behind = 0, changed_elsewhere = 0, behind_count = 0;
  for (size_t v = 0; v < behind.size(); ++v) {
    const bool changed = a.gpu.tsdf_m[v] != b.gpu.tsdf_m[v] || a.gpu.weight[v] != b.gpu.weight[v];
    behind_count += behind[v];
    (behind[v] ? changed_behind : changed_elsewhere) += changed;
  }
  std::printf("[eq. 5] %lld voxels seen behind a surface, %lld of them changed; %lld changed elsewhere\n",
              (long long)behind_count, (long long)changed_behind, (long long)changed_elsewhere);
  EXPECT_GT(changed_behind, behind_count / 2) << "the switch must change the voxels it is about";
  // A voxel never seen with f < 0 is weighted as before, bit for bit, except where the GPU's float
  // projection picks another pixel than the double reference (the parity tests' allowance).
  EXPECT_LE(double(changed_elsewhere), allowed) << "the switch changed voxels it is not about";
}

TEST_F(PaperLiteralGpu, Eq3FirstWeightOneMatchesTheReferenceAndLeavesAverageAndMinimumAlone) {
  const auto scenes = analytic_scenes();
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    VolumeConfig ours = small_volume(scheme);
    ours.exp_n = kExpN;
    VolumeConfig literal = ours;
    literal.first_weight_one = true;
    const Fused a = fuse_both(*engine, scenes[0].scene, ours), b = fuse_both(*engine, scenes[0].scene, literal);
    EXPECT_LE(double(disagreements(b.gpu, b.cpu)), kAllowedDisagreementFraction * double(a.gpu.tsdf_m.size()))
        << to_string(scheme);
    int64_t changed = 0, observed = 0, weight_one_more = 0;
    for (size_t v = 0; v < a.gpu.tsdf_m.size(); ++v) {
      changed += a.gpu.tsdf_m[v] != b.gpu.tsdf_m[v] || a.gpu.weight[v] != b.gpu.weight[v];
      observed += a.gpu.weight[v] > 0;
      weight_one_more += b.gpu.weight[v] > a.gpu.weight[v];
    }
    if (scheme == MergeScheme::kExp) {
      // Every observed voxel's first weight w_M1 ≤ 1 became 1: the total grew wherever w_M1 < 1.
      EXPECT_GT(weight_one_more, observed / 2);
    } else {
      EXPECT_EQ(changed, 0) << to_string(scheme) << ": first weight 1 is what it stores anyway";
    }
  }
}

// ---------------------------------------------------------------------------------------------
// eq. 6 for d ≤ 0 and eq. 16: the forces and the wrench.

/// 64³ voxels of 1 cm from the origin, μ = 0.15 m, every voxel observed with the plane z = 0.32 m
/// (the solid below) as its signed distance.
VolumeData plane_volume(const VolumeConfig& config) {
  VolumeData data;
  data.dims = config.dims;
  data.tsdf_m.resize(size_t(config.voxel_count()));
  data.weight.assign(size_t(config.voxel_count()), 1.0f);
  for (int64_t i = 0; i < config.dims[0]; ++i) {
    for (int64_t j = 0; j < config.dims[1]; ++j) {
      for (int64_t k = 0; k < config.dims[2]; ++k) {
        const double d = config.voxel_center_m(i, j, k).z() - 0.32;
        data.tsdf_m[size_t(config.linear_index(i, j, k))] =
            float(std::clamp(d, -config.truncation_distance_m, config.truncation_distance_m));
      }
    }
  }
  return data;
}

TEST_F(PaperLiteralGpu, Eq6AsPrintedPointsInsideAlongMinusTheGradientAndChangesNothingOutside) {
  const VolumeConfig config = VolumeConfig::cube(64, 0.64, 0.15, Eigen::Vector3d::Zero());
  const VolumeData data = plane_volume(config);
  TsdfVolume volume(*engine, config);
  volume.write(data);
  // Voxel centres (so that d is exact under both samplings): 2.5 cm and 0.5 cm inside, 1.5 cm and
  // 4.5 cm outside.
  const std::vector<Eigen::Vector3d> points{
      {0.305, 0.305, 0.295}, {0.305, 0.305, 0.315}, {0.305, 0.305, 0.335}, {0.305, 0.305, 0.365}};
  ForceParams ours;
  ours.clamp = ForceClamp::kHard;
  ForceParams printed = ours;
  printed.inside = InsideForce::kAsPrinted;
  const CpuForceQuery reference(config, data);
  for (ForceBackend backend : {ForceBackend::kDevice, ForceBackend::kHost}) {
    ForceQuery query(*engine, volume, ForceQueryOptions{backend});
    const std::vector<ForceResult> a = query.compute(points, ours), b = query.compute(points, printed);
    const std::vector<ForceResult> ra = reference.compute(points, ours), rb = reference.compute(points, printed);
    for (size_t p = 0; p < points.size(); ++p) {
      const double d = points[p].z() - 0.32;
      ASSERT_TRUE(b[p].status & force_status::kOk) << p;
      EXPECT_NEAR(b[p].distance_m, d, 1e-5) << p;
      const Eigen::Vector3d expected =
          d < 0 ? Eigen::Vector3d(-std::min(1.0 / -d, printed.f_max) * Eigen::Vector3d::UnitZ())  // Ψ(ĝ/d)
                : Eigen::Vector3d(std::min(1.0 / d, printed.f_max) * Eigen::Vector3d::UnitZ());
      EXPECT_LT((b[p].force_W - expected).norm(), 1e-3 * expected.norm()) << p << ": " << b[p].force_W.transpose();
      EXPECT_LT((b[p].force_W - rb[p].force_W).norm(), 1e-3 * expected.norm()) << p;
      EXPECT_EQ(b[p].status, rb[p].status) << p;
      if (d < 0) {
        EXPECT_TRUE(b[p].status & force_status::kInsideObject);
        EXPECT_LT((a[p].force_W - printed.f_max * Eigen::Vector3d::UnitZ()).norm(), 1e-3 * printed.f_max)
            << "ours pushes out at F_max";
        EXPECT_LT((a[p].force_W - ra[p].force_W).norm(), 1e-3 * printed.f_max);
      } else {
        EXPECT_EQ(a[p].force_W, b[p].force_W) << p << ": outside the switch changes nothing";
        EXPECT_EQ(a[p].status, b[p].status) << p;
      }
    }
  }
}

// The force switches of the preset, one at a time on the literal reference (CpuForceQuery) and the
// GPU, in the plane volume: each changes its own quantity and nothing else.
TEST_F(PaperLiteralGpu, ForceSwitchesEachChangeOnlyTheirOwnQuantity) {
  const VolumeConfig config = VolumeConfig::cube(64, 0.64, 0.15, Eigen::Vector3d::Zero());
  const VolumeData data = plane_volume(config);
  TsdfVolume volume(*engine, config);
  volume.write(data);
  ForceQuery query(*engine, volume, ForceQueryOptions{ForceBackend::kDevice});
  const CpuForceQuery reference(config, data);
  // 3.7 cm above the plane, 2 mm above the centre of its voxel (d there: 3.5 cm); and 13.7 cm
  // above it, where the neighbourhood's top cells (+2 cm) are truncated at μ.
  const std::vector<Eigen::Vector3d> points{{0.305, 0.305, 0.357}, {0.305, 0.305, 0.457}};
  const ForceParams ours;
  auto both = [&](const ForceParams& p) {
    const std::vector<ForceResult> gpu = query.compute(points, p), cpu = reference.compute(points, p);
    for (size_t i = 0; i < points.size(); ++i) {
      EXPECT_LT((gpu[i].force_W - cpu[i].force_W).norm(), 1e-3 * std::max(1.0, cpu[i].force_W.norm())) << i;
      EXPECT_NEAR(gpu[i].distance_m, cpu[i].distance_m, 1e-5) << i;
      EXPECT_EQ(gpu[i].status, cpu[i].status) << i;
    }
    return cpu;
  };
  const std::vector<ForceResult> base = both(ours);
  // d of the current voxel (the paper's "current voxel's TSDF value"): d only.
  ForceParams nearest = ours;
  nearest.distance = DistanceSampling::kNearest;
  const std::vector<ForceResult> n = both(nearest);
  EXPECT_NEAR(base[0].distance_m, 0.037, 1e-6);  // trilinear: exact for a plane
  EXPECT_NEAR(n[0].distance_m, 0.035, 1e-6);     // the voxel centre's value
  EXPECT_EQ(n[0].gradient_W, base[0].gradient_W);
  EXPECT_NEAR(n[0].force_W.norm(), clamp_force(0.035, ours.clamp, ours.f_max), kFloatVoxelRel * 30);
  // Hard Ψ = min(1/d, F_max): the magnitude only.
  ForceParams hard = ours;
  hard.clamp = ForceClamp::kHard;
  const std::vector<ForceResult> h = both(hard);
  EXPECT_EQ(h[0].distance_m, base[0].distance_m);
  EXPECT_EQ(h[0].gradient_W, base[0].gradient_W);
  EXPECT_NEAR(h[0].force_W.norm(), 1.0 / 0.037, kFloatVoxelRel * 30);
  EXPECT_GT(std::abs(h[0].force_W.norm() - base[0].force_W.norm()), 1e-3);  // tanh differs
  // Truncated cells unobserved, filled by the nearest-source wavefront: nothing changes where no
  // cell is at μ; where some are, they are filled.
  ForceParams truncated = ours;
  truncated.truncated_as_unobserved = true;
  truncated.fill = FillRule::kNearestSource;
  const std::vector<ForceResult> t = both(truncated);
  EXPECT_EQ(t[0].force_W, base[0].force_W);
  EXPECT_EQ(t[0].filled, 0u);
  EXPECT_EQ(base[1].filled, 0u);
  EXPECT_EQ(t[1].filled, 1u);
  EXPECT_LT(t[1].observed_count, base[1].observed_count);
}

TEST(PaperLiteralWrench, Eq16AllPointsDividesByEveryControlPoint) {
  std::vector<ForceResult> results(3);
  results[0].force_W = {0, 0, 6};
  results[0].status = force_status::kOk;
  results[1].force_W = {0, 0, 0};
  results[1].status = force_status::kInsufficientlyObserved;  // no force
  results[2].force_W = {3, 0, 0};
  results[2].status = force_status::kOk;
  const std::vector<Eigen::Vector3d> p_W{{0, 0, 0.1}, {0, 0.1, 0}, {0.1, 0, 0}};
  const Eigen::Matrix4d I = Eigen::Matrix4d::Identity();
  const Wrench ours = combine_wrench(results, p_W, I, 1e3, WrenchMean::kContributing);
  const Wrench printed = combine_wrench(results, p_W, I, 1e3, WrenchMean::kAllPoints);
  EXPECT_EQ(ours.n_cp, 2u);
  EXPECT_EQ(printed.n_cp, 2u);
  EXPECT_LT((ours.force_R - Eigen::Vector3d(1.5, 0, 3)).norm(), kExact);       // (6 z + 3 x) / 2
  EXPECT_LT((printed.force_R - Eigen::Vector3d(1, 0, 2)).norm(), kExact);      // (6 z + 3 x) / 3, eq. 16
  EXPECT_LT((printed.torque_R - ours.torque_R * (2.0 / 3.0)).norm(), kExact);  // the same sum, divided by 3
  EXPECT_THROW(combine_wrench(results, p_W, I, 1e3, static_cast<WrenchMean>(7)), Error);
}

TEST(PaperLiteralPreset, SwitchesEveryForceReadingAndKeepsTheParameters) {
  ForceParams base;
  base.n = 5;
  base.step = 3;
  base.sigma_samples = 0.9;
  base.min_observed_fraction = 0.7;
  base.f_max = 50;
  const ForceParams literal = paper_literal(base);
  EXPECT_EQ(literal.distance, DistanceSampling::kNearest);
  EXPECT_EQ(literal.clamp, ForceClamp::kHard);
  EXPECT_TRUE(literal.truncated_as_unobserved);
  EXPECT_EQ(literal.fill, FillRule::kNearestSource);
  EXPECT_EQ(literal.inside, InsideForce::kAsPrinted);
  EXPECT_EQ(literal.wrench_mean, WrenchMean::kAllPoints);
  EXPECT_EQ(literal.n, 5);
  EXPECT_EQ(literal.step, 3);
  EXPECT_EQ(literal.sigma_samples, 0.9);
  EXPECT_EQ(literal.min_observed_fraction, 0.7);
  EXPECT_EQ(literal.f_max, 50);
  // The defaults are ours, not the paper's.
  const ForceParams defaults;
  EXPECT_EQ(defaults.inside, InsideForce::kPushOut);
  EXPECT_EQ(defaults.wrench_mean, WrenchMean::kContributing);
  EXPECT_EQ(parse_inside_force("as-printed"), InsideForce::kAsPrinted);
  EXPECT_EQ(parse_wrench_mean("all"), WrenchMean::kAllPoints);
  EXPECT_THROW(parse_inside_force("inside"), Error);
  EXPECT_THROW(parse_wrench_mean("some"), Error);
  ForceParams bad;
  bad.inside = static_cast<InsideForce>(9);
  EXPECT_THROW(validate(bad), Error);
  VolumeConfig c = small_volume(MergeScheme::kExp);
  c.exp_weight = static_cast<ExpWeightReading>(5);
  EXPECT_THROW(validate(c), Error);
  EXPECT_EQ(parse_exp_weight_reading("as-printed"), ExpWeightReading::kAsPrinted);
  EXPECT_THROW(parse_exp_weight_reading("literal"), Error);
}

}  // namespace
}  // namespace forcefield
