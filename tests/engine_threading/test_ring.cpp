// Asynchronous integration (ProjectiveIntegrator::submit / poll / wait_idle and its ring of
// per-frame resources): the same volume as integrate(), bit for bit, whatever the ring size and
// however the frames are retired; the volume's read / write / reset wait for frames in flight.
#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "forcefield/camera.h"
#include "forcefield/error.h"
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

struct Frame {
  DepthImage depth;
  Intrinsics K;
  Eigen::Matrix4d T_W_C;
};

// Six frames of the sphere before a wall, from three views, in two image sizes (so slots hold
// buffers of different sizes and must recreate theirs when the size changes).
std::vector<Frame> frames() {
  const Scene scene = analytic_scenes()[1].scene;
  const Intrinsics small = small_camera();
  const Intrinsics smaller = pinhole(105.0, 105.0, 59.5, 44.5, 120, 90);
  std::vector<Frame> out;
  const auto views = three_views();
  for (int f = 0; f < 6; ++f) {
    const Intrinsics& K = f % 3 == 2 ? smaller : small;
    const Eigen::Matrix4d& T_W_C = views[size_t(f) % views.size()];
    out.push_back({render_depth(scene, K, T_W_C, 0.1, 3.0), K, T_W_C});
  }
  return out;
}

bool bit_identical(const VolumeData& a, const VolumeData& b) {
  return a.tsdf_m.size() == b.tsdf_m.size() &&
         std::memcmp(a.tsdf_m.data(), b.tsdf_m.data(), a.tsdf_m.size() * sizeof(float)) == 0 &&
         std::memcmp(a.weight.data(), b.weight.data(), a.weight.size() * sizeof(float)) == 0;
}

class RingTest : public testing::VulkanTest {};

// submit() + poll() / wait_idle() with rings of 1, 2 and 3 slots give the volume integrate()
// gives, bit for bit, in both storages; never more frames in flight than slots; every frame is
// counted and the newest stamp published once retired.
TEST_F(RingTest, SubmitGivesTheVolumeIntegrateGivesForEveryRingSize) {
  const std::vector<Frame> seq = frames();
  for (const VoxelStorage storage : {VoxelStorage::kFloat32, VoxelStorage::kCompact16}) {
    VolumeConfig config = small_volume(MergeScheme::kExp);
    config.storage = storage;
    TsdfVolume reference(*engine, config);
    ProjectiveIntegrator sync(*engine, reference);
    for (const Frame& f : seq) sync.integrate(reference, f.depth, f.K, f.T_W_C);
    const VolumeData expected = reference.read_all();
    for (const uint32_t ring : {1u, 2u, 3u}) {
      const std::string what = std::string(to_string(storage)) + " ring " + std::to_string(ring);
      TsdfVolume volume(*engine, config);
      ProjectiveIntegrator integrator(*engine, volume, ProjectiveIntegratorOptions{ring});
      EXPECT_EQ(integrator.ring_size(), ring);
      int64_t retired = 0;
      for (size_t i = 0; i < seq.size(); ++i) {
        const Frame& f = seq[i];
        // Two cameras taking turns (issue 15: a camera id per frame in the map state).
        integrator.submit(volume, f.depth, f.K, f.T_W_C, {}, FrameStamp{int64_t(i), 1000 * int64_t(i), int64_t(i % 2)});
        EXPECT_LE(integrator.frames_in_flight(), int(ring)) << what;
        EXPECT_GE(integrator.frames_in_flight(), 1) << what;
        if (i % 2 == 1) retired += integrator.poll();
        EXPECT_LE(volume.frames_integrated(), int64_t(i) + 1) << what;
      }
      integrator.wait_idle();
      EXPECT_EQ(integrator.frames_in_flight(), 0) << what;
      EXPECT_LE(retired, int64_t(seq.size())) << what;
      const MapState state = volume.map_state();
      EXPECT_EQ(state.frames, int64_t(seq.size())) << what;
      EXPECT_EQ(state.newest.id, int64_t(seq.size()) - 1) << what;
      EXPECT_EQ(state.newest.stamp_ns, 1000 * (int64_t(seq.size()) - 1)) << what;
      EXPECT_EQ(state.newest.camera_id, int64_t((seq.size() - 1) % 2)) << what;
      EXPECT_TRUE(bit_identical(volume.read_all(), expected)) << what;
      EXPECT_EQ(integrator.poll(), 0) << what;  // nothing left to retire
    }
  }
}

