// The threading rule of forcefield.Volume (python/module/src/volume.h), checked on its C++ core so
// that the ThreadSanitizer build (scripts/run test-tsan) sees every lock: an owner thread that
// integrates, reads, saves and resets while other threads query forces and read the map state.
// The Python side of the same rule (the GIL released, a second Python thread running) is
// tests/python_module/test_threads.py.
#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <memory>
#include <thread>
#include <vector>

#include "forcefield/engine.h"
#include "forcefield/force.h"
#include "scene/scene.h"
#include "test_scenes.h"
#include "volume.h"
#include "vulkan_test.h"

namespace forcefield::testing {
namespace {

std::vector<DepthImage> frames_of(const Scene& scene) {
  std::vector<DepthImage> out;
  for (const Eigen::Matrix4d& T_W_C : three_views())
    out.push_back(render_depth(scene, small_camera(), T_W_C, 0.1, 3.0));
  return out;
}

TEST(PythonVolume, QueriesOnOtherThreadsWhileTheOwnerIntegratesReadsSavesAndResets) {
  auto engine = std::make_shared<Engine>(validated_options());
  const Scene scene = analytic_scenes()[2].scene;  // box on floor
  const std::vector<DepthImage> frames = frames_of(scene);
  const std::vector<Eigen::Matrix4d> poses = three_views();
  const std::vector<Eigen::Vector3d> points{{0.0, 0.0, 0.12}, {0.15, 0.1, 0.0}, {-0.1, -0.1, 0.05}};
  ForceParams params;
  params.n = 5;
  params.sigma_samples = default_sigma_samples(5);

  python::Volume volume(engine, small_volume(MergeScheme::kExp));
  std::atomic<bool> stop{false};
  std::atomic<int> queries{0};
  std::atomic<int64_t> max_frames_seen{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t) {
    threads.emplace_back([&, t] {
      while (!stop.load()) {
        const python::ForceCall call =
            volume.forces(points, params, t == 0 ? ForceBackend::kAuto : ForceBackend::kDevice);
        EXPECT_EQ(call.results.size(), points.size());
        int64_t seen = max_frames_seen.load();
        while (call.map_state.frames > seen && !max_frames_seen.compare_exchange_weak(seen, call.map_state.frames)) {
        }
        ++queries;
      }
    });
  }
  threads.emplace_back([&] {
    while (!stop.load()) {
      const MapState state = volume.map_state();
      EXPECT_GE(state.frames, 0);
      EXPECT_LE(state.frames, int64_t(frames.size()));
      EXPECT_GE(volume.frames_integrated(), 0);
      std::this_thread::yield();
    }
  });
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("forcefield-python-volume-" + std::to_string(::getpid()));
  for (int repeat = 0; repeat < 2; ++repeat) {
    for (size_t f = 0; f < frames.size(); ++f) {
      volume.integrate(frames[f], small_camera(), poses[f], IntegrationParams{}, FrameStamp{int64_t(f), -1});
      (void)volume.read({0, 0, 0}, {8, 8, 8});
    }
    volume.save(dir);
    if (repeat == 0) volume.reset();
  }
  // Let the queries see the final map at least once.
  const int before = queries.load();
  while (queries.load() < before + 4) std::this_thread::yield();
  stop = true;
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(max_frames_seen.load(), int64_t(frames.size()));

  // The same frames fused with nobody else around: the same voxels, and the saved folder holds them.
  python::Volume reference(engine, small_volume(MergeScheme::kExp));
  for (size_t f = 0; f < frames.size(); ++f) reference.integrate(frames[f], small_camera(), poses[f], {}, {});
  const VolumeData a = volume.read({0, 0, 0}, volume.config().dims);
  const VolumeData b = reference.read({0, 0, 0}, reference.config().dims);
  EXPECT_EQ(a.tsdf_m, b.tsdf_m);
  EXPECT_EQ(a.weight, b.weight);
  int format = 0;
  const auto loaded = python::Volume::load(engine, dir, &format);
  EXPECT_EQ(loaded->frames_integrated(), int64_t(frames.size()));
  EXPECT_EQ(loaded->read({0, 0, 0}, loaded->config().dims).tsdf_m, a.tsdf_m);
  std::filesystem::remove_all(dir);
  for (const auto& m : engine->validation_messages()) ADD_FAILURE() << "Vulkan validation: " << m;
}

}  // namespace
}  // namespace forcefield::testing
