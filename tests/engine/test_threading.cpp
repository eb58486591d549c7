// The engine's threading rules (the "Thread safety:" paragraph of each public header) and the
// map state every thread may read (TsdfVolume::map_state(), ForceQuery's QueriedMap).
#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <vector>

#include "forcefield/camera.h"
#include "forcefield/error.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/scene.h"
#include "test_scenes.h"
#include "vulkan_test.h"

namespace forcefield {
namespace {

using testing::analytic_scenes;
using testing::small_camera;
using testing::small_volume;
using testing::three_views;

class MapStateTest : public testing::VulkanTest {};

void expect_state(const MapState& s, int64_t frames, int64_t id, int64_t stamp_ns, uint64_t generation,
                  const char* where) {
  EXPECT_EQ(s.frames, frames) << where;
  EXPECT_EQ(s.newest.id, id) << where;
  EXPECT_EQ(s.newest.stamp_ns, stamp_ns) << where;
  EXPECT_EQ(s.generation, generation) << where;
}

// One thread: frames count and stamp the newest frame, write() and reset() advance the
// generation by 2 (odd only while they run), reset() clears the frames and the stamp, and every
// query reports the state it read and, nothing overlapping it, consistent = true.
TEST_F(MapStateTest, FramesStampsAndGenerationsAsDocumented) {
  const auto ts = analytic_scenes()[0];
  const Intrinsics K = small_camera();
  const VolumeConfig config = small_volume(MergeScheme::kAverage);
  TsdfVolume volume(*engine, config);
  ProjectiveIntegrator integrator(*engine, volume);
  expect_state(volume.map_state(), 0, -1, -1, 0, "new volume");
  const auto views = three_views();
  integrator.integrate(volume, render_depth(ts.scene, K, views[0], 0.1, 3.0), K, views[0], {}, FrameStamp{7, 1000});
  expect_state(volume.map_state(), 1, 7, 1000, 0, "one frame");
  integrator.integrate(volume, render_depth(ts.scene, K, views[1], 0.1, 3.0), K, views[1], {}, FrameStamp{8, 2000});
  expect_state(volume.map_state(), 2, 8, 2000, 0, "two frames");
  EXPECT_EQ(volume.frames_integrated(), 2);
  EXPECT_EQ(volume.generation(), 0u);

  const std::vector<Eigen::Vector3d> points{{0.0, 0.0, 0.05}, {0.05, -0.02, 0.03}};
  for (const ForceBackend backend : {ForceBackend::kDevice, ForceBackend::kHost}) {
    if (backend == ForceBackend::kHost && engine->device().type != DeviceType::kCpu) continue;
    ForceQuery query(*engine, volume, ForceQueryOptions{backend});
    std::vector<ForceResult> out(points.size());
    const QueriedMap seen = query.compute(points, ForceParams{}, out);
    EXPECT_TRUE(seen.consistent) << to_string(backend);
    expect_state(seen.state, 2, 8, 2000, 0, to_string(backend));
    const ForceQueryResult r = query.query(points, ForceParams{}, Eigen::Matrix4d::Identity(), 10.0);
    EXPECT_TRUE(r.consistent) << to_string(backend);
    expect_state(r.map_state, 2, 8, 2000, 0, to_string(backend));
  }

  VolumeData box = VolumeData::box({0, 0, 0}, {2, 2, 2});
  box.tsdf_m.assign(8, 0.01f);
  box.weight.assign(8, 1.0f);
  volume.write(box);
  expect_state(volume.map_state(), 2, 8, 2000, 2, "after write");
  volume.reset();
  expect_state(volume.map_state(), 0, -1, -1, 4, "after reset");
  EXPECT_FALSE(volume.map_state().changing());
  integrator.integrate(volume, render_depth(ts.scene, K, views[2], 0.1, 3.0), K, views[2]);
  expect_state(volume.map_state(), 1, -1, -1, 4, "a frame without a stamp");
  // A refused write changes nothing, the generation included.
  VolumeData bad = box;
  bad.weight[3] = -1.0f;
  EXPECT_THROW(volume.write(bad), Error);
  expect_state(volume.map_state(), 1, -1, -1, 4, "after a refused write");
}

}  // namespace
}  // namespace forcefield
