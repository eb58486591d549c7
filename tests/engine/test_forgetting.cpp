// Forgetting (IntegrationParams::forget_rate, docs/merging.md "Forgetting"): the rule on the CPU
// reference against its definition; the GPU (shaders/merge.glsl) against the reference for every
// scheme and storage; a ghost that stays without forgetting and clears with it; a static, noisy
// scene that keeps its accuracy with forgetting on; and forget_rate = 0 bit for bit as before.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>
#include <vector>

#include "forcefield/cpu_projective_integrator.h"
#include "forcefield/cpu_tsdf_volume.h"
#include "forcefield/depth_pyramid.h"
#include "forcefield/error.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "integration_parity.h"
#include "scene/d435_noise.h"
#include "test_scenes.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using testing::kAllowedDisagreementFraction;
using testing::small_camera;
using testing::small_volume;
using testing::three_views;

constexpr double kMu = 0.05;          // μ of small_volume(), metres
constexpr double kRate = 0.5;         // the forgetting rate the tests use (exact in fixed point)
constexpr double kThresholdMu = 0.5;  // δ/μ, the default: δ = μ/2
constexpr int kFramesWithBox = 12;    // the obstacle is seen this many frames, then leaves
constexpr int kFramesAfterBox = 12;   // frames fused after it has left
// With weight ≤ kFramesWithBox (one per frame; exp weights are ≤ 1) and keep = ½, a voxel clears
// after ⌈log2(12)⌉ = 4 contradictions; the three views each see the box's place, so 4 frames — the
// bound allows one more round of the three views.
constexpr int kClearWithinFrames = 7;
// A ghost voxel: observed, tsdf < this, and more than kGhostFloorMarginM from the floor (the only
// solid left), so nothing but the departed box can explain it. Forgetting's evidence is free space
// all around within δ (= μ/2 here), read conservatively from the depth pyramid, so near the floor a
// departed surface can only be told from the floor farther than about 1.5 δ from it (closer,
// average and exp merge the ghost away at their own pace and minimum keeps it: docs/merging.md).
constexpr double kGhostTsdfM = 0.5 * kMu;
constexpr double kGhostFloorMarginM = 2 * kMu;
// The static scene's mean |tsdf − analytic| over band voxels may grow by at most this with
// forgetting on (measured: see StaticNoisySceneKeepsItsAccuracy's output).
constexpr double kStaticAccuracyToleranceM = 0.5e-3;  // 0.5 mm

Plane floor_plane() {
  Plane floor;
  floor.point_W = Eigen::Vector3d(0, 0, -0.06);
  floor.normal_W = Eigen::Vector3d::UnitZ();
  return floor;
}

Box obstacle() {
  Box box;
  box.center_W = Eigen::Vector3d(0.0, 0.02, 0.0);
  box.size_m = Eigen::Vector3d(0.20, 0.16, 0.12);
  return box;
}

Scene with_box() { return Scene({Solid(floor_plane()), Solid(obstacle())}); }
Scene floor_only() { return Scene({Solid(floor_plane())}); }

Eigen::Matrix4d view(int frame) { return three_views()[size_t(frame) % 3]; }

int64_t ghost_voxels(const VolumeConfig& config, const VolumeData& data) {
  const Scene floor = floor_only();
  int64_t ghosts = 0;
  for (int64_t i = 0; i < config.dims[0]; ++i) {
    for (int64_t j = 0; j < config.dims[1]; ++j) {
      for (int64_t k = 0; k < config.dims[2]; ++k) {
        const size_t v = size_t(config.linear_index(i, j, k));
        if (data.weight[v] <= 0 || data.tsdf_m[v] >= kGhostTsdfM) continue;
        if (floor.signed_distance(config.voxel_center_m(i, j, k)) > kGhostFloorMarginM) ++ghosts;
      }
    }
  }
  return ghosts;
}

// ---------------------------------------------------------------------------------------------
// The rule on the CPU reference.

ForgetFixedPoint forgetting(double rate, double threshold_mu = kThresholdMu) {
  IntegrationParams p;
  p.forget_rate = rate;
  p.forget_threshold_mu = threshold_mu;
  return forget_fixed_point(p);
}

