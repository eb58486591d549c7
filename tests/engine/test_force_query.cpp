// The GPU force pass (shaders/force.comp) and the host path against CpuForceQuery, the literal
// double-precision reference (forcefield/cpu_force_query.h), on fused volumes and on exact
// analytic fields uploaded to the GPU.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>

#include "force_parity.h"
#include "forcefield/cpu_force_query.h"
#include "forcefield/error.h"
#include "forcefield/force.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "test_scenes.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using testing::analytic_scenes;
using testing::small_camera;
using testing::small_volume;
using testing::three_views;

// Float on the GPU vs the literal reference in double, same volume data.
constexpr double kDistanceToleranceM = 2e-5;          // 0.02 mm: trilinear d in float
constexpr double kGradientRelTolerance = 2e-3;        // ‖Δ∇C‖ / max(‖∇C‖, 1): float sums over n³ cells
constexpr double kForceCosineTolerance = 1e-4;        // 1 − cos between GPU and CPU force directions
constexpr double kForceMagnitudeRelTolerance = 1e-3;  // |ΔF| / F
// Points whose gradient norm or observed count sits within float rounding of a threshold may flip
// status; none are expected on these scenes, a handful would be tolerated.
constexpr double kAllowedStatusMismatchFraction = 0.01;

std::vector<Eigen::Vector3d> random_points(const VolumeConfig& c, int count, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.05, 1.05);  // a few land outside the volume
  std::vector<Eigen::Vector3d> p;
  const Eigen::Vector3d extent =
      c.voxel_size_m * Eigen::Vector3d(double(c.dims[0]), double(c.dims[1]), double(c.dims[2]));
  for (int i = 0; i < count; ++i)
    p.push_back(c.min_corner_m + Eigen::Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(extent));
  return p;
}

struct Agreement {
  int points = 0, ok = 0, status_mismatch = 0, value_mismatch = 0;
};

Agreement compare(const std::vector<ForceResult>& gpu, const std::vector<ForceResult>& cpu) {
  Agreement a;
  for (size_t i = 0; i < gpu.size(); ++i) {
    ++a.points;
    if (gpu[i].status != cpu[i].status || gpu[i].filled != cpu[i].filled ||
        gpu[i].observed_count != cpu[i].observed_count) {
      ++a.status_mismatch;
      if (a.status_mismatch <= 3) {
        std::printf(
            "  status mismatch point %zu: status %u vs %u, filled %u vs %u, observed %u vs %u, d %.6g vs %.6g, |g| "
            "%.6g vs %.6g\n",
            i, gpu[i].status, cpu[i].status, gpu[i].filled, cpu[i].filled, gpu[i].observed_count, cpu[i].observed_count,
            gpu[i].distance_m, cpu[i].distance_m, gpu[i].gradient_W.norm(), cpu[i].gradient_W.norm());
      }
      continue;
    }
    if (!(cpu[i].status & force_status::kOk)) {
      // No force: both must be zero; d and ∇C are still reported where computed.
      if (gpu[i].force_W.norm() != 0.0) ++a.value_mismatch;
      continue;
    }
    ++a.ok;
    const double dd = std::abs(gpu[i].distance_m - cpu[i].distance_m);
    const double dg = (gpu[i].gradient_W - cpu[i].gradient_W).norm() / std::max(1.0, cpu[i].gradient_W.norm());
    const double cosine = gpu[i].force_W.normalized().dot(cpu[i].force_W.normalized());
    const double dm = std::abs(gpu[i].force_W.norm() - cpu[i].force_W.norm()) / cpu[i].force_W.norm();
    if (dd > kDistanceToleranceM || dg > kGradientRelTolerance || 1.0 - cosine > kForceCosineTolerance ||
        dm > kForceMagnitudeRelTolerance) {
      ++a.value_mismatch;
      if (a.value_mismatch <= 3) {
        std::printf("  mismatch point %zu: d %.6g vs %.6g, |g| %.6g vs %.6g, cos %.8f, |F| %.6g vs %.6g\n", i,
                    gpu[i].distance_m, cpu[i].distance_m, gpu[i].gradient_W.norm(), cpu[i].gradient_W.norm(), cosine,
                    gpu[i].force_W.norm(), cpu[i].force_W.norm());
      }
    }
  }
  return a;
}

