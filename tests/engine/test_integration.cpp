// GPU integration (shaders/integrate.comp) against the double-precision CPU reference and against
// the analytic signed distance of known scenes.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

#include "forcefield/cpu_integrator.h"
#include "forcefield/error.h"
#include "forcefield/tsdf_volume.h"
#include "test_scenes.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using testing::analytic_scenes;
using testing::small_camera;
using testing::small_volume;
using testing::three_views;

// GPU float vs CPU double for one voxel's merged distance: float projection, ray length and
// running mean keep well under a tenth of a millimetre on these 1 cm voxels.
constexpr double kGpuVsCpuToleranceM = 1e-4;          // 0.1 mm
constexpr double kGpuVsCpuWeightRelTolerance = 1e-4;  // exp weights are float exp() on the GPU
// Voxels whose projection lands within float rounding of a pixel boundary, or whose sdf is
// within rounding of −μ, may pick a different pixel / validity on the two sides.
constexpr double kAllowedDisagreementFraction = 2e-3;  // 0.2 % of voxels

struct Comparison {
  int64_t voxels = 0, observed = 0, disagreements = 0;
  double max_diff_m = 0;
};

Comparison compare(const VolumeData& gpu, const VolumeData& cpu) {
  Comparison c;
  c.voxels = static_cast<int64_t>(gpu.tsdf_m.size());
  for (size_t v = 0; v < gpu.tsdf_m.size(); ++v) {
    const bool gpu_obs = gpu.weight[v] > 0, cpu_obs = cpu.weight[v] > 0;
    c.observed += cpu_obs;
    const double diff = std::abs(double(gpu.tsdf_m[v]) - double(cpu.tsdf_m[v]));
    const double wdiff = std::abs(double(gpu.weight[v]) - double(cpu.weight[v]));
    const bool agree = gpu_obs == cpu_obs && diff <= kGpuVsCpuToleranceM &&
                       wdiff <= kGpuVsCpuWeightRelTolerance * std::max(1.0, double(cpu.weight[v]));
    if (!agree) ++c.disagreements;
    if (gpu_obs && cpu_obs) c.max_diff_m = std::max(c.max_diff_m, diff);
  }
  return c;
}

class IntegrationTest : public testing::VulkanTest {};

struct ParityCase {
  MergeScheme merge;
  double max_weight;
};
// Printed in ctest's test names instead of the bytes of the struct.
void PrintTo(const ParityCase& c, std::ostream* os) {
  *os << to_string(c.merge) << (c.max_weight > 0 ? " capped" : "");
}

class IntegrationParity : public testing::VulkanTest, public ::testing::WithParamInterface<ParityCase> {};

TEST_P(IntegrationParity, GpuMatchesCpuReferenceOnAnalyticScenes) {
  const ParityCase pc = GetParam();
  const Intrinsics K = small_camera();
  for (const auto& ts : analytic_scenes()) {
    VolumeConfig config = small_volume(pc.merge);
    config.max_weight = pc.max_weight;
    TsdfVolume gpu(*engine, config);
    CpuTsdfVolume cpu(config);
    for (const auto& T_W_C : three_views()) {
      const DepthImage depth = render_depth(ts.scene, K, T_W_C, 0.1, 3.0);
      gpu.integrate(depth, K, T_W_C);
      cpu.integrate(depth, K, T_W_C);
    }
    const Comparison c = compare(gpu.read_all(), cpu.read_all());
    std::printf("[parity] %-20s %-8s cap=%g: %lld observed of %lld voxels, %lld disagree, max |Δ| %.2e m\n",
                ts.name.c_str(), to_string(pc.merge), pc.max_weight, (long long)c.observed, (long long)c.voxels,
                (long long)c.disagreements, c.max_diff_m);
    EXPECT_GT(c.observed, c.voxels / 20) << ts.name << ": the views should observe a good part of the volume";
    EXPECT_LE(double(c.disagreements), kAllowedDisagreementFraction * double(c.voxels)) << ts.name;
    EXPECT_EQ(gpu.frames_integrated(), 3);
  }
}

INSTANTIATE_TEST_SUITE_P(Schemes, IntegrationParity,
                         ::testing::Values(ParityCase{MergeScheme::kAverage, 0.0},
                                           ParityCase{MergeScheme::kMinimum, 0.0},
                                           ParityCase{MergeScheme::kExp, 0.0},
                                           ParityCase{MergeScheme::kAverage, 2.0},
                                           ParityCase{MergeScheme::kExp, 1.5}),
                         [](const ::testing::TestParamInfo<ParityCase>& param_info) {
                           return std::string(to_string(param_info.param.merge)) +
                                  (param_info.param.max_weight > 0 ? "_capped" : "");
                         });

// A device whose bindings hold only 8 x-planes of the 64³ volume: 8 slabs, same answer.
class MultiSlabParity : public testing::VulkanTest {
 protected:
  EngineOptions options() const override {
    EngineOptions o = testing::validated_options();
    o.max_storage_buffer_range_override = 8 * 64 * 64 * 8;  // 8 planes of 64×64 (tsdf, weight)
    return o;
  }
};