// The volume's own GPU work (readback, upload, clear) follows the frames in flight: it waits for
// the bound integrator first, so a readback right after submit() shows the submitted frames,
// counted, and a reset() right after submit() leaves an empty volume with no frame counted.
TEST_F(RingTest, ReadWriteAndResetWaitForFramesInFlight) {
  const std::vector<Frame> seq = frames();
  const VolumeConfig config = small_volume(MergeScheme::kAverage);
  TsdfVolume reference(*engine, config);
  ProjectiveIntegrator sync(*engine, reference);
  for (size_t i = 0; i < 3; ++i) sync.integrate(reference, seq[i].depth, seq[i].K, seq[i].T_W_C);

  TsdfVolume volume(*engine, config);
  ProjectiveIntegrator integrator(*engine, volume, ProjectiveIntegratorOptions{3});
  for (size_t i = 0; i < 3; ++i) integrator.submit(volume, seq[i].depth, seq[i].K, seq[i].T_W_C);
  const VolumeData after_three = volume.read_all();  // waits for the three frames
  EXPECT_EQ(integrator.frames_in_flight(), 0);
  EXPECT_EQ(volume.frames_integrated(), 3);
  EXPECT_TRUE(bit_identical(after_three, reference.read_all()));

  // write() after a submit: the upload lands after the frame, so the box holds what was written.
  integrator.submit(volume, seq[3].depth, seq[3].K, seq[3].T_W_C);
  VolumeData box = VolumeData::box({20, 20, 20}, {4, 4, 4});
  box.tsdf_m.assign(64, 0.02f);
  box.weight.assign(64, 3.0f);
  volume.write(box);
  EXPECT_EQ(volume.frames_integrated(), 4);
  const VolumeData read_box = volume.read({20, 20, 20}, {4, 4, 4});
  EXPECT_TRUE(bit_identical(read_box, box));

  integrator.submit(volume, seq[4].depth, seq[4].K, seq[4].T_W_C);
  integrator.submit(volume, seq[5].depth, seq[5].K, seq[5].T_W_C);
  volume.reset();
  EXPECT_EQ(integrator.frames_in_flight(), 0);
  EXPECT_EQ(volume.frames_integrated(), 0);
  const VolumeData cleared = volume.read_all();
  for (const float w : cleared.weight) ASSERT_EQ(w, 0.0f);
}

// Refusals change nothing: a bad ring size, another volume, a bad frame — no frame goes in flight.
TEST_F(RingTest, RefusedSubmitsChangeNothing) {
  const std::vector<Frame> seq = frames();
  const VolumeConfig config = small_volume(MergeScheme::kAverage);
  TsdfVolume volume(*engine, config), other(*engine, config);
  for (const uint32_t bad : {0u, ProjectiveIntegratorOptions::kMaxRingSize + 1}) {
    try {
      ProjectiveIntegrator refused(*engine, volume, ProjectiveIntegratorOptions{bad});
      ADD_FAILURE() << "ring size " << bad << " accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      EXPECT_NE(std::string(e.what()).find("ring_size"), std::string::npos) << e.what();
    }
  }
  ProjectiveIntegrator integrator(*engine, volume);
  EXPECT_THROW(integrator.submit(other, seq[0].depth, seq[0].K, seq[0].T_W_C), Error);
  DepthImage wrong = seq[0].depth;
  wrong.depth_m.pop_back();
  EXPECT_THROW(integrator.submit(volume, wrong, seq[0].K, seq[0].T_W_C), Error);
  EXPECT_THROW(integrator.submit(volume, seq[0].depth, seq[0].K, Eigen::Matrix4d::Zero()), Error);
  // A camera id below −1 ("not given") is out of range.
  try {
    integrator.submit(volume, seq[0].depth, seq[0].K, seq[0].T_W_C, {}, FrameStamp{0, 0, -2});
    ADD_FAILURE() << "camera_id -2 accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("camera_id -2 out of range"), std::string::npos) << e.what();
  }
  EXPECT_EQ(integrator.frames_in_flight(), 0);
  EXPECT_EQ(volume.frames_integrated(), 0);
  EXPECT_EQ(volume.map_state().newest.camera_id, -1);
  // Block statistics describe a retired frame only.
  integrator.submit(volume, seq[0].depth, seq[0].K, seq[0].T_W_C);
  if (integrator.frames_in_flight() > 0) {
    EXPECT_FALSE(integrator.last_block_stats().available);
  }
  integrator.wait_idle();
  if (engine->device().type == DeviceType::kCpu) {
    EXPECT_TRUE(integrator.last_block_stats().available);
  }
}

// An integrator destroyed with frames in flight waits for them (validation stays silent), and
// the frames are counted.
TEST_F(RingTest, DestroyingAnIntegratorWaitsForItsFrames) {
  const std::vector<Frame> seq = frames();
  TsdfVolume volume(*engine, small_volume(MergeScheme::kAverage));
  {
    ProjectiveIntegrator integrator(*engine, volume, ProjectiveIntegratorOptions{3});
    for (size_t i = 0; i < 3; ++i) integrator.submit(volume, seq[i].depth, seq[i].K, seq[i].T_W_C);
  }
  EXPECT_EQ(volume.frames_integrated(), 3);
  // The volume no longer waits for the destroyed integrator (it unregistered itself).
  volume.reset();
  EXPECT_EQ(volume.frames_integrated(), 0);
}

}  // namespace
}  // namespace forcefield