class ForceQueryTest : public testing::VulkanTest {};

struct ParamCase {
  const char* name;
  ForceParams params;
};

std::vector<ParamCase> param_cases() {
  std::vector<ParamCase> cases;
  auto with = [](int n, int s, FillRule fill, DistanceSampling dist, ForceClamp clamp, double v) {
    ForceParams p;
    p.n = n;
    p.step = s;
    p.sigma_samples = default_sigma_samples(n);
    p.fill = fill;
    p.distance = dist;
    p.clamp = clamp;
    p.min_observed_fraction = v;
    return p;
  };
  cases.push_back(
      {"n3_s2_plane_tri_tanh", with(3, 2, FillRule::kPlaneFit, DistanceSampling::kTrilinear, ForceClamp::kTanh, 0.5)});
  cases.push_back({"n7_s1_nearest_near_hard",
                   with(7, 1, FillRule::kNearestSource, DistanceSampling::kNearest, ForceClamp::kHard, 0.4)});
  cases.push_back({"n7_s2_arrival_tri_tanh",
                   with(7, 2, FillRule::kMinArrival, DistanceSampling::kTrilinear, ForceClamp::kTanh, 0.5)});
  cases.push_back({"n15_s2_plane_tri_hard",
                   with(15, 2, FillRule::kPlaneFit, DistanceSampling::kTrilinear, ForceClamp::kHard, 0.3)});
  cases.push_back({"n13_s1_arrival_near_hard",
                   with(13, 1, FillRule::kMinArrival, DistanceSampling::kNearest, ForceClamp::kHard, 0.5)});
  cases.push_back({"n15_s1_nearest_tri_tanh",
                   with(15, 1, FillRule::kNearestSource, DistanceSampling::kTrilinear, ForceClamp::kTanh, 0.6)});
  ForceParams trunc = with(5, 2, FillRule::kPlaneFit, DistanceSampling::kNearest, ForceClamp::kTanh, 0.3);
  trunc.truncated_as_unobserved = true;
  cases.push_back({"n5_s2_truncated_unobserved", trunc});
  return cases;
}

TEST_F(ForceQueryTest, GpuMatchesCpuReferenceOnFusedVolumes) {
  const Intrinsics K = small_camera();
  for (const auto& ts : analytic_scenes()) {
    const VolumeConfig config = small_volume(MergeScheme::kExp);
    TsdfVolume volume(*engine, config);
    ProjectiveIntegrator integrator(*engine, volume);
    for (const auto& T_W_C : three_views()) {
      integrator.integrate(volume, render_depth(ts.scene, K, T_W_C, 0.1, 3.0), K, T_W_C);
    }
    const VolumeData data = volume.read_all();
    const CpuForceQuery reference(config, data);
    ForceQuery query(*engine, volume, ForceQueryOptions{ForceBackend::kDevice});
    EXPECT_EQ(query.backend(), ForceBackend::kDevice);
    const auto points = random_points(config, 256, 7);
    for (const auto& pc : param_cases()) {
      const auto gpu = query.compute(points, pc.params);
      const auto cpu = reference.compute(points, pc.params);
      ASSERT_EQ(gpu.size(), points.size());
      const Agreement a = compare(gpu, cpu);
      int filled = 0;
      for (const auto& r : cpu) filled += r.filled;
      std::printf(
          "[force parity] %-20s %-28s %d points, %d with a force, %d filled, %d status / %d value mismatches, "
          "%.3f ms GPU\n",
          ts.name.c_str(), pc.name, a.points, a.ok, filled, a.status_mismatch, a.value_mismatch, query.last_gpu_ms());
      EXPECT_GT(a.ok, 10) << pc.name;
      EXPECT_LE(a.status_mismatch, int(kAllowedStatusMismatchFraction * a.points)) << ts.name << " " << pc.name;
      EXPECT_EQ(a.value_mismatch, 0) << ts.name << " " << pc.name;
    }
  }
}