TEST_F(MultiSlabParity, SlabsSplitTheVolumeWithoutSeams) {
  const Intrinsics K = small_camera();
  const auto ts = analytic_scenes()[1];
  const VolumeConfig config = small_volume(MergeScheme::kExp);
  TsdfVolume gpu(*engine, config);
  EXPECT_EQ(gpu.layout().slab_count, 8);
  CpuTsdfVolume cpu(config);
  for (const auto& T_W_C : three_views()) {
    const DepthImage depth = render_depth(ts.scene, K, T_W_C, 0.1, 3.0);
    gpu.integrate(depth, K, T_W_C);
    cpu.integrate(depth, K, T_W_C);
  }
  const Comparison c = compare(gpu.read_all(), cpu.read_all());
  EXPECT_LE(double(c.disagreements), kAllowedDisagreementFraction * double(c.voxels));
  // A sub-box straddling slab boundaries reads the same voxels as the whole volume.
  const VolumeData all = gpu.read_all();
  const VolumeData box = gpu.read({5, 10, 3}, {20, 30, 40});
  for (int64_t i = 0; i < 20; ++i)
    for (int64_t j = 0; j < 30; ++j)
      for (int64_t k = 0; k < 40; ++k) {
        const auto src = static_cast<size_t>(config.linear_index(5 + i, 10 + j, 3 + k));
        const auto dst = static_cast<size_t>(box.index(i, j, k));
        ASSERT_EQ(box.tsdf_m[dst], all.tsdf_m[src]);
        ASSERT_EQ(box.weight[dst], all.weight[src]);
      }
}

// True projective distance of voxel centre p_W seen from the camera at T_W_C: the distance along
// the ray from the camera through p_W between p_W and the first surface hit; also |cos| of the
// angle between the ray and the surface normal there.
struct TrueProjective {
  double sdf_m;
  double cos_incidence;
};
std::optional<TrueProjective> true_projective_distance(const Scene& scene, const Eigen::Matrix4d& T_W_C,
                                                       const Eigen::Vector3d& p_W) {
  const Eigen::Vector3d o_W = T_W_C.topRightCorner<3, 1>();
  const Eigen::Vector3d ray = p_W - o_W;
  const auto t = scene.intersect_ray(o_W, ray.normalized());
  if (!t) return std::nullopt;
  const Eigen::Vector3d n = scene.sdf_gradient(o_W + *t * ray.normalized());
  return TrueProjective{*t - ray.norm(), std::abs(n.dot(ray.normalized()))};
}

// Nearest-pixel lookup reads the depth of a ray up to half a pixel away; where the ray grazes the
// surface that depth differs from the voxel's own ray by ≈ footprint·tan(incidence), which exceeds
// half a voxel beyond ~70° at these settings. Such voxels (the sphere's limb) are counted apart.
constexpr double kGrazingCosine = 0.35;  // incidence angles beyond ≈ 70° are "grazing"

// Noise-free single views of a plane and of a sphere: each observed voxel within the band holds
// the true projective distance to within half a voxel (the only error left is the nearest-pixel
// lookup of the depth).
TEST_F(IntegrationTest, SingleViewMatchesTrueProjectiveDistanceWithinHalfAVoxel) {
  Intrinsics K = small_camera();
  K.width = 320; K.height = 240; K.fx = K.fy = 280; K.cx = 159.5; K.cy = 119.5;
  const Eigen::Matrix4d T_W_C = look_at_T_W_C({0.10, -0.15, 0.70}, {0, 0, 0}, Eigen::Vector3d::UnitZ());
  Plane plane;
  plane.normal_W = Eigen::Vector3d(0.2, 0.1, 1.0).normalized();
  Sphere sphere;
  sphere.center_W = Eigen::Vector3d(0, 0, 0.05);
  sphere.radius_m = 0.12;
  for (const auto& [name, scene] : {std::pair<const char*, Scene>{"plane", Scene({Solid(plane)})},
                                    std::pair<const char*, Scene>{"sphere", Scene({Solid(sphere)})}}) {
    const VolumeConfig config = small_volume(MergeScheme::kAverage);
    TsdfVolume gpu(*engine, config);
    gpu.integrate(render_depth(scene, K, T_W_C, 0.1, 3.0), K, T_W_C);
    const VolumeData data = gpu.read_all();
    const double half_voxel_m = 0.5 * config.voxel_size_m;
    int64_t in_band = 0, within = 0, grazing = 0;
    double max_err = 0, sum_err = 0;
    for (int64_t i = 0; i < config.dims[0]; ++i)
      for (int64_t j = 0; j < config.dims[1]; ++j)
        for (int64_t k = 0; k < config.dims[2]; ++k) {
          const auto v = static_cast<size_t>(config.linear_index(i, j, k));
          if (data.weight[v] <= 0) continue;
          const Eigen::Vector3d p_W = config.voxel_center_m(i, j, k);
          const auto truth = true_projective_distance(scene, T_W_C, p_W);
          // Within the band: true distance well inside (−μ, μ), so truncation plays no part.
          if (!truth || std::abs(truth->sdf_m) > config.truncation_distance_m - half_voxel_m) continue;
          if (truth->cos_incidence < kGrazingCosine) {
            ++grazing;
            continue;
          }
          ++in_band;
          const double err = std::abs(data.tsdf_m[v] - truth->sdf_m);
          within += err <= half_voxel_m;
          max_err = std::max(max_err, err);
          sum_err += err;
        }
    std::printf("[accuracy] %s: %lld voxels in band (+%lld at grazing incidence, not counted), %lld within half a "
                "voxel, mean |err| %.2f mm, max %.2f mm\n",
                name, (long long)in_band, (long long)grazing, (long long)within, 1e3 * sum_err / double(in_band),
                1e3 * max_err);
    EXPECT_GT(in_band, 1000);
    EXPECT_EQ(within, in_band) << name << ": max error " << max_err << " m";
  }
}

