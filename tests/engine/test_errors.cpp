// Bad input gets a clear, typed error and changes nothing in the volume.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "forcefield/cpu_tsdf_volume.h"
#include "forcefield/error.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "test_scenes.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using testing::small_camera;
using testing::small_volume;

template <typename Fn>
ErrorCode error_code_of(Fn&& fn) {
  try {
    fn();
  } catch (const Error& e) {
    EXPECT_FALSE(std::string(e.what()).empty());
    return e.code();
  }
  ADD_FAILURE() << "expected forcefield::Error";
  return ErrorCode::kIo;
}

class ErrorTest : public testing::VulkanTest {
 protected:
  // A volume with some history, so "unchanged" is a real check.
  void SetUp() override {
    VulkanTest::SetUp();
    config = small_volume(MergeScheme::kExp);
    volume = std::make_unique<TsdfVolume>(*engine, config);
    integrator = std::make_unique<ProjectiveIntegrator>(*engine, *volume);
    K = small_camera();
    T_W_C = testing::three_views()[0];
    depth = render_depth(testing::analytic_scenes()[1].scene, K, T_W_C, 0.1, 3.0);
    integrator->integrate(*volume, depth, K, T_W_C);
    before = volume->read_all();
  }
  void expect_unchanged() {
    const VolumeData after = volume->read_all();
    EXPECT_EQ(after.tsdf_m, before.tsdf_m);
    EXPECT_EQ(after.weight, before.weight);
    EXPECT_EQ(volume->frames_integrated(), 1);
  }
  VolumeConfig config;
  std::unique_ptr<TsdfVolume> volume;
  std::unique_ptr<ProjectiveIntegrator> integrator;  // after the volume: destroyed first
  Intrinsics K;
  Eigen::Matrix4d T_W_C;
  DepthImage depth;
  VolumeData before;
};

TEST_F(ErrorTest, ImageSizeDisagreeingWithIntrinsics) {
  Intrinsics wrong = K;
  wrong.width += 1;
  EXPECT_EQ(error_code_of([&] { integrator->integrate(*volume, depth, wrong, T_W_C); }), ErrorCode::kImageSizeMismatch);
  DepthImage short_image = depth;
  short_image.depth_m.pop_back();
  EXPECT_EQ(error_code_of([&] { integrator->integrate(*volume, short_image, K, T_W_C); }),
            ErrorCode::kImageSizeMismatch);
  expect_unchanged();
}