TEST(ForgettingRule, FixedPointIsExactForDyadicValuesAndZeroIsOff) {
  EXPECT_EQ(forgetting(0.0).rate_q, 0u);
  EXPECT_EQ(forgetting(1e-6).rate_q, 0u) << "a rate that rounds to 0 is off";
  EXPECT_EQ(forgetting(0.5).rate_q, 2048u);
  EXPECT_EQ(forgetting(0.5).keep(), 0.5);
  EXPECT_EQ(forgetting(0.25).keep(), 0.75);
  EXPECT_EQ(forgetting(0.9999999).rate_q, 4095u) << "clamped below 1";
  EXPECT_EQ(forgetting(0.5, 0.25).threshold_q, 512u);
  EXPECT_EQ(forgetting(0.5, 0.25).threshold_m(kMu), 0.25 * kMu);
  for (double bad : {-0.1, 1.0, 2.0, double(NAN), double(INFINITY)}) {
    IntegrationParams p;
    p.forget_rate = bad;
    EXPECT_THROW(validate(p), Error) << bad;
  }
  for (double bad : {-0.1, 2.0, double(NAN)}) {
    IntegrationParams p;
    p.forget_threshold_mu = bad;
    EXPECT_THROW(validate(p), Error) << bad;
  }
}

TEST(ForgettingRule, FreeSpaceAllAroundASurfaceVoxelDecaysItsWeightUntilItClears) {
  const ForgetFixedPoint q = forgetting(kRate);  // δ = μ/2
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    const VolumeConfig config = small_volume(scheme);
    double tsdf = 0.01, weight = 10.0;
    // tsdf < δ and free all around: the evidence is not merged; the value stays, the weight halves.
    for (double expected : {5.0, 2.5, 1.25}) {
      merge_observation(config, kMu, tsdf, weight, q, true);
      EXPECT_EQ(tsdf, 0.01) << to_string(scheme);
      EXPECT_EQ(weight, expected) << to_string(scheme);
    }
    // 1.25 · ½ < 1: the history is dropped and the free observation is the voxel's first.
    merge_observation(config, kMu, tsdf, weight, q, true);
    EXPECT_DOUBLE_EQ(tsdf, kMu) << to_string(scheme);  // exp: (w·μ)/w
    EXPECT_EQ(weight, observation_weight(scheme, kMu, kMu, config.exp_n)) << to_string(scheme);
    // Without forgetting the same observations never clear a minimum voxel.
    double t0 = 0.01, w0 = 10.0;
    for (int f = 0; f < 100; ++f) merge_observation(config, kMu, t0, w0, {}, true);
    if (scheme == MergeScheme::kMinimum) {
      EXPECT_EQ(t0, 0.01) << "the ghost of minimum merging";
    }
  }
}

TEST(ForgettingRule, AFreeRayIsNoEvidenceUnlessFreeSpaceIsAllAroundAndTheVoxelHoldsASurface) {
  const ForgetFixedPoint q = forgetting(kRate, 0.25);  // δ = 1.25 cm
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    const VolumeConfig config = small_volume(scheme);
    // (stored tsdf, free all around): a ray that passes a surface voxel without free space all
    // around it (a static edge seen at a grazing angle), or a voxel that holds only free space
    // (tsdf at μ), merges exactly as without forgetting.
    for (const auto& [t_start, around] :
         {std::pair{0.01, false}, std::pair{0.04, false}, std::pair{-0.01, false}, std::pair{kMu, true}}) {
      double t1 = t_start, w1 = 4.0, t2 = t_start, w2 = 4.0;
      merge_observation(config, kMu, t1, w1, q, around);
      merge_observation(config, kMu, t2, w2, {}, around);
      EXPECT_EQ(t1, t2) << to_string(scheme) << " " << t_start;
      EXPECT_EQ(w1, w2) << to_string(scheme) << " " << t_start;
    }
    // A voxel holding a surface farther than δ (2 cm here), with free space all around within
    // that distance (the caller tests the square with r = max(δ, tsdf)): the surface it claims is
    // not there, and its weight decays as for one nearer than δ.
    double t = 0.02, w = 4.0;
    merge_observation(config, kMu, t, w, q, true);
    EXPECT_EQ(t, 0.02) << to_string(scheme);
    EXPECT_EQ(w, 2.0) << to_string(scheme);
  }
}