// The effect the paper relies on (Oleynikova et al.): with many viewpoints, minimum merging
// approaches the Euclidean distance, while averaging keeps the projective overestimate.
TEST_F(IntegrationTest, MinimumMergingApproachesEuclideanDistanceBetterThanAveraging) {
  const Intrinsics K = small_camera();
  Plane floor;
  floor.point_W = Eigen::Vector3d(0, 0, -0.10);
  Sphere sphere;
  sphere.center_W = Eigen::Vector3d(0, 0, 0.02);
  sphere.radius_m = 0.09;
  const Scene scene({Solid(floor), Solid(sphere)});
  const auto views = orbit_trajectory({0, 0, 0}, 0.55, 0.45, 0, 345, 24);
  double mae[3] = {0, 0, 0};
  for (const MergeScheme merge : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    const VolumeConfig config = small_volume(merge);
    TsdfVolume gpu(*engine, config);
    for (const auto& T_W_C : views) gpu.integrate(render_depth(scene, K, T_W_C, 0.1, 3.0), K, T_W_C);
    const VolumeData data = gpu.read_all();
    double sum = 0;
    int64_t n = 0;
    for (int64_t i = 0; i < config.dims[0]; ++i)
      for (int64_t j = 0; j < config.dims[1]; ++j)
        for (int64_t k = 0; k < config.dims[2]; ++k) {
          const auto v = static_cast<size_t>(config.linear_index(i, j, k));
          const double truth = scene.signed_distance(config.voxel_center_m(i, j, k));
          // Observed voxels in front of the surface inside the band (the free-space side, where
          // a projective distance can only overestimate the Euclidean one).
          if (data.weight[v] <= 0 || truth < 0 || truth > 0.8 * config.truncation_distance_m) continue;
          sum += std::abs(data.tsdf_m[v] - truth);
          ++n;
        }
    mae[static_cast<int>(merge)] = sum / double(n);
    std::printf("[euclidean] %-8s over %zu views: MAE vs Euclidean SDF %.2f mm over %lld voxels\n", to_string(merge),
                views.size(), 1e3 * mae[static_cast<int>(merge)], (long long)n);
  }
  EXPECT_LT(mae[1], mae[0]) << "minimum merging should approach the Euclidean distance better than averaging";
  EXPECT_LT(mae[1], 0.8 * mae[0]);
  EXPECT_LT(mae[2], mae[0]) << "exp weighting should lie between average and minimum";
}

TEST_F(IntegrationTest, InvalidDepthPixelsAreSkipped) {
  const Intrinsics K = small_camera();
  const Eigen::Matrix4d T_W_C = three_views()[0];
  const VolumeConfig config = small_volume(MergeScheme::kAverage);
  TsdfVolume gpu(*engine, config);
  IntegrationParams params;
  params.max_depth_m = 2.0;
  DepthImage depth;
  depth.width = K.width;
  depth.height = K.height;
  const float bad[] = {0.0f, std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                       -std::numeric_limits<float>::infinity(), -0.5f, 2.5f};
  for (int p = 0; p < K.width * K.height; ++p) depth.depth_m.push_back(bad[p % 6]);
  gpu.integrate(depth, K, T_W_C, params);
  const VolumeData data = gpu.read_all();
  for (float w : data.weight) ASSERT_EQ(w, 0.0f);
  for (float t : data.tsdf_m) ASSERT_EQ(t, float(config.truncation_distance_m));
  EXPECT_EQ(gpu.frames_integrated(), 1);
}

TEST_F(IntegrationTest, ResetMakesEveryVoxelUnobserved) {
  const Intrinsics K = small_camera();
  const auto ts = analytic_scenes()[0];
  TsdfVolume gpu(*engine, small_volume(MergeScheme::kMinimum));
  gpu.integrate(render_depth(ts.scene, K, three_views()[0], 0.1, 3.0), K, three_views()[0]);
  gpu.reset();
  for (float w : gpu.read_all().weight) ASSERT_EQ(w, 0.0f);
  EXPECT_EQ(gpu.frames_integrated(), 0);
}

}  // namespace
}  // namespace forcefield
