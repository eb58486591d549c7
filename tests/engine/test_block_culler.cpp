// The GPU's block classes (shaders/cull.comp, read back through
// ProjectiveIntegrator::last_block_classes) against their double-precision CPU twin
// (CpuBlockCuller), block by block, on analytic scenes and views, including a camera inside the
// volume and a volume whose edges cut blocks short.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "forcefield/cpu_block_culler.h"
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

// The shader tests float quantities (camera depths, pixel coordinates) against thresholds; the
// twin tests the same quantities in double. Where a double quantity lies within float rounding
// of its threshold (kCullAmbiguityM, and the pixel error it implies), the two may legitimately
// take different sides. The twin then follows both sides and reports every class reachable; a
// block with more than one is "ambiguous": the test requires the GPU's class to be one of them,
// requires exact equality on every other block, and counts the ambiguous ones, which must stay
// a small fraction (most near-threshold tests do not change the class).
constexpr double kAllowedAmbiguousFraction = 0.01;  // 1 % of the blocks compared

// Holes of every kind the classes must respect: whole invalid 8×8 tiles, scattered invalid
// pixels (NaN) and pixels beyond the depth range.
DepthImage with_holes(DepthImage depth) {
  for (int v = 0; v < depth.height; ++v) {
    for (int u = 0; u < depth.width; ++u) {
      float& d = depth.depth_m[static_cast<size_t>(v) * depth.width + u];
      if (((u / 8) + 3 * (v / 8)) % 7 == 0) d = 0.0f;
      if ((u * 31 + v * 17) % 53 == 0) d = NAN;
      if ((u * 13 + v * 7) % 97 == 0) d = 50.0f;
    }
  }
  return depth;
}

// A rectangle of pixels the self-filter masked (depth −d: the robot at 0.8 of the surface's
// depth), for the hidden decay's rule: blocks behind the robot are visited.
constexpr double kHiddenDecayRate = 0.5;
DepthImage with_robot(DepthImage depth) {
  for (int v = depth.height / 4; v < depth.height * 3 / 4; ++v) {
    for (int u = depth.width / 3; u < depth.width * 2 / 3; ++u) {
      float& d = depth.depth_m[static_cast<size_t>(v) * depth.width + u];
      if (d > 0.0f && std::isfinite(d)) d = -0.8f * d;
    }
  }
  return depth;
}

struct View {
  std::string name;
  Eigen::Matrix4d T_W_C;
  IntegrationParams params;
  bool holes;
  bool robot = false;
};

std::vector<View> views() {
  std::vector<View> out;
  const auto from_above = three_views();
  for (size_t v = 0; v < from_above.size(); ++v) {
    out.push_back({"above" + std::to_string(v), from_above[v], IntegrationParams{0.1, 3.0}, v > 0});
  }
  // Inside the volume: blocks straddle the camera plane, lie behind it and cross the image border.
  out.push_back({"inside0", look_at_T_W_C({0.05, 0.02, 0.25}, {0.0, 0.0, 0.0}, Eigen::Vector3d::UnitY()),
                 IntegrationParams{0.05, 3.0}, false});
  out.push_back({"inside1", look_at_T_W_C({-0.10, 0.12, 0.20}, {0.3, -0.2, -0.05}, Eigen::Vector3d::UnitZ()),
                 IntegrationParams{0.05, 3.0}, true});
  // The robot in front of the scene: without the hidden decay its pixels are holes; with it the
  // blocks behind it are general (the twin's count of those is checked below).
  for (size_t v = 0; v < 2; ++v) {
    IntegrationParams hidden{0.1, 3.0};
    hidden.robot_hidden_decay_rate = kHiddenDecayRate;
    out.push_back({"robot" + std::to_string(v), from_above[v], IntegrationParams{0.1, 3.0}, v > 0, true});
    out.push_back({"robot-hidden" + std::to_string(v), from_above[v], hidden, v > 0, true});
  }
  return out;
}

struct Tally {
  int64_t compared = 0, ambiguous = 0, mismatched = 0, outside_candidates = 0;
  int64_t by_class[3] = {0, 0, 0};
};

class BlockCullerParity : public testing::VulkanTest {};