// The same on compact16 volumes (force_compact.comp decodes the 4-byte voxels), on the device and
// (on CPU devices) on the host path: the reference reads the same decoded values from the
// readback, so the tolerances are those of float32.
TEST_F(ForceQueryTest, GpuMatchesCpuReferenceOnCompactVolumes) {
  const Intrinsics K = small_camera();
  for (const auto& ts : analytic_scenes()) {
    VolumeConfig config = small_volume(MergeScheme::kExp);
    config.storage = VoxelStorage::kCompact16;
    TsdfVolume volume(*engine, config);
    ProjectiveIntegrator integrator(*engine, volume);
    for (const auto& T_W_C : three_views()) {
      integrator.integrate(volume, render_depth(ts.scene, K, T_W_C, 0.1, 3.0), K, T_W_C);
    }
    const VolumeData data = volume.read_all();
    const CpuForceQuery reference(config, data);
    for (const ForceBackend backend : {ForceBackend::kDevice, ForceBackend::kHost}) {
      if (backend == ForceBackend::kHost && engine->device().type != DeviceType::kCpu) continue;
      ForceQuery query(*engine, volume, ForceQueryOptions{backend});
      const auto points = random_points(config, 256, 11);
      for (const auto& pc : param_cases()) {
        const auto got = query.compute(points, pc.params);
        const auto cpu = reference.compute(points, pc.params);
        ASSERT_EQ(got.size(), points.size());
        const Agreement a = compare(got, cpu);
        EXPECT_GT(a.ok, 10) << pc.name;
        EXPECT_LE(a.status_mismatch, int(kAllowedStatusMismatchFraction * a.points)) << ts.name << " " << pc.name;
        EXPECT_EQ(a.value_mismatch, 0) << ts.name << " " << pc.name;
      }
    }
  }
}

// Exact truncated signed distance of a slanted plane, uploaded to the GPU: F is along the normal
// and |F| = Ψ(1/d).
TEST_F(ForceQueryTest, PlaneFieldGivesTheNormalAndPsiOfInverseDistance) {
  VolumeConfig config = small_volume(MergeScheme::kAverage);
  config.truncation_distance_m = 0.15;
  const Eigen::Vector3d normal = Eigen::Vector3d(0.2, -0.3, 1.0).normalized();
  const Eigen::Vector3d origin(0, 0, 0);
  VolumeData field;
  field.dims = config.dims;
  for (int64_t i = 0; i < config.dims[0]; ++i)
    for (int64_t j = 0; j < config.dims[1]; ++j)
      for (int64_t k = 0; k < config.dims[2]; ++k) {
        const double sdf = normal.dot(config.voxel_center_m(i, j, k) - origin);
        field.tsdf_m.push_back(float(std::clamp(sdf, -config.truncation_distance_m, config.truncation_distance_m)));
        field.weight.push_back(1.0f);
      }
  TsdfVolume volume(*engine, config);
  volume.write(field);
  ForceQuery query(*engine, volume, ForceQueryOptions{ForceBackend::kDevice});
  ForceParams params;
  params.n = 7;
  params.step = 1;
  params.sigma_samples = default_sigma_samples(7);
  std::vector<Eigen::Vector3d> points;
  for (double d : {0.02, 0.05, 0.08, 0.11}) points.push_back(origin + d * normal + Eigen::Vector3d(0.03, -0.02, 0.0));
  const auto results = query.compute(points, params);
  for (size_t i = 0; i < points.size(); ++i) {
    const double d_true = normal.dot(points[i] - origin);
    ASSERT_TRUE(results[i].status & force_status::kOk) << i;
    EXPECT_GE(results[i].force_W.normalized().dot(normal), 0.9999) << "d = " << d_true;
    const double expected = clamp_force(d_true, params.clamp, params.f_max);
    EXPECT_NEAR(results[i].force_W.norm(), expected, 0.01 * expected) << "d = " << d_true;
  }
}

