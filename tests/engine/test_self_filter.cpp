// The self-filter's effect (issue 15, scenario b): three external views of the Panda on a table
// beside a box and one from a wrist camera that sees the fingers are fused once with the arm
// masked out of every depth image (DepthMasker) and once without. With the mask no observed voxel near the arm holds a
// surface and control points on the arm feel no force from it; without it, the arm is fused as an obstacle and they do.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <optional>
#include <vector>

#include "control/control_points.h"
#include "forcefield/depth_mask.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "self_filter_scene.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using testing::self_filter_camera;
using testing::self_filter_views;
using testing::SelfFilterScene;

// 96³ voxels of 1.25 cm over x ∈ [−0.35, 0.85], y ∈ [−0.65, 0.55], z ∈ [−0.1, 1.1] m: the arm
// (reaching 0.33 m above the elbow at ≈ 0.7 m) and the table around it; μ = 5 cm = 4 voxels.
constexpr int64_t kResolution = 96;
constexpr double kVolumeSizeM = 1.2;
constexpr double kMuM = 0.05;
constexpr double kVoxelM = kVolumeSizeM / kResolution;
// The mask margin: 3 cm = 2.4 voxels. At least two voxels because (i) a voxel takes the value of
// its nearest pixel, whose point may lie up to half a pixel footprint (≈ 3 mm here) and half a
// voxel diagonal (≈ 1.1 cm) from the voxel centre, and (ii) the force pass reads every second
// voxel of a 3³ neighbourhood (n = 3, s = 2: ±2 voxels) around a control point, so a remnant of
// the arm within two voxels of the body would still push its control points. The model's own
// slack (robot_body.h: ≈ 1 cm) and depth noise (a D435 at 1.5 m: ≈ 1 cm) are on top of that in
// the real world; here the rendered arm is exactly the model.
constexpr double kMarginM = 0.03;
static_assert(kMarginM >= 2 * kVoxelM, "the mask margin must cover at least two voxels");
// Voxels within μ of the table or the box legitimately hold surface values (their own surfaces)
// and are left out of the check, with a slack of one voxel diagonal plus a pixel footprint for
// the nearest-pixel lookup: kMuM + 2.5 cm.
constexpr double kEnvironmentSlackM = 0.025;
// "Many" voxels near the arm hold a surface without the mask: at least this many (measured: see
// the printed counts, several thousand).
constexpr int64_t kMinArmSurfaceVoxelsUnmasked = 1000;
// Control points must be this far from the table and the box, so that any force they feel comes
// from the arm: μ plus the neighbourhood's reach (2 voxels) plus trilinear support, rounded up.
constexpr double kControlPointClearanceM = 0.10;
// |F| of a point that feels the arm (1/m; F_max = 100 with tanh, 1/d ≈ 30 at 3 cm) and of one that
// does not (exactly zero: unobserved or free-space neighbourhoods give no force).
constexpr double kArmForceMin = 10.0;
constexpr double kNoForceMax = 1e-9;

class SelfFilterTest : public testing::VulkanTest {};

struct Fused {
  int64_t arm_surface_voxels = 0;   // observed, tsdf < μ, within the margin of the arm, away from the rest
  int64_t observed_near_arm = 0;    // observed voxels within the margin of the arm (any value)
  uint64_t masked_pixels = 0;       // over all views
  std::vector<ForceResult> forces;  // at the control points
};

Fused fuse(Engine& engine, const SelfFilterScene& s, MergeScheme merge, bool masked,
           const std::vector<Eigen::Vector3d>& p_cp_W) {
  VolumeConfig config = VolumeConfig::cube(kResolution, kVolumeSizeM, kMuM, Eigen::Vector3d(-0.35, -0.65, -0.10));
  config.merge = merge;
  TsdfVolume volume(engine, config);
  ProjectiveIntegrator integrator(engine, volume);
  DepthMasker masker(engine);
  const Intrinsics K = self_filter_camera();
  IntegrationParams params;
  params.min_depth_m = testing::kSelfFilterMinDepthM;
  params.max_depth_m = testing::kSelfFilterMaxDepthM;
  Fused out;
  std::vector<Eigen::Matrix4d> views = self_filter_views();
  views.push_back(testing::self_filter_wrist_view(s));  // the wrist camera sees the fingers
  for (const Eigen::Matrix4d& T_W_C : views) {
    DepthImage depth = render_depth(s.scene, K, T_W_C, params.min_depth_m, params.max_depth_m);
    if (masked) {
      DepthMaskResult r = masker.mask(depth, K, s.body_C(T_W_C), kMarginM);
      out.masked_pixels += r.masked_pixels;
      depth = std::move(r.depth);
    }
    integrator.integrate(volume, depth, K, T_W_C, params);
  }
  const VolumeData data = volume.read_all();
  for (int64_t i = 0; i < kResolution; ++i) {
    for (int64_t j = 0; j < kResolution; ++j) {
      for (int64_t k = 0; k < kResolution; ++k) {
        const size_t v = static_cast<size_t>(data.index(i, j, k));
        if (!(data.weight[v] > 0)) continue;
        const Eigen::Vector3d p_W = config.voxel_center_m(i, j, k);
        if (s.body_distance(p_W) >= kMarginM) continue;
        ++out.observed_near_arm;
        if (data.tsdf_m[v] < kMuM * (1 - 1e-6) && s.environment.signed_distance(p_W) >= kMuM + kEnvironmentSlackM) {
          ++out.arm_surface_voxels;
        }
      }
    }
  }
  ForceQuery query(engine, volume);
  out.forces = query.compute(p_cp_W, ForceParams{});
  return out;
}