TEST(ForgettingRule, ASurfaceInAVoxelThatHasSeenOnlyFreeSpaceIsItsFirstObservation) {
  const ForgetFixedPoint q = forgetting(kRate);
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    const VolumeConfig config = small_volume(scheme);
    double tsdf = kMu * (1 - 1e-7), weight = 30.0;  // a running mean of +μ, a few ulps below μ
    merge_observation(config, 0.004, tsdf, weight, q);
    EXPECT_DOUBLE_EQ(tsdf, 0.004) << to_string(scheme);
    EXPECT_EQ(weight, observation_weight(scheme, 0.004, kMu, config.exp_n)) << to_string(scheme);
    // Without forgetting average keeps 30 frames of +μ in the mean.
    double t0 = kMu, w0 = 30.0;
    merge_observation(config, 0.004, t0, w0, {});
    if (scheme == MergeScheme::kAverage) {
      EXPECT_NEAR(t0, (30 * kMu + 0.004) / 31, 1e-12);
    }
  }
  // Observations of voxels that hold a surface merge exactly as without forgetting.
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    const VolumeConfig config = small_volume(scheme);
    for (const auto& [t_start, f] : {std::pair{0.02, 0.015}, std::pair{kMu, kMu}, std::pair{-0.03, -0.04},
                                     std::pair{0.03, -0.04}, std::pair{0.04, 0.0}}) {
      double t1 = t_start, w1 = 4.0, t2 = t_start, w2 = 4.0;
      merge_observation(config, f, t1, w1, q);
      merge_observation(config, f, t2, w2, {});
      EXPECT_EQ(t1, t2) << to_string(scheme) << " " << t_start << " " << f;
      EXPECT_EQ(w1, w2) << to_string(scheme) << " " << t_start << " " << f;
    }
  }
}

TEST(ForgettingRule, FreeAllAroundNeedsTheWholeSquareValidAndDeltaBeyondTheVoxel) {
  // 160×120 camera, every pixel at 2 m: a voxel at 1 m with δ = 0.1 m is free all around.
  const Intrinsics K = small_camera();
  DepthImage depth;
  depth.width = K.width;
  depth.height = K.height;
  depth.depth_m.assign(size_t(K.width) * size_t(K.height), 2.0f);
  auto free_at = [&](const DepthImage& d, double u, double v, double z, double delta) {
    const DepthPyramid p = DepthPyramid::build(d, IntegrationParams{0.1, 3.0});
    // The point on the ray through (u, v) at depth z.
    const double x = (u - K.cx) * z / K.fx, y = (v - K.cy) * z / K.fy;
    return confidently_free(p.free_tiles.data(), p.width_px, p.height_px, p.levels, K.fx, K.fy, u, v, x, y, z, delta);
  };
  EXPECT_TRUE(free_at(depth, 80, 60, 1.0, 0.1));
  EXPECT_FALSE(free_at(depth, 80, 60, 1.95, 0.1)) << "the surface is only 5 cm beyond";
  EXPECT_FALSE(free_at(depth, 5, 60, 1.0, 0.1)) << "the square (r = 14 px) leaves the image";
  // One pixel 10 px from the voxel's, nearer than z + δ, or invalid: not free all around.
  for (float bad : {1.05f, 0.0f}) {
    DepthImage d = depth;
    d.depth_m[size_t(60) * size_t(K.width) + 90] = bad;
    EXPECT_FALSE(free_at(d, 80, 60, 1.0, 0.1)) << bad;
  }
  // A ray that met nothing within the range (beyond max_depth_m = 3 m, or +inf: ROS REP 117) is
  // free up to 3 m: evidence for a voxel at 1 m, not for one whose z + δ passes 3 m; NaN and −inf
  // are not.
  for (float beyond : {5.0f, INFINITY}) {
    DepthImage d = depth;
    d.depth_m[size_t(60) * size_t(K.width) + 90] = beyond;
    EXPECT_TRUE(free_at(d, 80, 60, 1.0, 0.1)) << beyond;
    DepthImage all = depth;
    std::fill(all.depth_m.begin(), all.depth_m.end(), beyond);
    EXPECT_TRUE(free_at(all, 80, 60, 2.85, 0.1)) << beyond;
    EXPECT_FALSE(free_at(all, 80, 60, 2.95, 0.1)) << beyond << ": z + δ beyond the range";
  }
  for (float bad : {NAN, -INFINITY}) {
    DepthImage d = depth;
    d.depth_m[size_t(60) * size_t(K.width) + 90] = bad;
    EXPECT_FALSE(free_at(d, 80, 60, 1.0, 0.1)) << bad;
  }
  // A pixel the self-filter masked (the robot at 1.05 m, in front of z + δ): read as free to the
  // range by default, free only up to the robot with robot_blocks_forgetting.
  {
    DepthImage d = depth;
    d.depth_m[size_t(60) * size_t(K.width) + 90] = -1.05f;
    EXPECT_TRUE(free_at(d, 80, 60, 1.0, 0.1)) << "the robot's pixels are transparent by default";
    IntegrationParams blocking{0.1, 3.0};
    blocking.robot_blocks_forgetting = true;
    const DepthPyramid p = DepthPyramid::build(d, blocking);
    EXPECT_FALSE(confidently_free(p.free_tiles.data(), p.width_px, p.height_px, p.levels, K.fx, K.fy, 80, 60,
                                  (80 - K.cx) / K.fx, (60 - K.cy) / K.fy, 1.0, 0.1));
  }
  // The same pixel 40 px away is outside the square.
  DepthImage far = depth;
  far.depth_m[size_t(60) * size_t(K.width) + 120] = 1.05f;
  EXPECT_TRUE(free_at(far, 80, 60, 1.0, 0.1));
}