TEST_F(ForceQueryTest, WrenchOfTheGpuForcesMatchesTheCpuWrench) {
  const Intrinsics K = small_camera();
  const auto ts = analytic_scenes()[1];
  const VolumeConfig config = small_volume(MergeScheme::kAverage);
  TsdfVolume volume(*engine, config);
  ProjectiveIntegrator integrator(*engine, volume);
  for (const auto& T_W_C : three_views()) {
    integrator.integrate(volume, render_depth(ts.scene, K, T_W_C, 0.1, 3.0), K, T_W_C);
  }
  ForceQuery query(*engine, volume, ForceQueryOptions{ForceBackend::kDevice});
  ForceParams params;
  // Off the voxel boundaries (multiples of 1 cm here): a point exactly on one may fall into
  // different voxels in float and double, and the neighbourhood is centred on that voxel.
  std::vector<Eigen::Vector3d> points{
      {0.0231, -0.0337, 0.1613}, {0.0517, -0.0342, 0.1522}, {0.0238, 0.0043, 0.1706}, {-0.0176, -0.0461, 0.1634}};
  Eigen::Matrix4d T_W_R = Eigen::Matrix4d::Identity();
  T_W_R.topLeftCorner<3, 3>() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  T_W_R.topRightCorner<3, 1>() = Eigen::Vector3d(0.0, -0.02, 0.2);
  const ForceQueryResult r = query.query(points, params, T_W_R, 50.0);
  const VolumeData data = volume.read_all();
  const Wrench cpu = CpuForceQuery(config, data).query(points, params, T_W_R, 50.0).wrench;
  EXPECT_EQ(r.wrench.n_cp, cpu.n_cp);
  EXPECT_GT(r.wrench.n_cp, 0u);
  EXPECT_LE((r.wrench.force_R - cpu.force_R).norm(), 1e-3 * std::max(1.0, cpu.force_R.norm()));
  EXPECT_LE((r.wrench.torque_R - cpu.torque_R).norm(), 1e-3 * std::max(1.0, cpu.torque_R.norm()));
}

TEST_F(ForceQueryTest, BadInputIsATypedErrorAndChangesNothing) {
  const VolumeConfig config = small_volume(MergeScheme::kAverage);
  TsdfVolume volume(*engine, config);
  ForceQuery query(*engine, volume, ForceQueryOptions{ForceBackend::kDevice});
  const std::vector<Eigen::Vector3d> points{{0, 0, 0}, {0.1, 0.1, 0.1}};
  const auto before = query.compute(points, ForceParams{});
  auto expect_invalid = [&](const ForceParams& p, const char* what) {
    try {
      (void)query.compute(points, p);
      ADD_FAILURE() << what << ": expected an error";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << what;
    }
  };
  ForceParams p;
  p.n = 4;
  expect_invalid(p, "n even");
  p.n = 1;
  expect_invalid(p, "n < 3");
  p = {};
  p.step = 0;
  expect_invalid(p, "s < 1");
  p = {};
  p.sigma_samples = 0;
  expect_invalid(p, "sigma <= 0");
  p = {};
  p.min_observed_fraction = 1.5;
  expect_invalid(p, "v > 1");
  p = {};
  p.min_observed_fraction = 0;
  expect_invalid(p, "v = 0");
  p = {};
  p.f_max = -1;
  expect_invalid(p, "F_max <= 0");
  std::vector<Eigen::Vector3d> bad = points;
  bad.push_back({std::numeric_limits<double>::quiet_NaN(), 0, 0});
  EXPECT_THROW((void)query.compute(bad, ForceParams{}), Error);
  std::vector<Eigen::Vector3d> many(kMaxControlPoints + 1, Eigen::Vector3d::Zero());
  EXPECT_THROW((void)query.compute(many, ForceParams{}), Error);
  EXPECT_THROW((void)query.query(points, ForceParams{}, Eigen::Matrix4d::Zero(), 10.0), Error);
  // Nothing changed: the same query gives the same answer, and outside points are a status.
  const auto after = query.compute(points, ForceParams{});
  for (size_t i = 0; i < points.size(); ++i) EXPECT_EQ(after[i].status, before[i].status);
  const auto outside = query.compute(std::vector<Eigen::Vector3d>{{5.0, 0, 0}}, ForceParams{});
  EXPECT_EQ(outside[0].status, force_status::kOutsideVolume);
  EXPECT_EQ(outside[0].force_W.norm(), 0.0);
}

