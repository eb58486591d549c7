// The real-time paths allocate nothing in steady state: ProjectiveIntegrator::submit / poll /
// wait_idle / integrate, TsdfVolume::map_state and ForceQuery's host path (compute into a span).
// A replaced global operator new counts every C++ allocation of the process, which is why this is
// an executable of its own (label engine_alloc, which `ctest -L engine` includes).
//
// The engine here runs without the validation layer: the layer allocates (through this very
// operator new) on every call it checks, so it would count its own bookkeeping, not ours. Mesa's
// lavapipe is C and allocates through malloc, which is not counted; what is counted is what the
// engine's C++ does per frame (std::vector, std::function, std::string, Vulkan-Hpp's vectors).
// How it was shown to fail: with the per-frame `std::vector<uint32_t> args` of the original record
// lambda back in submit() it counts one allocation per frame: 21 (20 submits and one integrate()).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <memory>
#include <new>
#include <vector>

#include "forcefield/camera.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/scene.h"
#include "test_scenes.h"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
void* operator new(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return std::malloc(size ? size : 1);
}
void* operator new[](std::size_t size) { return operator new(size); }
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept { return operator new(size, std::nothrow); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

namespace forcefield {
namespace {

TEST(EngineAllocations, SubmitPollAndHostQueriesAllocateNothingInSteadyState) {
  Engine engine;  // no validation layer (see the top of this file)
  const Intrinsics K = testing::small_camera();
  const Scene scene = testing::analytic_scenes()[1].scene;
  std::vector<DepthImage> depth;
  const auto views = testing::three_views();
  for (const auto& T_W_C : views) depth.push_back(render_depth(scene, K, T_W_C, 0.1, 3.0));
  TsdfVolume volume(engine, testing::small_volume(MergeScheme::kAverage));
  ProjectiveIntegrator integrator(engine, volume, ProjectiveIntegratorOptions{2});
  const bool host = engine.device().type == DeviceType::kCpu;
  std::unique_ptr<ForceQuery> query;
  if (host) query = std::make_unique<ForceQuery>(engine, volume, ForceQueryOptions{ForceBackend::kHost});
  const std::vector<Eigen::Vector3d> points{{0.0, 0.0, 0.02}, {0.05, -0.03, 0.05}, {-0.04, 0.02, 0.0}};
  std::vector<ForceResult> out(points.size());
  ForceParams params;
  params.n = 7;
  params.sigma_samples = default_sigma_samples(7);

  // Warm-up: every slot has seen the image size, the workspace has seen (n, σ).
  for (int f = 0; f < 4; ++f) {
    integrator.submit(volume, depth[size_t(f) % depth.size()], K, views[size_t(f) % views.size()], {},
                      FrameStamp{f, 1000 * f});
    (void)integrator.poll();
    if (query) (void)query->compute(points, params, out);
  }
  integrator.wait_idle();

  const long before = g_allocations.load();
  int64_t frames_seen = 0;
  for (int f = 4; f < 24; ++f) {
    integrator.submit(volume, depth[size_t(f) % depth.size()], K, views[size_t(f) % views.size()], {},
                      FrameStamp{f, 1000 * f});
    (void)integrator.poll();
    if (query) {
      const QueriedMap seen = query->compute(points, params, out);
      frames_seen = seen.state.frames;
    }
    frames_seen = std::max(frames_seen, volume.map_state().frames);
  }
  integrator.wait_idle();
  integrator.integrate(volume, depth[0], K, views[0]);
  const long during = g_allocations.load() - before;
  EXPECT_EQ(during, 0) << "allocations in 20 submit/poll/query rounds and one integrate()";
  EXPECT_EQ(volume.frames_integrated(), 25);
  EXPECT_GT(frames_seen, 0);
}

}  // namespace
}  // namespace forcefield