TEST_F(ErrorTest, NonPositiveOrNonFiniteFocalLength) {
  for (double f : {0.0, -100.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    Intrinsics bad = K;
    bad.fx = f;
    EXPECT_EQ(error_code_of([&] { integrator->integrate(*volume, depth, bad, T_W_C); }), ErrorCode::kInvalidIntrinsics)
        << f;
    bad = K;
    bad.fy = f;
    EXPECT_EQ(error_code_of([&] { integrator->integrate(*volume, depth, bad, T_W_C); }), ErrorCode::kInvalidIntrinsics)
        << f;
  }
  expect_unchanged();
}

TEST_F(ErrorTest, PoseWithNonFiniteEntriesOrNonOrthonormalRotation) {
  Eigen::Matrix4d bad = T_W_C;
  bad(0, 3) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(error_code_of([&] { integrator->integrate(*volume, depth, K, bad); }), ErrorCode::kInvalidPose);
  bad = T_W_C;
  bad.topLeftCorner<3, 3>() *= 1.01;  // scaled: not orthonormal
  EXPECT_EQ(error_code_of([&] { integrator->integrate(*volume, depth, K, bad); }), ErrorCode::kInvalidPose);
  bad = T_W_C;
  bad.col(0) = -bad.col(0);  // a reflection: orthogonal but det −1
  bad(3, 0) = 0;
  EXPECT_EQ(error_code_of([&] { integrator->integrate(*volume, depth, K, bad); }), ErrorCode::kInvalidPose);
  // Rounding well inside the tolerance is accepted.
  Eigen::Matrix4d rounded = T_W_C;
  rounded(0, 0) += 0.1 * kRotationOrthonormalityTolerance;
  EXPECT_NO_THROW(validate_pose(rounded));
  expect_unchanged();
}

TEST_F(ErrorTest, BadDepthRange) {
  IntegrationParams p;
  p.min_depth_m = 2.0;
  p.max_depth_m = 1.0;
  EXPECT_EQ(error_code_of([&] { integrator->integrate(*volume, depth, K, T_W_C, p); }), ErrorCode::kInvalidArgument);
  expect_unchanged();
}

// An integrator is bound to the volume it was built for (projective_integrator.h).
TEST_F(ErrorTest, IntegratingIntoAnotherVolumeIsRefused) {
  TsdfVolume other(*engine, config);
  EXPECT_EQ(error_code_of([&] { integrator->integrate(other, depth, K, T_W_C); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(other.frames_integrated(), 0);
  expect_unchanged();
}

TEST_F(ErrorTest, ReadbackBoxOutsideTheVolume) {
  EXPECT_EQ(error_code_of([&] { (void)volume->read({60, 0, 0}, {8, 1, 1}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(error_code_of([&] { (void)volume->read({0, 0, 0}, {0, 1, 1}); }), ErrorCode::kInvalidArgument);
  EXPECT_EQ(error_code_of([&] { (void)volume->read({-1, 0, 0}, {2, 1, 1}); }), ErrorCode::kInvalidArgument);
  expect_unchanged();
}

class VolumeConfigErrors : public testing::VulkanTest {};

TEST_F(VolumeConfigErrors, EachBadConfigIsRejectedBeforeAllocating) {
  const VolumeConfig good = small_volume(MergeScheme::kAverage);
  auto expect_rejected = [&](VolumeConfig c, ErrorCode code, const char* what) {
    EXPECT_EQ(error_code_of([&] { TsdfVolume v(*engine, c); }), code) << what;
    EXPECT_EQ(error_code_of([&] { CpuTsdfVolume v(c); }), code) << what;
  };
  VolumeConfig c = good;
  c.truncation_distance_m = 0;
  expect_rejected(c, ErrorCode::kInvalidArgument, "mu = 0");
  c.truncation_distance_m = -0.1;
  expect_rejected(c, ErrorCode::kInvalidArgument, "mu < 0");
  c.truncation_distance_m = 0.5 * good.voxel_size_m;
  expect_rejected(c, ErrorCode::kInvalidArgument, "mu smaller than a voxel");
  c = good;
  c.dims = {64, 0, 64};
  expect_rejected(c, ErrorCode::kInvalidArgument, "zero dim");
  c.dims = {64, 64, -3};
  expect_rejected(c, ErrorCode::kInvalidArgument, "negative dim");
  c = good;
  c.voxel_size_m = 0;
  expect_rejected(c, ErrorCode::kInvalidArgument, "zero voxel size");
  c.voxel_size_m = -0.01;
  expect_rejected(c, ErrorCode::kInvalidArgument, "negative voxel size");
  c = good;
  c.merge = MergeScheme::kExp;
  c.exp_n = 0;
  expect_rejected(c, ErrorCode::kInvalidArgument, "exp n = 0");
  c.exp_n = -1;
  expect_rejected(c, ErrorCode::kInvalidArgument, "exp n < 0");
  c.exp_n = std::numeric_limits<double>::quiet_NaN();
  expect_rejected(c, ErrorCode::kInvalidArgument, "exp n NaN");
  c = good;
  c.merge = static_cast<MergeScheme>(7);
  expect_rejected(c, ErrorCode::kUnknownMergeScheme, "merge value outside the enum");
  c = good;
  c.max_weight = -1;
  expect_rejected(c, ErrorCode::kInvalidArgument, "negative max weight");
  EXPECT_EQ(error_code_of([] { (void)parse_merge_scheme("median"); }), ErrorCode::kUnknownMergeScheme);
  EXPECT_EQ(parse_merge_scheme("exp"), MergeScheme::kExp);
}

TEST_F(VolumeConfigErrors, VolumeOverTheDeviceLimitsFailsBeforeAllocatingAndNamesTheLimit) {
  const DeviceLimits& limits = engine->device().limits;
  // One x-plane larger than a binding may cover.
  VolumeConfig wide = VolumeConfig::cube(8, 1.0, 0.5, Eigen::Vector3d::Zero());
  const auto side = static_cast<int64_t>(std::sqrt(double(limits.max_storage_buffer_range) / 8.0)) + 16;
  wide.dims = {4, side, side};
  try {
    TsdfVolume v(*engine, wide);
    ADD_FAILURE() << "a plane over maxStorageBufferRange must be rejected";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kDeviceLimit);
    EXPECT_NE(std::string(e.what()).find("maxStorageBufferRange"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("MiB"), std::string::npos) << e.what();
  }
  // Far more memory than the device has (4096³ × 8 B = 512 GiB).
  VolumeConfig huge = VolumeConfig::cube(4096, 1.2, 0.15, Eigen::Vector3d::Zero());
  try {
    TsdfVolume v(*engine, huge);
    ADD_FAILURE() << "a 512 GiB volume must be rejected";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kDeviceLimit);
    EXPECT_NE(std::string(e.what()).find("MiB"), std::string::npos) << e.what();
  }
  // The paper's 512³ fits in 8 slabs of 128 MiB on a device with lavapipe's limits.
  DeviceLimits lavapipe_like{};
  lavapipe_like.max_storage_buffer_range = 128ull << 20;
  lavapipe_like.max_memory_allocation_size = 2ull << 30;
  lavapipe_like.max_buffer_size = 4ull << 30;
  lavapipe_like.device_local_heap_bytes = 16ull << 30;
  const VolumeLayout layout =
      plan_volume_layout(VolumeConfig::cube(512, 1.2, 0.15, Eigen::Vector3d::Zero()), lavapipe_like);
  EXPECT_EQ(layout.slab_count, 8);
  EXPECT_EQ(layout.planes_per_slab, 64);
  EXPECT_EQ(layout.total_bytes, 1ull << 30);
  // An axis beyond what a work-list entry holds (1024 blocks of 8) is refused before any
  // allocation, whatever the memory.
  VolumeConfig long_axis = VolumeConfig::cube(8, 1.2, 0.15, Eigen::Vector3d::Zero());
  long_axis.dims = {8, 8, 8200};
  try {
    (void)plan_volume_layout(long_axis, lavapipe_like);
    ADD_FAILURE() << "an 8200-voxel axis must be rejected";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kDeviceLimit);
    EXPECT_NE(std::string(e.what()).find("8192"), std::string::npos) << e.what();
    // The same numbers as values (what forcefield.DeviceLimitError carries in Python).
    ASSERT_TRUE(e.device_limit().has_value());
    EXPECT_EQ(e.device_limit()->limit_value, 8192u);
    EXPECT_EQ(e.device_limit()->requested, 8200u);
    EXPECT_EQ(e.device_limit()->unit, "voxels");
  }
  // One x-plane over a binding: the limit is maxStorageBufferRange, in bytes.
  VolumeConfig wide_plane = VolumeConfig::cube(8, 1.2, 0.15, Eigen::Vector3d::Zero());
  wide_plane.dims = {1, 4200, 4200};  // 4200² voxels of 8 bytes = 134.6 MiB > 128 MiB
  try {
    (void)plan_volume_layout(wide_plane, lavapipe_like);
    ADD_FAILURE() << "a 134.6 MiB plane must be rejected";
  } catch (const Error& e) {
    ASSERT_TRUE(e.device_limit().has_value()) << e.what();
    EXPECT_EQ(e.device_limit()->limit, "maxStorageBufferRange");
    EXPECT_EQ(e.device_limit()->limit_value, 128ull << 20);
    EXPECT_EQ(e.device_limit()->requested, 4200ull * 4200ull * 8ull);
    EXPECT_EQ(e.device_limit()->unit, "bytes");
  }
  long_axis.dims = {8, 8, 8192};
  EXPECT_NO_THROW((void)plan_volume_layout(long_axis, lavapipe_like));
}

}  // namespace
}  // namespace forcefield