TEST_F(BlockCullerParity, GpuBlockClassesEqualTheCpuTwinOnAnalyticScenes) {
  if (engine->device().type != DeviceType::kCpu) {
    GTEST_SKIP() << "the block classes are read from host-visible memory (lavapipe); a discrete GPU hides them";
  }
  const Intrinsics K = small_camera();
  VolumeConfig odd = small_volume(MergeScheme::kAverage);
  odd.dims = {37, 29, 22};  // blocks cut short at every far edge
  odd.min_corner_m = Eigen::Vector3d(-0.18, -0.14, -0.11);
  Tally total, inside;
  int64_t kept_behind_robot = 0;  // blocks the hidden decay turns from skipped to general (twin)
  for (const VolumeConfig& config : {small_volume(MergeScheme::kAverage), odd}) {
    TsdfVolume volume(*engine, config);
    ProjectiveIntegrator integrator(*engine, volume);
    const CpuBlockCuller twin(config);
    for (const auto& ts : analytic_scenes()) {
      for (const View& view : views()) {
        const DepthImage clean = render_depth(ts.scene, K, view.T_W_C, view.params.min_depth_m, 3.0);
        DepthImage depth = view.holes ? with_holes(clean) : clean;
        if (view.robot) depth = with_robot(depth);
        integrator.integrate(volume, depth, K, view.T_W_C, view.params);
        const std::vector<BlockClass> gpu = integrator.last_block_classes();
        const std::vector<BlockVerdict> cpu = twin.classify(depth, K, view.T_W_C, view.params);
        ASSERT_EQ(gpu.size(), cpu.size());
        if (view.params.robot_hidden_decay_rate > 0) {
          IntegrationParams off = view.params;
          off.robot_hidden_decay_rate = 0;
          const std::vector<BlockVerdict> without = twin.classify(depth, K, view.T_W_C, off);
          for (size_t b = 0; b < cpu.size(); ++b) {
            if (without[b].block_class == BlockClass::kSkip && cpu[b].block_class == BlockClass::kGeneral) {
              ++kept_behind_robot;
            }
            EXPECT_FALSE(without[b].block_class != BlockClass::kSkip && cpu[b].block_class != without[b].block_class &&
                         !cpu[b].ambiguous())
                << "the hidden decay changed a block that was not skipped: " << b;
          }
        }
        Tally t;
        for (size_t b = 0; b < gpu.size(); ++b) {
          ++t.compared;
          ++t.by_class[static_cast<int>(gpu[b])];
          if (cpu[b].ambiguous()) {
            ++t.ambiguous;
            if (!cpu[b].allows(gpu[b])) ++t.outside_candidates;
          } else if (gpu[b] != cpu[b].block_class) {
            ++t.mismatched;
            if (t.mismatched <= 5) {
              ADD_FAILURE() << ts.name << " " << view.name << " block " << b << ": GPU class "
                            << static_cast<int>(gpu[b]) << ", CPU twin " << static_cast<int>(cpu[b].block_class);
            }
          }
        }
        EXPECT_EQ(t.mismatched, 0) << ts.name << " " << view.name;
        EXPECT_EQ(t.outside_candidates, 0)
            << ts.name << " " << view.name << ": GPU class outside the twin's candidates";
        Tally& sum = view.name.rfind("inside", 0) == 0 ? inside : total;
        sum.compared += t.compared;
        sum.ambiguous += t.ambiguous;
        for (int c = 0; c < 3; ++c) sum.by_class[c] += t.by_class[c];
      }
    }
  }
  std::printf("[block classes] the hidden decay keeps %lld blocks behind the robot\n", (long long)kept_behind_robot);
  EXPECT_GT(kept_behind_robot, 20) << "the robot views must test the hidden-decay rule";
  for (const auto& [name, t] : {std::pair<const char*, const Tally&>{"from above", total}, {"camera inside", inside}}) {
    std::printf("[block classes] %s: %lld blocks compared (%lld skip, %lld free, %lld general), %lld ambiguous\n", name,
                (long long)t.compared, (long long)t.by_class[0], (long long)t.by_class[1], (long long)t.by_class[2],
                (long long)t.ambiguous);
    EXPECT_LE(double(t.ambiguous), kAllowedAmbiguousFraction * double(t.compared)) << name;
    // Every class occurs (free space only from above: inside, the frustum's near part cuts
    // every block's footprint), so equality is tested for each.
    EXPECT_GT(t.by_class[0], 0) << name << ": skip";
    EXPECT_GT(t.by_class[2], 0) << name << ": general";
    if (&t == &total) {
      EXPECT_GT(t.by_class[1], 0) << name << ": free";
    }
  }
}

}  // namespace
}  // namespace forcefield
