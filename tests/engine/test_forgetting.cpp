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
// Of the surface voxels the old "came" rule (kAlways) gives a box in the first frame it appears in
// front of a fixed camera, seen-through must give at least this fraction (it can lose only those
// whose surface point lies within kCameWindowPx of a pixel that did not see free space before).
constexpr double kCameSeenThroughFraction = 0.9;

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

// A K-sized image with every pixel at depth_m.
DepthImage constant_depth(const Intrinsics& K, float depth_m) {
  DepthImage d;
  d.width = K.width;
  d.height = K.height;
  d.depth_m.assign(size_t(K.width) * size_t(K.height), depth_m);
  return d;
}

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

TEST(ForgettingRule, CameAppliesOnlyWhereTheCallerAllowsIt) {
  // came = false (ForgetCame::kSeenThrough without the previous frame's evidence): the surface
  // merges into the free history as without forgetting.
  const ForgetFixedPoint q = forgetting(kRate);
  for (MergeScheme scheme : {MergeScheme::kAverage, MergeScheme::kMinimum, MergeScheme::kExp}) {
    const VolumeConfig config = small_volume(scheme);
    double t1 = kMu, w1 = 30.0, t2 = kMu, w2 = 30.0;
    merge_observation(config, 0.004, t1, w1, q, false, /*came=*/false);
    merge_observation(config, 0.004, t2, w2, {});
    EXPECT_EQ(t1, t2) << to_string(scheme);
    EXPECT_EQ(w1, w2) << to_string(scheme);
  }
}

