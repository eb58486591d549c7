// CpuBlockCuller (the CPU twin of cull.comp) is conservative: a block it skips has no voxel the
// frame changes, and a free-space block has every voxel observe exactly +μ — checked voxel by
// voxel with the CPU integration twin's observe_voxel, on frames of a fronto-parallel wall with
// holes, seen from outside and from inside the volume.
#include <gtest/gtest.h>

#include <cmath>

#include "forcefield/cpu_block_culler.h"
#include "forcefield/cpu_projective_integrator.h"

namespace forcefield {
namespace {

DepthImage wall_with_holes(const Intrinsics& K, float depth_m) {
  DepthImage d;
  d.width = K.width;
  d.height = K.height;
  d.depth_m.assign(static_cast<size_t>(K.width) * K.height, depth_m);
  for (int v = 0; v < K.height; ++v) {
    for (int u = 0; u < K.width; ++u) {
      float& p = d.depth_m[static_cast<size_t>(v) * K.width + u];
      if (u >= 40) continue;                           // holes on the left only, so that free blocks exist on the right
      if (((u / 8) + 3 * (v / 8)) % 7 == 0) p = 0.0f;  // invalid tiles
      if ((u * 31 + v * 17) % 53 == 0) p = NAN;        // scattered invalid pixels
    }
  }
  return d;
}

Eigen::Matrix4d camera_at(const Eigen::Vector3d& p_W, double yaw_rad) {
  // Looking along world −z, turned about it by yaw (x right, y down in the image).
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  const Eigen::Matrix3d down = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix() * down;
  T.topRightCorner<3, 1>() = p_W;
  return T;
}

TEST(CpuBlockCuller, SkippedAndFreeBlocksAreWhatTheirVoxelsSay) {
  VolumeConfig config = VolumeConfig::cube(40, 0.40, 0.03, Eigen::Vector3d(-0.2, -0.2, -0.2));
  config.dims = {40, 37, 29};  // blocks cut short at the far edges
  const Intrinsics K = pinhole(100.0, 100.0, 63.5, 47.5, 128, 96);
  const IntegrationParams params{0.02, 3.0};
  const CpuBlockCuller culler(config);
  int64_t counts[3] = {0, 0, 0};
  for (const Eigen::Matrix4d& T_W_C : {camera_at({0.02, -0.03, 0.45}, 0.3), camera_at({0.0, 0.01, 0.05}, -0.7)}) {
    const DepthImage depth = wall_with_holes(K, float(T_W_C(2, 3) + 0.1));  // a wall at z = −0.1 m
    const std::vector<BlockVerdict> verdicts = culler.classify(depth, K, T_W_C, params);
    ASSERT_EQ(static_cast<int64_t>(verdicts.size()), culler.block_count());
    const Eigen::Matrix4d T_C_W = T_W_C.inverse();
    const int64_t nby = blocks_along(config.dims[1]), nbz = blocks_along(config.dims[2]);
    for (size_t b = 0; b < verdicts.size(); ++b) {
      const BlockClass c = verdicts[b].block_class;
      ++counts[static_cast<int>(c)];
      if (c == BlockClass::kGeneral) continue;
      const auto n = static_cast<int64_t>(b);
      const int64_t bx = n / (nby * nbz), by = (n / nbz) % nby, bz = n % nbz;
      for (int64_t i = bx * kBlockEdgeVoxels; i < std::min(config.dims[0], (bx + 1) * kBlockEdgeVoxels); ++i)
        for (int64_t j = by * kBlockEdgeVoxels; j < std::min(config.dims[1], (by + 1) * kBlockEdgeVoxels); ++j)
          for (int64_t k = bz * kBlockEdgeVoxels; k < std::min(config.dims[2], (bz + 1) * kBlockEdgeVoxels); ++k) {
            const Observation o =
                observe_voxel(config.voxel_center_m(i, j, k), T_C_W, depth, K, params, config.truncation_distance_m);
            if (c == BlockClass::kSkip) {
              ASSERT_FALSE(o.valid) << "skipped block " << b << " has voxel " << i << "," << j << "," << k;
            } else {
              ASSERT_TRUE(o.valid && o.sdf_m == config.truncation_distance_m)
                  << "free block " << b << " has voxel " << i << "," << j << "," << k;
            }
          }
    }
  }
  EXPECT_GT(counts[0], 0);
  EXPECT_GT(counts[1], 0);
  EXPECT_GT(counts[2], 0);
}

}  // namespace
}  // namespace forcefield