// Control points on the arm: 1.5 cm outside each link capsule's middle towards the first camera,
// and the gripper's points of the paper's Fig. 3a (on the hand), all far from table and box.
std::vector<Eigen::Vector3d> arm_control_points(const SelfFilterScene& s) {
  const Eigen::Vector3d eye_W = self_filter_views()[0].topRightCorner<3, 1>();
  std::vector<Eigen::Vector3d> candidates;
  for (const Capsule& c : s.body_W) {
    const Eigen::Vector3d mid = 0.5 * (c.p0_W + c.p1_W);
    const Eigen::Vector3d axis = (c.p1_W - c.p0_W).normalized();
    Eigen::Vector3d dir = eye_W - mid;
    dir -= dir.dot(axis) * axis;
    candidates.push_back(mid + (c.radius_m + 0.015) * dir.normalized());
  }
  for (const Eigen::Vector3d& p :
       control::control_point_positions_W(s.robot, s.q, s.T_W_B, control::gripper_control_points())) {
    candidates.push_back(p);
  }
  std::vector<Eigen::Vector3d> out;
  for (const Eigen::Vector3d& p : candidates) {
    if (s.environment.signed_distance(p) > kControlPointClearanceM) out.push_back(p);
  }
  return out;
}

TEST_F(SelfFilterTest, MaskedArmIsNotFusedAndExertsNoForceOnItsControlPoints) {
  const SelfFilterScene s;
  const std::vector<Eigen::Vector3d> p_cp_W = arm_control_points(s);
  ASSERT_GE(p_cp_W.size(), 15u) << "most link and gripper points are far from the table and the box";
  for (MergeScheme merge : {MergeScheme::kAverage, MergeScheme::kMinimum}) {
    SCOPED_TRACE(to_string(merge));
    const Fused with = fuse(*engine, s, merge, true, p_cp_W);
    const Fused without = fuse(*engine, s, merge, false, p_cp_W);
    int felt_without = 0, felt_with = 0;
    for (size_t i = 0; i < p_cp_W.size(); ++i) {
      felt_without += without.forces[i].force_W.norm() > kArmForceMin;
      felt_with += with.forces[i].force_W.norm() > kNoForceMax;
      EXPECT_LE(with.forces[i].force_W.norm(), kNoForceMax) << "control point " << i << " at " << p_cp_W[i].transpose()
                                                            << " status " << force_status::names(with.forces[i].status);
    }
    std::printf(
        "%s: masked %llu pixels over 4 views; voxels within %.0f mm of the arm holding a surface: %lld with the "
        "mask, %lld without (observed there: %lld / %lld); control points pushed by the arm: %d of %zu with, %d "
        "without\n",
        to_string(merge), (unsigned long long)with.masked_pixels, kMarginM * 1e3, (long long)with.arm_surface_voxels,
        (long long)without.arm_surface_voxels, (long long)with.observed_near_arm, (long long)without.observed_near_arm,
        felt_with, p_cp_W.size(), felt_without);
    EXPECT_EQ(with.arm_surface_voxels, 0);
    EXPECT_GE(without.arm_surface_voxels, kMinArmSurfaceVoxelsUnmasked);
    EXPECT_EQ(felt_with, 0);
    // Without the mask nearly every control point is pushed by the fused arm (a point whose
    // neighbourhood the cameras saw only partly may stay unobserved): at least 80 %.
    EXPECT_GE(felt_without, static_cast<int>(0.8 * double(p_cp_W.size())));
    EXPECT_GT(with.masked_pixels, 10000u);
  }
}