TEST(ForgettingRule, SeenThroughAsksWhetherThePreviousFrameSawFreeSpaceWhereTheSurfaceIsNow) {
  // The previous frame: the same camera at the origin looking down +z at a wall 1 m away.
  const Intrinsics K = small_camera();
  const DepthImage wall = constant_depth(K, 1.0f);
  IntegrationParams params{0.1, 3.0, kRate, kThresholdMu};
  const DepthPyramid p = DepthPyramid::build(wall, params);
  CameReference reference;
  reference.width_px = p.width_px;
  reference.height_px = p.height_px;
  reference.K = K;
  reference.T_C_W = Eigen::Matrix4d::Identity();
  reference.free_to_m = p.free_to_m;
  const Eigen::Matrix4d same = Eigen::Matrix4d::Identity();  // T_R_C: the camera has not moved
  constexpr double kMarginM = 0.01;
  // A voxel at 0.4 m on the axis whose ray now meets a surface 0.1 m beyond it, at 0.5 m: the
  // previous frame saw free space there (to 1 m).
  EXPECT_TRUE(seen_through(reference, same, Eigen::Vector3d(0, 0, 0.4), 0.1, kMarginM, kCameWindowPx));
  // The surface now at the wall itself (a static surface seen again): not free there.
  EXPECT_FALSE(seen_through(reference, same, Eigen::Vector3d(0, 0, 0.9), 0.1, kMarginM, kCameWindowPx));
  // Just in front of the wall, within the margin: not "at least the margin beyond".
  EXPECT_FALSE(seen_through(reference, same, Eigen::Vector3d(0, 0, 0.9), 0.095, kMarginM, kCameWindowPx));
  // The camera has moved along its axis since the previous frame (T_R_C: z_R = z_C + t). The
  // surface point, at 0.5 m now:
  Eigen::Matrix4d moved = Eigen::Matrix4d::Identity();
  moved(2, 3) = -1.0;  // was at −0.5 m: behind the previous camera
  EXPECT_FALSE(seen_through(reference, moved, Eigen::Vector3d(0, 0, 0.4), 0.1, kMarginM, kCameWindowPx)) << "behind it";
  moved(2, 3) = 0.8;  // was at 1.3 m: behind the wall the previous frame saw
  EXPECT_FALSE(seen_through(reference, moved, Eigen::Vector3d(0, 0, 0.4), 0.1, kMarginM, kCameWindowPx));
  moved(2, 3) = 0.3;  // was at 0.8 m: in front of the wall, seen through
  EXPECT_TRUE(seen_through(reference, moved, Eigen::Vector3d(0, 0, 0.4), 0.1, kMarginM, kCameWindowPx));
  // Outside the previous frame's image.
  EXPECT_FALSE(seen_through(reference, same, Eigen::Vector3d(2.0, 0, 0.4), 0.1, kMarginM, kCameWindowPx));
  // A hole (invalid pixels) at the point's place in the previous frame: no evidence.
  DepthImage holed = wall;
  for (int v = 50; v < 70; ++v) {
    for (int u = 70; u < 90; ++u) holed.depth_m[size_t(v) * size_t(K.width) + size_t(u)] = 0.0f;
  }
  reference.free_to_m = DepthPyramid::build(holed, params).free_to_m;
  EXPECT_FALSE(seen_through(reference, same, Eigen::Vector3d(0, 0, 0.4), 0.1, kMarginM, kCameWindowPx));
  // A camera that has not moved (window 0): a pixel without a reading does not deny it; a reading
  // of a surface at or before the point does.
  EXPECT_TRUE(seen_through(reference, same, Eigen::Vector3d(0, 0, 0.4), 0.1, kMarginM, 0)) << "a dropout";
  {
    // Within the margin beyond the point at 0.5 m.
    reference.free_to_m = DepthPyramid::build(constant_depth(K, 0.505f), params).free_to_m;
    EXPECT_FALSE(seen_through(reference, same, Eigen::Vector3d(0, 0, 0.4), 0.1, kMarginM, 0));
  }
  // One invalid pixel 2 px from the point's (inside the window), or 3 px (outside it).
  const int u0 = int(std::floor(K.cx + 0.5)), v0 = int(std::floor(K.cy + 0.5));
  for (int du : {kCameWindowPx, kCameWindowPx + 1}) {
    DepthImage one = wall;
    one.depth_m[size_t(v0) * size_t(K.width) + size_t(u0 + du)] = 0.0f;
    reference.free_to_m = DepthPyramid::build(one, params).free_to_m;
    EXPECT_EQ(seen_through(reference, same, Eigen::Vector3d(0, 0, 0.4), 0.1, kMarginM, kCameWindowPx),
              du > kCameWindowPx)
        << du;
    // A camera that has not moved reads the point's own pixel only.
    EXPECT_TRUE(seen_through(reference, same, Eigen::Vector3d(0, 0, 0.4), 0.1, kMarginM, 0)) << du;
  }
  // Which cameras count as not moved.
  EXPECT_TRUE(came_camera_still(Eigen::Matrix4d::Identity()));
  Eigen::Matrix4d shifted = Eigen::Matrix4d::Identity();
  shifted(0, 3) = 2 * kCameStillTranslationM;
  EXPECT_FALSE(came_camera_still(shifted));
  shifted(0, 3) = 0.5 * kCameStillTranslationM;
  EXPECT_TRUE(came_camera_still(shifted));
  Eigen::Matrix4d turned = Eigen::Matrix4d::Identity();
  turned.topLeftCorner<3, 3>() =
      Eigen::AngleAxisd(2 * kCameStillRotationRad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  EXPECT_FALSE(came_camera_still(turned));
}

TEST(ForgettingRule, FreeAllAroundNeedsTheWholeSquareValidAndDeltaBeyondTheVoxel) {
  // 160×120 camera, every pixel at 2 m: a voxel at 1 m with δ = 0.1 m is free all around.
  const Intrinsics K = small_camera();
  const DepthImage depth = constant_depth(K, 2.0f);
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

// A GPU volume and its CPU twin, fed the same frames.
struct TwinVolumes {
  TsdfVolume gpu;
  CpuTsdfVolume cpu;
  ProjectiveIntegrator integrator;
  CpuProjectiveIntegrator twin;
  TwinVolumes(Engine& engine, const VolumeConfig& config) : gpu(engine, config), cpu(config), integrator(engine, gpu) {}
  void integrate(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                 const IntegrationParams& params, int64_t camera_id = -1) {
    integrator.integrate(gpu, depth, K, T_W_C, params, FrameStamp{-1, -1, camera_id});
    twin.integrate(cpu, depth, K, T_W_C, params, camera_id);
  }
};

BoxRun run_box_leaves(Engine& engine, VolumeConfig config, double forget_rate,
                      std::optional<float> after_stripe_depth_m = std::nullopt, bool robot_blocks = false) {
  TwinVolumes vols(engine, config);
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
    vols.integrate(depth, K, view(f), params);
    if (!box) run.ghosts_gpu.push_back(ghost_voxels(config, vols.gpu.read_all()));
  }
  run.gpu = vols.gpu.read_all();
  run.cpu = vols.cpu.read_all();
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
  TwinVolumes vols(engine, config);
  vols.integrator.set_block_culling(culling);
  const Intrinsics K = small_camera();
  IntegrationParams params{0.1, 3.0};
  params.robot_hidden_decay_rate = hidden_rate;
  BoxRun run;
  for (int f = 0; f < kFramesWithBox + kFramesAfterBox; ++f) {
    const bool box = f < kFramesWithBox;
    const DepthImage with = render_depth(with_box(), K, view(f), 0.1, 3.0);
    const DepthImage depth = box ? with : robot_over_box(render_depth(floor_only(), K, view(f), 0.1, 3.0), with);
    vols.integrate(depth, K, view(f), params);
    if (!box) run.ghosts_gpu.push_back(ghost_voxels(config, vols.gpu.read_all()));
  }
  run.gpu = vols.gpu.read_all();
  run.cpu = vols.cpu.read_all();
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

// The "came" rule (IntegrationParams::forget_came). One run: `floor_frames` frames of the floor
// alone from one fixed view, then `box_frames` with the box; or, static, the box on the floor from
// the three views in turn. Returns the GPU's and the twin's volumes.
struct CameRun {
  VolumeData gpu, cpu;
};
CameRun run_came(Engine& engine, const VolumeConfig& config, double rate, ForgetCame came, bool appearing,
                 int64_t box_camera_id = -1, bool box_from_moved_camera = false) {
  TwinVolumes vols(engine, config);
  const Intrinsics K = small_camera();
  IntegrationParams params{0.1, 3.0, rate, kThresholdMu};
  params.forget_came = came;
  constexpr int kFloorFrames = 6, kStaticFrames = 9;
  const int frames = appearing ? kFloorFrames + 1 : kStaticFrames;
  for (int f = 0; f < frames; ++f) {
    const bool box = !appearing || f >= kFloorFrames;
    Eigen::Matrix4d T_W_C = appearing ? view(0) : view(f);
    // The box's frame from a camera moved 2 cm along its x axis: seen_through() with its window.
    if (appearing && box && box_from_moved_camera) T_W_C.topRightCorner<3, 1>() += 0.02 * T_W_C.block<3, 1>(0, 0);
    const int64_t camera = appearing && box ? box_camera_id : -1;
    const DepthImage depth = render_depth(box ? with_box() : floor_only(), K, T_W_C, 0.1, 3.0);
    vols.integrate(depth, K, T_W_C, params, camera);
  }
  return {vols.gpu.read_all(), vols.cpu.read_all()};
}

int64_t differing_voxels(const VolumeData& a, const VolumeData& b) {
  int64_t n = 0;
  for (size_t v = 0; v < a.tsdf_m.size(); ++v) n += a.tsdf_m[v] != b.tsdf_m[v] || a.weight[v] != b.weight[v];
  return n;
}

TEST_F(ForgettingGpu, CameTakesANewSurfaceAtOnceAndLeavesAStaticOneSeenFromANewViewAlone) {
  for_every_scheme_and_storage([&](const VolumeConfig& config, const std::string& label) {
    // A box appears in front of a fixed camera that has seen the floor 6 times: the voxels in front
    // of it have seen only free space. The box's surface voxels (ghost_voxels: tsdf < μ/2, away from
    // the floor) after its first frame:
    const CameRun off = run_came(*engine, config, 0.0, ForgetCame::kSeenThrough, true);
    const CameRun always = run_came(*engine, config, kRate, ForgetCame::kAlways, true);
    const CameRun seen = run_came(*engine, config, kRate, ForgetCame::kSeenThrough, true);
    // The same frames, but the box's frame from a camera (id 1) with no previous frame.
    const CameRun first = run_came(*engine, config, kRate, ForgetCame::kSeenThrough, true, 1);
    // The box's frame from the same camera, moved 2 cm: the window of kCameWindowPx pixels.
    const CameRun moved_always = run_came(*engine, config, kRate, ForgetCame::kAlways, true, -1, true);
    const CameRun moved = run_came(*engine, config, kRate, ForgetCame::kSeenThrough, true, -1, true);
    expect_matches_reference({seen.gpu, seen.cpu, {}}, label + " appearing");
    expect_matches_reference({moved.gpu, moved.cpu, {}}, label + " appearing, moved camera");
    const int64_t n_moved_always = ghost_voxels(config, moved_always.gpu), n_moved = ghost_voxels(config, moved.gpu);
    std::printf("[came %s] box voxels after its first frame from the moved camera: always %lld, seen-through %lld\n",
                label.c_str(), (long long)n_moved_always, (long long)n_moved);
    EXPECT_GE(double(n_moved), kCameSeenThroughFraction * double(n_moved_always)) << label << ": moved camera";
    const int64_t n_off = ghost_voxels(config, off.gpu), n_always = ghost_voxels(config, always.gpu),
                  n_seen = ghost_voxels(config, seen.gpu), n_first = ghost_voxels(config, first.gpu);
    std::printf(
        "[came %s] box voxels after its first frame: off %lld, always %lld, seen-through %lld, "
        "from a camera without a previous frame %lld\n",
        label.c_str(), (long long)n_off, (long long)n_always, (long long)n_seen, (long long)n_first);
    ASSERT_GT(n_always, 500) << label;
    EXPECT_GE(double(n_seen), kCameSeenThroughFraction * double(n_always)) << label << ": the new box is taken at once";
    if (config.merge != MergeScheme::kMinimum) {
      // Without "came" the free history holds part of the box's place above μ/2 (average: all of
      // it, the 6 free observations outweigh one; exp: where the box's weight exp(−n|f|/μ) is small).
      EXPECT_LT(n_off, n_always) << label;
      if (config.merge == MergeScheme::kAverage) {
        EXPECT_EQ(n_off, 0) << label;
      }
      EXPECT_EQ(n_first, n_off) << label << ": no previous frame of that camera, no came";
    }
    // Static: the box on the floor seen from the three views in turn. Voxels beside the box that
    // the first view saw as free space meet its surface from the next views. The old rule drops
    // their free history; seen-through leaves them as without forgetting.
    const CameRun s_off = run_came(*engine, config, 0.0, ForgetCame::kSeenThrough, false);
    const CameRun s_always = run_came(*engine, config, kRate, ForgetCame::kAlways, false);
    const CameRun s_seen = run_came(*engine, config, kRate, ForgetCame::kSeenThrough, false);
    expect_matches_reference({s_seen.gpu, s_seen.cpu, {}}, label + " static");
    const int64_t d_always = differing_voxels(s_always.gpu, s_off.gpu),
                  d_seen = differing_voxels(s_seen.gpu, s_off.gpu);
    std::printf("[came %s] static scene, voxels that differ from forgetting off: always %lld, seen-through %lld\n",
                label.c_str(), (long long)d_always, (long long)d_seen);
    if (config.merge != MergeScheme::kMinimum) {
      EXPECT_GT(d_always, 100) << label << ": the old rule fires here";
    }
    EXPECT_EQ(d_seen, 0) << label << ": a static scene seen from new views is not new";
  });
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