// ---------------------------------------------------------------------------------------------
// The GPU against the reference, and the effect.

class ForgettingGpu : public testing::VulkanTest {};

struct BoxRun {
  VolumeData gpu, cpu;
  std::vector<int64_t> ghosts_gpu;  // after each frame without the box
};

// Every kStripePeriodPx-th column of the frames after the box has left is replaced (see
// BeyondRangePixels…): narrower than any evidence square here (r = δ·f/z ≥ 5 px), so every square
// holds such a column, while 3 in 4 of the voxels' own rays stay measured (a voxel is visited
// through its own ray only; docs/merging.md "Forgetting").
constexpr int kStripePeriodPx = 4;
constexpr float kBeyondRangeDepthM = 10.0f;  // beyond IntegrationParams::max_depth_m (3 m) below

BoxRun run_box_leaves(Engine& engine, VolumeConfig config, double forget_rate,
                      std::optional<float> after_stripe_depth_m = std::nullopt, bool robot_blocks = false) {
  TsdfVolume gpu(engine, config);
  CpuTsdfVolume cpu(config);
  ProjectiveIntegrator integrator(engine, gpu);
  const CpuProjectiveIntegrator twin;
  const Intrinsics K = small_camera();
  IntegrationParams params{0.1, 3.0, forget_rate, kThresholdMu};
  params.robot_blocks_forgetting = robot_blocks;
  BoxRun run;
  const Scene before = with_box(), after = floor_only();
  for (int f = 0; f < kFramesWithBox + kFramesAfterBox; ++f) {
    const bool box = f < kFramesWithBox;
    DepthImage depth = render_depth(box ? before : after, K, view(f), 0.1, 3.0);
    if (!box && after_stripe_depth_m) {
      for (int v = 0; v < depth.height; ++v) {
        for (int u = 0; u < depth.width; u += kStripePeriodPx)
          depth.depth_m[size_t(v) * size_t(depth.width) + size_t(u)] = *after_stripe_depth_m;
      }
    }
    integrator.integrate(gpu, depth, K, view(f), params);
    twin.integrate(cpu, depth, K, view(f), params);
    if (!box) run.ghosts_gpu.push_back(ghost_voxels(config, gpu.read_all()));
  }
  run.gpu = gpu.read_all();
  run.cpu = cpu.read_all();
  return run;
}

// Every scheme in both storages: fn(config, label).
template <typename Fn>
void for_every_scheme_and_storage(Fn fn) {
  for (VoxelStorage storage : {VoxelStorage::kFloat32, VoxelStorage::kCompact16}) {
    for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
      VolumeConfig config = small_volume(scheme);
      config.storage = storage;
      fn(config, std::string(to_string(scheme)) + "/" + to_string(storage));
    }
  }
}