// The host path (kHost, the default on lavapipe) runs the optimised evaluator on the volume's
// memory in place: it must give exactly what compute_forces_cpu (the same evaluator) gives on
// read_all(), and agree with the literal reference to double rounding.
TEST_F(ForceQueryTest, HostPathIsTheOptimisedEvaluatorAndMatchesTheReference) {
  const Intrinsics K = small_camera();
  const auto ts = analytic_scenes()[2];
  const VolumeConfig config = small_volume(MergeScheme::kMinimum);
  TsdfVolume volume(*engine, config);
  ProjectiveIntegrator integrator(*engine, volume);
  for (const auto& T_W_C : three_views()) {
    integrator.integrate(volume, render_depth(ts.scene, K, T_W_C, 0.1, 3.0), K, T_W_C);
  }
  const bool cpu_device = engine->device().type == DeviceType::kCpu;
  ForceQuery automatic(*engine, volume);
  if (!cpu_device) {
    EXPECT_EQ(automatic.backend(), ForceBackend::kDevice);
    GTEST_SKIP() << "the host path applies to CPU devices with host-visible volume memory";
  }
  EXPECT_EQ(automatic.backend(), ForceBackend::kHost);
  const auto points = random_points(config, 256, 3);
  const VolumeData data = volume.read_all();
  const CpuForceQuery reference(config, data);
  for (const auto& pc : param_cases()) {
    const auto host = automatic.compute(points, pc.params);
    const auto optimised = compute_forces_cpu(config, data, points, pc.params);
    const auto literal = reference.compute(points, pc.params);
    for (size_t i = 0; i < points.size(); ++i) {
      const std::string where = std::string(pc.name) + " point " + std::to_string(i);
      ASSERT_EQ(host[i].status, optimised[i].status) << where;
      ASSERT_EQ(host[i].force_W, optimised[i].force_W) << where;
      ASSERT_EQ(host[i].distance_m, optimised[i].distance_m) << where;
      ASSERT_TRUE(parity::expect_matches_literal(host[i], literal[i], pc.params, where));
    }
  }
}

// The host path reads a float32 voxel as one 64-bit word, which only integrate.comp's shaderInt64
// build writes whole (force_query.h): without shaderInt64 (here the test aid
// EngineOptions::use_shader_int64 = false) kAuto falls back to the device pass and an explicit
// kHost is refused; compact16 voxels are one 32-bit word in every build and keep the host path.
TEST_F(ForceQueryTest, HostPathOnFloat32VolumesNeedsTheInt64IntegrationBuild) {
  if (engine->device().type != DeviceType::kCpu) GTEST_SKIP() << "the host path applies to CPU devices";
  EXPECT_TRUE(engine->device().shader_int64);
  {
    TsdfVolume volume(*engine, small_volume(MergeScheme::kAverage));
    EXPECT_EQ(ForceQuery(*engine, volume).backend(), ForceBackend::kHost);
  }
  EngineOptions o = testing::validated_options();
  o.use_shader_int64 = false;
  Engine engine32(o);
  ASSERT_FALSE(engine32.device().shader_int64);
  TsdfVolume float32(engine32, small_volume(MergeScheme::kAverage));
  EXPECT_EQ(ForceQuery(engine32, float32).backend(), ForceBackend::kDevice);
  try {
    ForceQuery refused(engine32, float32, ForceQueryOptions{ForceBackend::kHost});
    ADD_FAILURE() << "kHost on a float32 volume without shaderInt64 was accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kDeviceLimit);
    EXPECT_NE(std::string(e.what()).find("shaderInt64"), std::string::npos) << e.what();
  }
  VolumeConfig compact = small_volume(MergeScheme::kAverage);
  compact.storage = VoxelStorage::kCompact16;
  TsdfVolume compact16(engine32, compact);
  EXPECT_EQ(ForceQuery(engine32, compact16).backend(), ForceBackend::kHost);
  EXPECT_EQ(ForceQuery(engine32, compact16, ForceQueryOptions{ForceBackend::kHost}).backend(), ForceBackend::kHost);
  for (const auto& m : engine32.validation_messages()) ADD_FAILURE() << "Vulkan validation: " << m;
}

}  // namespace
}  // namespace forcefield