// With D435 noise (σ_z = z²·0.08 px/(f·b) ≈ 1.4 cm at 1.5 m for this 260 px camera, and flying
// pixels at depth edges) some arm pixels land beyond a 3 cm margin and are fused: the margin must
// cover the noise. Counted here: voxels within 3 cm of the arm holding a surface, at least
// kMuM + kNoisyEnvironmentSlackM from the table and the box (the table's own noise reaches further
// than in the noise-free test). Measured: ≈ 17000 without the mask, ≈ 100 with 3 cm (≈ 2σ), 2 with
// 6 cm (≈ 4σ).
TEST_F(SelfFilterTest, UnderD435NoiseTheMarginMustCoverTheNoise) {
  constexpr double kNoisyEnvironmentSlackM = 0.075;
  const SelfFilterScene s;
  const Intrinsics K = self_filter_camera();
  D435NoiseParams noise;
  noise.flying_pixel_probability = 0.5;
  const auto count = [&](std::optional<double> margin_m) {
    const VolumeConfig config =
        VolumeConfig::cube(kResolution, kVolumeSizeM, kMuM, Eigen::Vector3d(-0.35, -0.65, -0.10));
    TsdfVolume volume(*engine, config);
    ProjectiveIntegrator integrator(*engine, volume);
    DepthMasker masker(*engine);
    uint64_t frame = 0;
    for (const Eigen::Matrix4d& T_W_C : self_filter_views()) {
      DepthImage depth = apply_d435_noise(render_depth(s.scene, K, T_W_C, 0.05, 4.0), K.fx, noise, frame++);
      if (margin_m) depth = masker.mask(depth, K, s.body_C(T_W_C), *margin_m).depth;
      integrator.integrate(volume, depth, K, T_W_C);
    }
    const VolumeData data = volume.read_all();
    int64_t n = 0;
    for (int64_t i = 0; i < kResolution; ++i) {
      for (int64_t j = 0; j < kResolution; ++j) {
        for (int64_t k = 0; k < kResolution; ++k) {
          const size_t v = static_cast<size_t>(data.index(i, j, k));
          if (!(data.weight[v] > 0) || !(data.tsdf_m[v] < kMuM * (1 - 1e-6))) continue;
          const Eigen::Vector3d p_W = config.voxel_center_m(i, j, k);
          n += s.body_distance(p_W) < kMarginM && s.environment.signed_distance(p_W) >= kMuM + kNoisyEnvironmentSlackM;
        }
      }
    }
    return n;
  };
  const int64_t unmasked = count(std::nullopt), margin_3cm = count(0.03), margin_6cm = count(0.06);
  std::printf(
      "D435 noise: surface voxels within 3 cm of the arm: %lld unmasked, %lld with a 3 cm margin, %lld with 6 cm\n",
      (long long)unmasked, (long long)margin_3cm, (long long)margin_6cm);
  EXPECT_GE(unmasked, kMinArmSurfaceVoxelsUnmasked);
  EXPECT_GT(margin_3cm, 0) << "the noise does reach beyond 2σ (the test could not see a too-small margin)";
  EXPECT_LT(margin_3cm, unmasked / 50);
  EXPECT_LE(margin_6cm, unmasked / 1000);
}

// The mask removes the arm, not the world: on the table and the box, away from the arm, the
// masked fusion equals the unmasked one voxel for voxel.
TEST_F(SelfFilterTest, TheWorldAwayFromTheArmIsFusedUnchanged) {
  const SelfFilterScene s;
  VolumeConfig config = VolumeConfig::cube(kResolution, kVolumeSizeM, kMuM, Eigen::Vector3d(-0.35, -0.65, -0.10));
  TsdfVolume with(*engine, config), without(*engine, config);
  ProjectiveIntegrator integrate_with(*engine, with), integrate_without(*engine, without);
  DepthMasker masker(*engine);
  const Intrinsics K = self_filter_camera();
  for (const Eigen::Matrix4d& T_W_C : self_filter_views()) {
    const DepthImage depth = render_depth(s.scene, K, T_W_C, 0.1, 4.0);
    integrate_with.integrate(with, masker.mask(depth, K, s.body_C(T_W_C), kMarginM).depth, K, T_W_C);
    integrate_without.integrate(without, depth, K, T_W_C);
  }
  const VolumeData a = with.read_all(), b = without.read_all();
  int64_t compared = 0, differing = 0;
  for (int64_t i = 0; i < kResolution; ++i) {
    for (int64_t j = 0; j < kResolution; ++j) {
      for (int64_t k = 0; k < kResolution; ++k) {
        const Eigen::Vector3d p_W = config.voxel_center_m(i, j, k);
        // Voxels whose rays could have met the arm are anywhere in its shadow; compare those well
        // clear of the arm's pixels: near a world surface (|d| < μ) and ≥ 0.3 m from the arm.
        if (s.body_distance(p_W) < 0.3 || std::abs(s.environment.signed_distance(p_W)) >= kMuM) continue;
        const size_t v = static_cast<size_t>(a.index(i, j, k));
        if (!(b.weight[v] > 0)) continue;
        ++compared;
        differing += a.tsdf_m[v] != b.tsdf_m[v] || a.weight[v] != b.weight[v];
      }
    }
  }
  std::printf("world voxels compared: %lld, differing: %lld\n", (long long)compared, (long long)differing);
  EXPECT_GT(compared, 10000);
  // Only voxels whose footprint in some view reaches a masked pixel can differ: a few per cent.
  EXPECT_LE(differing, compared / 20);
}

}  // namespace
}  // namespace forcefield