// The GPU's volume of a run within the parity tolerance of the CPU twin's.
void expect_matches_reference(const BoxRun& run, const std::string& label) {
  const double allowed = kAllowedDisagreementFraction * double(run.gpu.tsdf_m.size());
  EXPECT_LE(double(testing::compare(run.gpu, run.cpu).disagreements), allowed) << label << ": GPU vs reference";
}

TEST_F(ForgettingGpu, TheGhostOfADepartedBoxStaysWithoutForgettingAndClearsWithIt) {
  for_every_scheme_and_storage([&](const VolumeConfig& config, const std::string& label) {
    const BoxRun off = run_box_leaves(*engine, config, 0.0);
    const BoxRun on = run_box_leaves(*engine, config, kRate);
    expect_matches_reference(on, label);
    expect_matches_reference(off, label);
    std::printf(
        "[forgetting %s] ghost voxels after 1, 4, %d, %d frames: off %lld %lld %lld %lld, on %lld %lld %lld %lld\n",
        label.c_str(), kClearWithinFrames, kFramesAfterBox, (long long)off.ghosts_gpu[0], (long long)off.ghosts_gpu[3],
        (long long)off.ghosts_gpu[kClearWithinFrames - 1], (long long)off.ghosts_gpu.back(),
        (long long)on.ghosts_gpu[0], (long long)on.ghosts_gpu[3], (long long)on.ghosts_gpu[kClearWithinFrames - 1],
        (long long)on.ghosts_gpu.back());
    ASSERT_GT(off.ghosts_gpu[0], 500) << label << ": the box must leave a ghost to clear";
    if (config.merge == MergeScheme::kMinimum) {
      EXPECT_EQ(off.ghosts_gpu.back(), off.ghosts_gpu[0]) << label << ": without forgetting minimum never clears";
    }
    EXPECT_EQ(on.ghosts_gpu[kClearWithinFrames - 1], 0) << label << ": cleared within " << kClearWithinFrames;
    EXPECT_EQ(on.ghosts_gpu.back(), 0) << label;
  });
}

TEST_F(ForgettingGpu, BeyondRangePixelsAreFreeSpaceEvidenceAndMissingOnesAreNot) {
  // After the box has left, every 4th column of each frame reads beyond the integration range
  // (10 m against max_depth_m = 3 m: the ray met nothing before 3 m) or reads nothing (0). Beyond
  // range is evidence that the rays are free up to max_depth_m, so the ghost clears as with fully
  // measured frames; a missing pixel is no evidence, so with minimum merging the ghost stays whole
  // (the test fails if beyond-range pixels were treated as missing, the rule before this one).
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    const VolumeConfig config = small_volume(scheme);
    const std::string label = to_string(scheme);
    const BoxRun beyond = run_box_leaves(*engine, config, kRate, kBeyondRangeDepthM);
    const BoxRun missing = run_box_leaves(*engine, config, kRate, 0.0f);
    expect_matches_reference(beyond, label);
    expect_matches_reference(missing, label);
    std::printf(
        "[forgetting %s, striped frames] ghost voxels after 1, %d, %d frames: beyond range %lld %lld %lld, "
        "missing %lld %lld %lld\n",
        label.c_str(), kClearWithinFrames, kFramesAfterBox, (long long)beyond.ghosts_gpu[0],
        (long long)beyond.ghosts_gpu[kClearWithinFrames - 1], (long long)beyond.ghosts_gpu.back(),
        (long long)missing.ghosts_gpu[0], (long long)missing.ghosts_gpu[kClearWithinFrames - 1],
        (long long)missing.ghosts_gpu.back());
    // A voxel is only visited through its own ray, so one whose ray falls on a replaced column in
    // each of the three views (about (1/4)³ = 1/64 of them) is never reconsidered: allow three
    // times that after all frames; everything else clears.
    const double unvisited_bound = 3.0 / 64.0 * double(beyond.ghosts_gpu[0]);
    EXPECT_LE(double(beyond.ghosts_gpu.back()), unvisited_bound) << label;
    EXPECT_LT(beyond.ghosts_gpu[kClearWithinFrames - 1], beyond.ghosts_gpu[0] / 3) << label;
    ASSERT_GT(missing.ghosts_gpu[0], 500) << label;
    if (scheme == MergeScheme::kMinimum) {
      EXPECT_EQ(missing.ghosts_gpu.back(), missing.ghosts_gpu[0]) << label << ": no evidence, nothing forgotten";
    }
  }
}

