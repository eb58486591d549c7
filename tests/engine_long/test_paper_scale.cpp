// The paper's setting on the real device: 512³ voxels over a 1.2 m cube, μ = 0.15 m, 32-bit
// distance and weight per voxel (1 GiB), which on lavapipe needs 8 slabs of 128 MiB.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <random>

#include "forcefield/cpu_projective_integrator.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/scene.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

constexpr double kGpuVsCpuToleranceM = 2e-4;           // 0.2 mm (float over a 1.2 m volume)
constexpr double kAllowedDisagreementFraction = 2e-3;  // pixel-boundary rounding, see test_integration
constexpr int kSampledVoxels = 200000;

class PaperScale : public testing::VulkanTest {};

TEST_F(PaperScale, Fuses512CubedAndMatchesTheCpuReferenceOnSampledVoxels) {
  VolumeConfig config = VolumeConfig::cube(512, 1.2, 0.15, Eigen::Vector3d(-0.6, -0.6, -0.3));
  config.merge = MergeScheme::kExp;
  TsdfVolume volume(*engine, config);
  ProjectiveIntegrator integrator(*engine, volume);
  std::printf("[512^3] layout: %lld slabs of %lld planes, %.0f MiB in all, device %s\n",
              (long long)volume.layout().slab_count, (long long)volume.layout().planes_per_slab,
              double(volume.layout().total_bytes) / (1 << 20), engine->device().name.c_str());
  if (engine->device().limits.max_storage_buffer_range <= (128ull << 20)) {
    EXPECT_GE(volume.layout().slab_count, 8);
  }

  const Intrinsics K = pinhole(615.0, 615.0, 319.5, 239.5, 640, 480);
  Plane table;  // z = 0, solid below
  Cylinder cylinder;
  cylinder.base_center_W = Eigen::Vector3d(0, 0, 0);
  cylinder.radius_m = 0.025;
  cylinder.height_m = 0.10;
  const Scene scene({Solid(table), Solid(cylinder)});
  const auto poses = orbit_trajectory({0, 0, 0.05}, 0.35, 0.30, 200, 340, 3);
  std::vector<DepthImage> frames;
  for (const auto& T_W_C : poses) {
    frames.push_back(render_depth(scene, K, T_W_C, 0.1, 3.0));
    const auto t0 = std::chrono::steady_clock::now();
    integrator.integrate(volume, frames.back(), K, T_W_C);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::printf("[512^3] frame %lld: %.1f ms host wall, %.1f ms GPU timestamps\n",
                (long long)volume.frames_integrated(), ms, integrator.last_integration_gpu_ms());
  }
  const VolumeData gpu = volume.read_all();

  // CPU reference for a random sample of voxels, each replaying every frame (observe + merge).
  std::mt19937_64 rng(42);
  std::uniform_int_distribution<int64_t> pick(0, 511);
  std::vector<Eigen::Matrix4d> T_C_W;
  for (const auto& T : poses) T_C_W.push_back(T.inverse());
  int64_t observed = 0, disagreements = 0;
  for (int s = 0; s < kSampledVoxels; ++s) {
    // Half the samples near the table top, where the surface is, half anywhere.
    const int64_t i = pick(rng), j = pick(rng);
    const int64_t k = (s % 2 == 0) ? 100 + pick(rng) % 100 : pick(rng);  // z ∈ [−0.07, 0.17] m
    double tsdf = config.truncation_distance_m, weight = 0;
    for (size_t f = 0; f < poses.size(); ++f) {
      const Observation obs = observe_voxel(config.voxel_center_m(i, j, k), T_C_W[f], frames[f], K, IntegrationParams{},
                                            config.truncation_distance_m);
      if (obs.valid) merge_observation(config, obs.sdf_m, tsdf, weight);
    }
    const auto v = static_cast<size_t>(config.linear_index(i, j, k));
    const bool cpu_obs = weight > 0, gpu_obs = gpu.weight[v] > 0;
    observed += cpu_obs;
    if (cpu_obs != gpu_obs || (cpu_obs && std::abs(gpu.tsdf_m[v] - tsdf) > kGpuVsCpuToleranceM)) ++disagreements;
  }
  std::printf("[512^3] %d sampled voxels, %lld observed, %lld disagree with the CPU reference\n", kSampledVoxels,
              (long long)observed, (long long)disagreements);
  EXPECT_GT(observed, kSampledVoxels / 10);
  EXPECT_LE(double(disagreements), kAllowedDisagreementFraction * kSampledVoxels);
}

}  // namespace
}  // namespace forcefield
