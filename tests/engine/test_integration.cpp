// GPU integration (shaders/integrate.comp) against the double-precision CPU reference and against
// the analytic signed distance of known scenes.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "forcefield/cpu_projective_integrator.h"
#include "forcefield/error.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "forcefield/voxel_codec.h"
#include "integration_parity.h"
#include "test_scenes.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using testing::analytic_scenes;
using testing::compare;
using testing::Comparison;
using testing::fuse_three_views;
using testing::kAllowedDisagreementFraction;
using testing::kGpuVsCpuToleranceM;
using testing::kGpuVsCpuWeightRelTolerance;
using testing::small_camera;
using testing::small_volume;
using testing::three_views;

// Voxels whose stored bits differ between two readbacks of the same box.
int64_t count_differing(const VolumeData& a, const VolumeData& b) {
  int64_t n = 0;
  for (size_t v = 0; v < a.tsdf_m.size(); ++v) n += a.tsdf_m[v] != b.tsdf_m[v] || a.weight[v] != b.weight[v];
  return n;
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
  for (const auto& ts : analytic_scenes()) {
    VolumeConfig config = small_volume(pc.merge);
    config.max_weight = pc.max_weight;
    TsdfVolume gpu(*engine, config);
    CpuTsdfVolume cpu(config);
    fuse_three_views(*engine, ts.scene, gpu, cpu);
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
                                           ParityCase{MergeScheme::kMinimum, 0.0}, ParityCase{MergeScheme::kExp, 0.0},
                                           ParityCase{MergeScheme::kAverage, 2.0}, ParityCase{MergeScheme::kExp, 1.5}),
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
  const auto ts = analytic_scenes()[1];
  const VolumeConfig config = small_volume(MergeScheme::kExp);
  TsdfVolume gpu(*engine, config);
  EXPECT_EQ(gpu.layout().slab_count, 8);
  CpuTsdfVolume cpu(config);
  fuse_three_views(*engine, ts.scene, gpu, cpu);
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

// A volume whose rows are not 16-byte aligned (nz = 22 is not a multiple of 4: integrate.comp
// reaches a quad's voxels one by one) and whose slabs hold 5 (float32) or 10 (compact16) planes,
// so 8³ blocks straddle slabs and some straddle three. Both launches of the per-block pass
// (indirect, and persistent workgroups looping over the list) and culling off give the same
// bits; the result matches the CPU reference.
constexpr std::array<int64_t, 3> kOddDims = {37, 29, 22};
class OddShapeParity : public testing::VulkanTest {
 protected:
  EngineOptions options() const override {
    EngineOptions o = testing::validated_options();
    o.max_storage_buffer_range_override = 5 * kOddDims[1] * kOddDims[2] * 8;  // 5 float32 planes
    return o;
  }
};

TEST_F(OddShapeParity, UnalignedRowsAndStraddlingSlabsMatchTheReference) {
  const auto ts = analytic_scenes()[1];
  const Intrinsics K = small_camera();
  for (const VoxelStorage storage : {VoxelStorage::kFloat32, VoxelStorage::kCompact16}) {
    for (const MergeScheme merge : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
      VolumeConfig config = small_volume(merge);
      config.dims = kOddDims;
      config.min_corner_m = Eigen::Vector3d(-0.18, -0.14, -0.11);
      config.storage = storage;
      TsdfVolume gpu(*engine, config);
      EXPECT_EQ(gpu.layout().planes_per_slab, storage == VoxelStorage::kFloat32 ? 5 : 10);
      TsdfVolume indirect(*engine, config), persistent(*engine, config), unculled(*engine, config);
      ProjectiveIntegrator gpu_integrator(*engine, gpu), indirect_integrator(*engine, indirect),
          persistent_integrator(*engine, persistent), unculled_integrator(*engine, unculled);
      indirect_integrator.set_dispatch(ProjectiveIntegrator::Dispatch::kIndirect);
      persistent_integrator.set_dispatch(ProjectiveIntegrator::Dispatch::kPersistent);
      unculled_integrator.set_block_culling(false);
      CpuTsdfVolume cpu(config);
      for (const auto& T_W_C : three_views()) {
        const DepthImage depth = render_depth(ts.scene, K, T_W_C, 0.1, 3.0);
        gpu_integrator.integrate(gpu, depth, K, T_W_C);
        indirect_integrator.integrate(indirect, depth, K, T_W_C);
        persistent_integrator.integrate(persistent, depth, K, T_W_C);
        unculled_integrator.integrate(unculled, depth, K, T_W_C);
        CpuProjectiveIntegrator().integrate(cpu, depth, K, T_W_C);
      }
      const std::string what = std::string(to_string(storage)) + " " + to_string(merge);
      const VolumeData result = gpu.read_all();
      EXPECT_EQ(count_differing(result, indirect.read_all()), 0) << what << ": indirect launch";
      EXPECT_EQ(count_differing(result, persistent.read_all()), 0) << what << ": persistent launch";
      EXPECT_EQ(count_differing(result, unculled.read_all()), 0) << what << ": culling off";
      const Comparison c =
          compare(result, cpu.read_all(), storage == VoxelStorage::kCompact16 ? 0x1p-10 : kGpuVsCpuWeightRelTolerance);
      std::printf("[odd shape] %-9s %-8s: %lld observed of %lld, %lld disagree, max |Δ| %.2e m\n", to_string(storage),
                  to_string(merge), (long long)c.observed, (long long)c.voxels, (long long)c.disagreements,
                  c.max_diff_m);
      EXPECT_GT(c.observed, c.voxels / 10) << what;
      EXPECT_LE(double(c.disagreements), kAllowedDisagreementFraction * double(c.voxels)) << what;
    }
  }
}

// The float32 quads move as one 64-bit u64vec4 where the device has shaderInt64 (lavapipe does)
// and as two vec4 otherwise, and on unaligned rows (nz % 4 != 0) voxel by voxel as one uint64_t
// or one vec2; both builds give the same bits, on both row layouts.
TEST_F(IntegrationTest, Int64AndThirtyTwoBitQuadAccessesGiveTheSameVolume) {
  if (engine->device().type == DeviceType::kCpu) {
    EXPECT_TRUE(engine->device().shader_int64) << "lavapipe has shaderInt64: the int64 build is the one tested";
  }
  EngineOptions o = testing::validated_options();
  o.use_shader_int64 = false;
  Engine engine32(o);
  EXPECT_FALSE(engine32.device().shader_int64);
  const auto ts = analytic_scenes()[0];
  const Intrinsics K = small_camera();
  for (const bool aligned : {true, false}) {
    for (const MergeScheme merge : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
      VolumeConfig config = small_volume(merge);
      if (!aligned) config.dims[2] = 62;  // rows of 62 voxels: the per-voxel path
      TsdfVolume a(*engine, config), b(engine32, config);
      ProjectiveIntegrator integrator_a(*engine, a), integrator_b(engine32, b);
      for (const auto& T_W_C : three_views()) {
        const DepthImage depth = render_depth(ts.scene, K, T_W_C, 0.1, 3.0);
        integrator_a.integrate(a, depth, K, T_W_C);
        integrator_b.integrate(b, depth, K, T_W_C);
      }
      const VolumeData va = a.read_all();
      EXPECT_EQ(count_differing(va, b.read_all()), 0) << to_string(merge) << (aligned ? " aligned" : " unaligned");
      EXPECT_GT(std::count_if(va.weight.begin(), va.weight.end(), [](float w) { return w > 0; }), 20000);
    }
  }
}

// Voxels loaded through the slab's texel view (the default) or its storage buffer, with either
// launch of the work lists (one workgroup per block, or a few workgroups each taking a contiguous
// run of the list): the same bits, for every scheme and both storages, on aligned and unaligned
// rows and blocks straddling slabs.
TEST_F(IntegrationTest, TexelAndStorageLoadsAndBothLaunchesGiveTheSameVolume) {
  EngineOptions o = testing::validated_options();
  o.max_storage_buffer_range_override = 256 * 1024;  // several slabs at 64³, blocks straddling two
  Engine slabbed(o);
  const auto ts = analytic_scenes()[0];
  const Intrinsics K = small_camera();
  for (const VoxelStorage storage : {VoxelStorage::kFloat32, VoxelStorage::kCompact16}) {
    for (const bool aligned : {true, false}) {
      for (const MergeScheme merge : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
        VolumeConfig config = small_volume(merge);
        config.storage = storage;
        if (!aligned) config.dims[2] = 62;
        const std::string what = std::string(to_string(merge)) + (aligned ? " aligned " : " unaligned ") +
                                 (storage == VoxelStorage::kCompact16 ? "compact16" : "float32");
        TsdfVolume texel(slabbed, config), stored(slabbed, config), indirect(slabbed, config);
        ASSERT_GT(texel.layout().slab_count, 1) << what;
        ProjectiveIntegratorOptions storage_loads;
        storage_loads.texel_voxel_loads = false;
        ProjectiveIntegrator via_texels(slabbed, texel), via_storage(slabbed, stored, storage_loads),
            one_group_per_block(slabbed, indirect);
        via_texels.set_dispatch(ProjectiveIntegrator::Dispatch::kPersistent);
        via_storage.set_dispatch(ProjectiveIntegrator::Dispatch::kPersistent);
        one_group_per_block.set_dispatch(ProjectiveIntegrator::Dispatch::kIndirect);
        for (const auto& T_W_C : three_views()) {
          const DepthImage depth = render_depth(ts.scene, K, T_W_C, 0.1, 3.0);
          via_texels.integrate(texel, depth, K, T_W_C);
          via_storage.integrate(stored, depth, K, T_W_C);
          one_group_per_block.integrate(indirect, depth, K, T_W_C);
        }
        const VolumeData a = texel.read_all();
        EXPECT_EQ(count_differing(a, stored.read_all()), 0) << what;
        EXPECT_EQ(count_differing(a, indirect.read_all()), 0) << what;
        EXPECT_GT(std::count_if(a.weight.begin(), a.weight.end(), [](float w) { return w > 0; }), 20000) << what;
      }
    }
  }
  EXPECT_EQ(slabbed.validation_message_count(), 0u);
}

// A volume whose slabs the host can map (lavapipe) is created by a host clear and read straight
// from its slabs; unmapped (a discrete GPU's memory, EngineOptions::map_device_memory = false) it
// is cleared by a device fill and read through a device copy into a staging buffer. Both give the
// same bits: whole volumes and boxes, both storages, on several slabs and unaligned rows, after
// integration, reset, write and a read before any frame.
TEST_F(IntegrationTest, MappedAndUnmappedSlabsReadTheSameVoxels) {
  EngineOptions o = testing::validated_options();
  o.map_device_memory = false;
  o.max_storage_buffer_range_override = 256 * 1024;  // several slabs at 64³
  Engine unmapped(o);
  EngineOptions m = testing::validated_options();
  m.max_storage_buffer_range_override = 256 * 1024;
  Engine mapped(m);
  const auto ts = analytic_scenes()[2];
  const Intrinsics K = small_camera();
  for (const VoxelStorage storage : {VoxelStorage::kFloat32, VoxelStorage::kCompact16}) {
    for (const bool aligned : {true, false}) {
      VolumeConfig config = small_volume(MergeScheme::kExp);
      config.storage = storage;
      if (!aligned) config.dims[2] = 62;
      TsdfVolume a(mapped, config), b(unmapped, config);
      EXPECT_GT(a.layout().slab_count, 1);
      EXPECT_EQ(count_differing(a.read_all(), b.read_all()), 0) << "fresh volumes";
      ProjectiveIntegrator integrator_a(mapped, a), integrator_b(unmapped, b);
      for (const auto& T_W_C : three_views()) {
        const DepthImage depth = render_depth(ts.scene, K, T_W_C, 0.1, 3.0);
        integrator_a.integrate(a, depth, K, T_W_C);
        integrator_b.integrate(b, depth, K, T_W_C);
      }
      const VolumeData va = a.read_all();
      EXPECT_EQ(count_differing(va, b.read_all()), 0) << to_string(storage) << (aligned ? " aligned" : " unaligned");
      EXPECT_GT(std::count_if(va.weight.begin(), va.weight.end(), [](float w) { return w > 0; }), 20000);
      const std::array<int64_t, 3> origin{5, 7, 3}, dims{40, 30, 50};
      EXPECT_EQ(count_differing(a.read(origin, dims), b.read(origin, dims)), 0) << "a box across slabs";
      // write() lands where read() finds it, on both paths.
      VolumeData box = a.read(origin, dims);
      for (float& t : box.tsdf_m) t *= 0.5f;
      a.write(box);
      b.write(box);
      EXPECT_EQ(count_differing(a.read_all(), b.read_all()), 0) << "after write";
      a.reset();
      b.reset();
      const VolumeData ra = a.read_all();
      EXPECT_EQ(count_differing(ra, b.read_all()), 0) << "after reset";
      EXPECT_EQ(std::count_if(ra.weight.begin(), ra.weight.end(), [](float w) { return w > 0; }), 0);
    }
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
  const Intrinsics K = pinhole(280, 280, 159.5, 119.5, 320, 240);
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
    ProjectiveIntegrator(*engine, gpu).integrate(gpu, render_depth(scene, K, T_W_C, 0.1, 3.0), K, T_W_C);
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
    std::printf(
        "[accuracy] %s: %lld voxels in band (+%lld at grazing incidence, not counted), %lld within half a "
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
    ProjectiveIntegrator integrator(*engine, gpu);
    for (const auto& T_W_C : views) integrator.integrate(gpu, render_depth(scene, K, T_W_C, 0.1, 3.0), K, T_W_C);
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
  const float bad[] = {0.0f,
                       std::numeric_limits<float>::quiet_NaN(),
                       std::numeric_limits<float>::infinity(),
                       -std::numeric_limits<float>::infinity(),
                       -0.5f,
                       2.5f};
  for (int p = 0; p < K.width * K.height; ++p) depth.depth_m.push_back(bad[p % 6]);
  ProjectiveIntegrator(*engine, gpu).integrate(gpu, depth, K, T_W_C, params);
  const VolumeData data = gpu.read_all();
  for (float w : data.weight) ASSERT_EQ(w, 0.0f);
  for (float t : data.tsdf_m) ASSERT_EQ(t, float(config.truncation_distance_m));
  EXPECT_EQ(gpu.frames_integrated(), 1);
}

TEST_F(IntegrationTest, ResetMakesEveryVoxelUnobserved) {
  const Intrinsics K = small_camera();
  const auto ts = analytic_scenes()[0];
  TsdfVolume gpu(*engine, small_volume(MergeScheme::kMinimum));
  ProjectiveIntegrator(*engine, gpu)
      .integrate(gpu, render_depth(ts.scene, K, three_views()[0], 0.1, 3.0), K, three_views()[0]);
  gpu.reset();
  for (float w : gpu.read_all().weight) ASSERT_EQ(w, 0.0f);
  EXPECT_EQ(gpu.frames_integrated(), 0);
}

}  // namespace
}  // namespace forcefield

namespace forcefield {
namespace {

// ---- block culling (shaders/cull.comp) ----------------------------------------------------------

// A depth image with holes of every kind the cull must respect: whole invalid 8×8 tiles, single
// invalid pixels, NaN and a pixel beyond the depth range.
DepthImage with_holes(DepthImage depth) {
  for (int v = 0; v < depth.height; ++v) {
    for (int u = 0; u < depth.width; ++u) {
      float& d = depth.depth_m[static_cast<size_t>(v) * depth.width + u];
      if (((u / 8) + 3 * (v / 8)) % 7 == 0) d = 0.0f;  // invalid tiles
      if ((u * 31 + v * 17) % 53 == 0) d = NAN;        // scattered invalid pixels
      if ((u * 13 + v * 7) % 97 == 0) d = 50.0f;       // beyond max_depth_m
    }
  }
  return depth;
}

TEST_F(IntegrationTest, BlockCullingExercisesEveryClassAndChangesNoVoxel) {
  const Intrinsics K = small_camera();
  const IntegrationParams params{0.1, 3.0};
  int64_t skipped = 0, free_space = 0, general = 0;
  for (const auto& ts : analytic_scenes()) {
    for (const MergeScheme merge : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
      const VolumeConfig config = small_volume(merge);
      TsdfVolume gpu(*engine, config);
      TsdfVolume unculled(*engine, config);
      ProjectiveIntegrator integrator(*engine, gpu), unculled_integrator(*engine, unculled);
      unculled_integrator.set_block_culling(false);
      CpuTsdfVolume cpu(config);
      const auto views = three_views();
      for (size_t view = 0; view < views.size(); ++view) {
        const Eigen::Matrix4d& T_W_C = views[view];
        // The first view is hole-free (free-space blocks need every footprint pixel valid).
        const DepthImage clean = render_depth(ts.scene, K, T_W_C, 0.1, 3.0);
        const DepthImage depth = view == 0 ? clean : with_holes(clean);
        integrator.integrate(gpu, depth, K, T_W_C, params);
        unculled_integrator.integrate(unculled, depth, K, T_W_C, params);
        CpuProjectiveIntegrator().integrate(cpu, depth, K, T_W_C, params);
        const auto stats = integrator.last_block_stats();
        if (engine->device().type == DeviceType::kCpu) {
          ASSERT_TRUE(stats.available) << "lavapipe's block buffer is host-visible";
        }
        EXPECT_EQ(stats.skipped + stats.free_space + stats.general, stats.available ? 8 * 8 * 8 : 0);
        skipped += stats.skipped;
        free_space += stats.free_space;
        general += stats.general;
      }
      // Culling decides only which path a voxel takes, never its value: bit-identical volumes.
      const VolumeData culled = gpu.read_all(), all = unculled.read_all();
      EXPECT_EQ(count_differing(culled, all), 0)
          << ts.name << " " << to_string(merge) << ": voxels that culling changed";
      const Comparison c = compare(culled, cpu.read_all());
      EXPECT_LE(double(c.disagreements), kAllowedDisagreementFraction * double(c.voxels))
          << ts.name << " " << to_string(merge);
    }
  }
  std::printf("[cull] blocks over all frames: %lld skipped, %lld free space, %lld general\n", (long long)skipped,
              (long long)free_space, (long long)general);
  if (engine->device().type == DeviceType::kCpu) {
    EXPECT_GT(skipped, 0);
    EXPECT_GT(free_space, 0);
    EXPECT_GT(general, 0);
  }
}

// A camera inside the volume, looking along a diagonal: blocks straddle the camera plane, lie
// behind it and cross the image border.
TEST_F(IntegrationTest, BlockCullingWithTheCameraInsideTheVolume) {
  const Intrinsics K = small_camera();
  const auto ts = analytic_scenes()[2];
  const VolumeConfig config = small_volume(MergeScheme::kExp);
  TsdfVolume gpu(*engine, config);
  TsdfVolume unculled(*engine, config);
  ProjectiveIntegrator integrator(*engine, gpu), unculled_integrator(*engine, unculled);
  unculled_integrator.set_block_culling(false);
  CpuTsdfVolume cpu(config);
  const std::vector<Eigen::Matrix4d> poses = {
      look_at_T_W_C({0.05, 0.02, 0.25}, {0.0, 0.0, 0.0}, Eigen::Vector3d::UnitY()),
      look_at_T_W_C({-0.10, 0.12, 0.20}, {0.3, -0.2, -0.05}, Eigen::Vector3d::UnitZ())};
  for (const auto& T_W_C : poses) {
    const DepthImage depth = render_depth(ts.scene, K, T_W_C, 0.05, 3.0);
    integrator.integrate(gpu, depth, K, T_W_C, IntegrationParams{0.05, 3.0});
    unculled_integrator.integrate(unculled, depth, K, T_W_C, IntegrationParams{0.05, 3.0});
    CpuProjectiveIntegrator().integrate(cpu, depth, K, T_W_C, IntegrationParams{0.05, 3.0});
  }
  const VolumeData culled = gpu.read_all(), all = unculled.read_all();
  EXPECT_EQ(count_differing(culled, all), 0) << "voxels that culling changed";
  const Comparison c = compare(culled, cpu.read_all());
  EXPECT_GT(c.observed, 0);
  EXPECT_LE(double(c.disagreements), kAllowedDisagreementFraction * double(c.voxels));
}

// ---- compact storage (VoxelStorage::kCompact16) -------------------------------------------------

// The device and the CPU reference round the same merged value through the same encoding; they
// differ only where float vs double merging lands on either side of a rounding boundary: one
// snorm16 step of tsdf (μ/32767 = 1.5 µm here) or one binary16 ulp of weight (2^-10 relative).
constexpr double kCompactWeightRelTolerance = 0x1p-10;

TEST_F(IntegrationTest, CompactStorageHalvesTheBytesAndMatchesTheCompactReference) {
  for (const MergeScheme merge : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    for (const auto& ts : analytic_scenes()) {
      VolumeConfig config = small_volume(merge);
      config.storage = VoxelStorage::kCompact16;
      TsdfVolume gpu(*engine, config);
      EXPECT_EQ(gpu.layout().bytes_per_voxel, 4u);
      EXPECT_EQ(gpu.layout().total_bytes, 64u * 64u * 64u * 4u);
      CpuTsdfVolume cpu(config);
      fuse_three_views(*engine, ts.scene, gpu, cpu);
      const Comparison c = compare(gpu.read_all(), cpu.read_all(), kCompactWeightRelTolerance);
      std::printf("[compact parity] %-20s %-8s: %lld observed, %lld disagree, max |Δ| %.2e m\n", ts.name.c_str(),
                  to_string(merge), (long long)c.observed, (long long)c.disagreements, c.max_diff_m);
      EXPECT_GT(c.observed, c.voxels / 20);
      EXPECT_LE(double(c.disagreements), kAllowedDisagreementFraction * double(c.voxels)) << ts.name;
    }
  }
}

// What 4 bytes cost against 8 on the same frames (the demo scene's figure is in docs/merging.md):
// the stored tsdf moves by rounding only, a few snorm16 steps after several frames.
constexpr double kCompactVsFloatToleranceM = 2e-5;  // 20 µm = 13 snorm16 steps at μ = 5 cm
constexpr double kCompactVsFloatWeightRel = 0x1p-9;

TEST_F(IntegrationTest, CompactStorageStaysWithinRoundingOfFloat32) {
  const Intrinsics K = small_camera();
  const auto ts = analytic_scenes()[1];
  for (const MergeScheme merge : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    VolumeConfig config = small_volume(merge);
    TsdfVolume full(*engine, config);
    config.storage = VoxelStorage::kCompact16;
    TsdfVolume compact(*engine, config);
    ProjectiveIntegrator full_integrator(*engine, full), compact_integrator(*engine, compact);
    for (const auto& T_W_C : three_views()) {
      const DepthImage depth = render_depth(ts.scene, K, T_W_C, 0.1, 3.0);
      full_integrator.integrate(full, depth, K, T_W_C);
      compact_integrator.integrate(compact, depth, K, T_W_C);
    }
    const VolumeData a = full.read_all(), b = compact.read_all();
    double max_diff_m = 0, max_wrel = 0;
    int64_t observed_mismatch = 0;
    for (size_t v = 0; v < a.tsdf_m.size(); ++v) {
      if ((a.weight[v] > 0) != (b.weight[v] > 0)) ++observed_mismatch;
      if (a.weight[v] > 0 && b.weight[v] > 0) {
        max_diff_m = std::max(max_diff_m, std::abs(double(a.tsdf_m[v]) - double(b.tsdf_m[v])));
        max_wrel = std::max(max_wrel, std::abs(double(a.weight[v]) - double(b.weight[v])) / double(a.weight[v]));
      }
    }
    std::printf("[compact vs float32] %-8s: max |Δtsdf| %.2e m, max relative Δweight %.2e\n", to_string(merge),
                max_diff_m, max_wrel);
    EXPECT_EQ(observed_mismatch, 0) << to_string(merge);
    EXPECT_LE(max_diff_m, kCompactVsFloatToleranceM) << to_string(merge);
    EXPECT_LE(max_wrel, kCompactVsFloatWeightRel) << to_string(merge);
  }
}

TEST_F(IntegrationTest, CompactWriteThenReadGivesTheEncodedValues) {
  VolumeConfig config = small_volume(MergeScheme::kAverage);
  config.storage = VoxelStorage::kCompact16;
  TsdfVolume gpu(*engine, config);
  VolumeData box = VolumeData::box({3, 40, 7}, {9, 11, 13});
  const auto mu = static_cast<float>(config.truncation_distance_m);
  for (size_t v = 0; v < box.tsdf_m.size(); ++v) {
    box.tsdf_m[v] = mu * std::sin(0.37f * float(v));
    box.weight[v] = v % 5 == 0 ? 0.0f : 0.013f * float(v);
  }
  gpu.write(box);
  const VolumeData back = gpu.read(box.origin, box.dims);
  for (size_t v = 0; v < box.tsdf_m.size(); ++v) {
    float t = 0, w = 0;
    codec::decode_voxel16(codec::encode_voxel16(box.tsdf_m[v], box.weight[v], mu), mu, t, w);
    ASSERT_EQ(back.weight[v], w) << v;
    ASSERT_EQ(back.tsdf_m[v], t) << v;
  }
}

// Compact slabs: a binding of 8 planes of 64×64 four-byte voxels splits the volume into 8.
class CompactMultiSlab : public testing::VulkanTest {
 protected:
  EngineOptions options() const override {
    EngineOptions o = testing::validated_options();
    o.max_storage_buffer_range_override = 8 * 64 * 64 * 4;
    return o;
  }
};

TEST_F(CompactMultiSlab, SlabsSplitTheCompactVolumeWithoutSeams) {
  const auto ts = analytic_scenes()[1];
  VolumeConfig config = small_volume(MergeScheme::kExp);
  config.storage = VoxelStorage::kCompact16;
  TsdfVolume gpu(*engine, config);
  EXPECT_EQ(gpu.layout().slab_count, 8);
  CpuTsdfVolume cpu(config);
  fuse_three_views(*engine, ts.scene, gpu, cpu);
  const Comparison c = compare(gpu.read_all(), cpu.read_all(), kCompactWeightRelTolerance);
  EXPECT_LE(double(c.disagreements), kAllowedDisagreementFraction * double(c.voxels));
}

}  // namespace
}  // namespace forcefield