TEST_F(ForgettingGpu, RobotPixelsAreFreeSpaceEvidenceUnlessTheRobotBlocksForgetting) {
  // The striped frames again, the stripes now masked by the self-filter (−d: the robot 0.3 m in
  // front of the camera, nearer than everything). By default what the robot hides is read as free
  // to the range, so the volume is bit for bit the one with beyond-range stripes; with
  // robot_blocks_forgetting the robot's rays are free only up to it, so the volume is bit for bit
  // the one with missing stripes (the ghost of minimum merging stays whole). Masked pixels are
  // integrated in neither case.
  constexpr float kRobotDepthM = -0.3f;
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum}) {
    const VolumeConfig config = small_volume(scheme);
    const std::string label = to_string(scheme);
    const BoxRun beyond = run_box_leaves(*engine, config, kRate, kBeyondRangeDepthM);
    const BoxRun missing = run_box_leaves(*engine, config, kRate, 0.0f);
    const BoxRun robot = run_box_leaves(*engine, config, kRate, kRobotDepthM);
    const BoxRun blocked = run_box_leaves(*engine, config, kRate, kRobotDepthM, true);
    EXPECT_EQ(robot.gpu.tsdf_m, beyond.gpu.tsdf_m) << label;
    EXPECT_EQ(robot.gpu.weight, beyond.gpu.weight) << label;
    EXPECT_EQ(blocked.gpu.tsdf_m, missing.gpu.tsdf_m) << label;
    EXPECT_EQ(blocked.gpu.weight, missing.gpu.weight) << label;
    EXPECT_NE(robot.gpu.tsdf_m, blocked.gpu.tsdf_m) << label << ": the switch must change something here";
    expect_matches_reference(robot, label);
    expect_matches_reference(blocked, label);
    std::printf("[forgetting %s, robot stripes] ghost voxels after %d frames: transparent %lld, blocking %lld\n",
                label.c_str(), kFramesAfterBox, (long long)robot.ghosts_gpu.back(),
                (long long)blocked.ghosts_gpu.back());
  }
}

// The hidden decay (IntegrationParams::robot_hidden_decay_rate, docs/merging.md "What the robot
// hides"). After the box has left, the robot stands 0.3 m in front of each camera over the box's
// place: every pixel within kRobotDilationPx of where the box was seen is masked (−0.3 m), so no
// ray reaches the box's voxels and nothing but the decay can change them.
constexpr float kRobotDepthM = 0.3f;
constexpr int kRobotDilationPx = 8;
constexpr double kHiddenRate = 0.5;  // exact in fixed point; a weight ≤ 12 clears in 4 frames

DepthImage robot_over_box(DepthImage after, const DepthImage& with_box_depth) {
  const DepthImage& box = with_box_depth;
  std::vector<bool> seen(box.depth_m.size(), false);
  for (size_t p = 0; p < box.depth_m.size(); ++p) seen[p] = std::abs(box.depth_m[p] - after.depth_m[p]) > 1e-4f;
  for (int v = 0; v < after.height; ++v) {
    for (int u = 0; u < after.width; ++u) {
      bool near = false;
      for (int dv = -kRobotDilationPx; dv <= kRobotDilationPx && !near; ++dv) {
        for (int du = -kRobotDilationPx; du <= kRobotDilationPx && !near; ++du) {
          const int x = u + du, y = v + dv;
          near = x >= 0 && y >= 0 && x < after.width && y < after.height &&
                 seen[size_t(y) * size_t(after.width) + size_t(x)];
        }
      }
      if (near) after.depth_m[size_t(v) * size_t(after.width) + size_t(u)] = -kRobotDepthM;
    }
  }
  return after;
}

BoxRun run_box_leaves_behind_robot(Engine& engine, const VolumeConfig& config, double hidden_rate,
                                   bool culling = true) {
  TsdfVolume gpu(engine, config);
  CpuTsdfVolume cpu(config);
  ProjectiveIntegrator integrator(engine, gpu);
  integrator.set_block_culling(culling);
  const CpuProjectiveIntegrator twin;
  const Intrinsics K = small_camera();
  IntegrationParams params{0.1, 3.0};
  params.robot_hidden_decay_rate = hidden_rate;
  BoxRun run;
  for (int f = 0; f < kFramesWithBox + kFramesAfterBox; ++f) {
    const bool box = f < kFramesWithBox;
    const DepthImage with = render_depth(with_box(), K, view(f), 0.1, 3.0);
    const DepthImage depth = box ? with : robot_over_box(render_depth(floor_only(), K, view(f), 0.1, 3.0), with);
    integrator.integrate(gpu, depth, K, view(f), params);
    twin.integrate(cpu, depth, K, view(f), params);
    if (!box) run.ghosts_gpu.push_back(ghost_voxels(config, gpu.read_all()));
  }
  run.gpu = gpu.read_all();
  run.cpu = cpu.read_all();
  return run;
}

TEST(ForgettingRule, TheHiddenDecayFadesASurfaceAndLeavesFreeSpaceAndUnobservedVoxelsAlone) {
  IntegrationParams p;
  p.robot_hidden_decay_rate = 0.25;
  const ForgetFixedPoint q = forget_fixed_point(p);
  EXPECT_EQ(q.hidden_rate_q, 1024u);
  EXPECT_EQ(q.rate_q, 0u) << "independent of forgetting";
  EXPECT_EQ(q.hidden_keep(), 0.75);
  const VolumeConfig config = small_volume(MergeScheme::kMinimum);
  double tsdf = 0.01, weight = 1.6;
  hidden_decay(config, tsdf, weight, q);
  EXPECT_EQ(tsdf, 0.01);
  EXPECT_DOUBLE_EQ(weight, 1.2);
  hidden_decay(config, tsdf, weight, q);  // 0.9 < 1: unobserved again
  EXPECT_EQ(tsdf, 0.0);
  EXPECT_EQ(weight, 0.0);
  double free_tsdf = kMu, free_weight = 5.0;
  hidden_decay(config, free_tsdf, free_weight, q);
  EXPECT_EQ(free_weight, 5.0) << "free space the robot hides is kept (it can cause no force)";
  double none_tsdf = 0.0, none_weight = 0.0;
  hidden_decay(config, none_tsdf, none_weight, q);
  EXPECT_EQ(none_weight, 0.0);
  // Bad rates are refused.
  for (double bad : {-0.1, 1.0, std::nan("")}) {
    IntegrationParams b;
    b.robot_hidden_decay_rate = bad;
    EXPECT_THROW(validate(b), Error) << bad;
  }
}

TEST_F(ForgettingGpu, WhatTheRobotHidesStaysWithoutTheHiddenDecayAndFadesWithIt) {
  for_every_scheme_and_storage([&](const VolumeConfig& config, const std::string& label) {
    const BoxRun off = run_box_leaves_behind_robot(*engine, config, 0.0);
    const BoxRun on = run_box_leaves_behind_robot(*engine, config, kHiddenRate);
    expect_matches_reference(on, label);
    expect_matches_reference(off, label);
    std::printf(
        "[hidden decay %s] ghost voxels after 1, 4, %d frames behind the robot: off %lld %lld %lld, on %lld "
        "%lld %lld\n",
        label.c_str(), kFramesAfterBox, (long long)off.ghosts_gpu[0], (long long)off.ghosts_gpu[3],
        (long long)off.ghosts_gpu.back(), (long long)on.ghosts_gpu[0], (long long)on.ghosts_gpu[3],
        (long long)on.ghosts_gpu.back());
    ASSERT_GT(off.ghosts_gpu[0], 500) << label;
    EXPECT_EQ(off.ghosts_gpu.back(), off.ghosts_gpu[0]) << label << ": no ray reaches what the robot hides";
    EXPECT_EQ(on.ghosts_gpu[kClearWithinFrames - 1], 0) << label << ": faded within " << kClearWithinFrames;
  });
  // Culling off (every block on the per-voxel path) gives the same volume bit for bit: the cull
  // keeps every block behind the robot.
  const VolumeConfig config = small_volume(MergeScheme::kMinimum);
  const BoxRun culled = run_box_leaves_behind_robot(*engine, config, kHiddenRate, true);
  const BoxRun all = run_box_leaves_behind_robot(*engine, config, kHiddenRate, false);
  EXPECT_EQ(culled.gpu.tsdf_m, all.gpu.tsdf_m);
  EXPECT_EQ(culled.gpu.weight, all.gpu.weight);
}

TEST_F(ForgettingGpu, RateZeroIsBitForBitTheVolumeWithoutForgetting) {
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    const VolumeConfig config = small_volume(scheme);
    TsdfVolume plain(*engine, config), zero(*engine, config), unmasked(*engine, config);
    ProjectiveIntegrator a(*engine, plain), b(*engine, zero), c(*engine, unmasked);
    const Intrinsics K = small_camera();
    for (int f = 0; f < 6; ++f) {
      const DepthImage depth = render_depth(f < 3 ? with_box() : floor_only(), K, view(f), 0.1, 3.0);
      a.integrate(plain, depth, K, view(f), IntegrationParams{0.1, 3.0});
      b.integrate(zero, depth, K, view(f), IntegrationParams{0.1, 3.0, 1e-6});  // rounds to 0
      // The hidden decay on, but no pixel masked: nothing is hidden.
      IntegrationParams hidden{0.1, 3.0};
      hidden.robot_hidden_decay_rate = kHiddenRate;
      c.integrate(unmasked, depth, K, view(f), hidden);
    }
    const VolumeData x = plain.read_all(), y = zero.read_all(), z = unmasked.read_all();
    EXPECT_EQ(x.tsdf_m, y.tsdf_m) << to_string(scheme);
    EXPECT_EQ(x.weight, y.weight) << to_string(scheme);
    EXPECT_EQ(x.tsdf_m, z.tsdf_m) << to_string(scheme) << ": hidden decay without a masked pixel";
    EXPECT_EQ(x.weight, z.weight) << to_string(scheme);
  }
}

TEST_F(ForgettingGpu, StaticNoisySceneKeepsItsAccuracy) {
  // The box on the floor seen 24 times from the three views through the D435 model (σ ≈ 5 mm at
  // 0.7 m with this camera's 140 px, a tenth of μ): mean |tsdf − analytic sdf| over voxels observed
  // within the inner half of the band, forgetting off and on with the default threshold δ = μ/2.
  const Scene scene = with_box();
  const Intrinsics K = small_camera();
  D435NoiseParams noise;
  noise.seed = 7;
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    const VolumeConfig config = small_volume(scheme);
    double mean_error[2] = {0, 0};
    for (int mode = 0; mode < 2; ++mode) {
      TsdfVolume volume(*engine, config);
      ProjectiveIntegrator integrator(*engine, volume);
      for (int f = 0; f < 24; ++f) {
        const DepthImage depth = apply_d435_noise(render_depth(scene, K, view(f), 0.1, 3.0), K.fx, noise, uint64_t(f));
        // Forgetting with the default threshold (δ = μ/2).
        integrator.integrate(volume, depth, K, view(f), IntegrationParams{0.1, 3.0, mode == 1 ? kRate : 0.0});
      }
      const VolumeData data = volume.read_all();
      double sum = 0;
      int64_t count = 0;
      for (int64_t i = 0; i < config.dims[0]; ++i) {
        for (int64_t j = 0; j < config.dims[1]; ++j) {
          for (int64_t k = 0; k < config.dims[2]; ++k) {
            const size_t v = size_t(config.linear_index(i, j, k));
            const double sdf = scene.signed_distance(config.voxel_center_m(i, j, k));
            if (data.weight[v] <= 0 || std::abs(sdf) > 0.5 * kMu) continue;  // the inner band
            sum += std::abs(double(data.tsdf_m[v]) - sdf);
            ++count;
          }
        }
      }
      ASSERT_GT(count, 1000);
      mean_error[mode] = sum / double(count);
    }
    std::printf("[forgetting static %s] mean |tsdf - sdf| in the inner band: off %.3f mm, on %.3f mm\n",
                to_string(scheme), mean_error[0] * 1e3, mean_error[1] * 1e3);
    EXPECT_LE(mean_error[1], mean_error[0] + kStaticAccuracyToleranceM) << to_string(scheme);
  }
}

}  // namespace
}  // namespace forcefield
