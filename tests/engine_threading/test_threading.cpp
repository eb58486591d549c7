// The engine's threading rules (the "Thread safety:" paragraph of each public header), one test
// per rule, and the map state every thread may read (TsdfVolume::map_state(), QueriedMap).
//
// What the tests assert never depends on timing: how the threads interleave decides how many
// reads land mid-frame, not whether an assertion holds. Every read another thread makes is
// checked against what the rule allows (a state the voxel passes through, a snapshot that obeys
// the stamps' invariants, a result equal to one computed with nothing running). Threads start
// with a handshake (each side waits until the other has done one step), so every check runs at
// least once; assertions run on the main thread after join. Shared variables are atomics and
// mapped GPU memory is read through atomic loads only, so ThreadSanitizer has nothing to report.
//
// How each was shown to fail (each change made temporarily, then reverted; 2-core VM, lavapipe):
// - TornFree…/float32_*: Float32Voxels::load as two 32-bit loads (tsdf, then weight) in
//   engine/src/forces/voxel_sources.h: every run of both float32 layouts (3 of 3 with
//   --gtest_repeat=3) reported 5 to 8 torn voxels (tsdf of frame k, weight of frame k + 1).
//   compact16 has one word per voxel and nothing to tear: it is the control.
// - MapState…NeverTorn: map_state() returning its first read without the seqlock's check: 8 of 8
//   runs (--gtest_repeat=8) reported snapshots whose id, frames and stamp disagree.
// - …ResetAndWrite…: QueriedMap::consistent always true: 3 of 3 runs reported host queries
//   "consistent" on a mixture of states. (The device half cannot fail on a one-queue device:
//   there the device pass never overlaps a reset or write; it is for two-queue devices.)
// - TwoThreads… and SubmitAndPoll…: with the queue lock removed from ProjectiveIntegrator::submit
//   the validation layer's thread-safety check reported vkQueueSubmit from two threads at once
//   in about one run in three (a timing-dependent catch; the bit-for-bit comparisons are not).
//   SubmitAndPoll… and the ring tests also failed, every run, with poll() publishing no frame for
//   one stamp (the frame counts differ).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "forcefield/camera.h"
#include "forcefield/cpu_block_culler.h"
#include "forcefield/cpu_force_query.h"
#include "forcefield/cpu_projective_integrator.h"
#include "forcefield/cpu_tsdf_volume.h"
#include "forcefield/error.h"
#include "forcefield/force.h"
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
class ThreadingTest : public testing::VulkanTest {};

void expect_state(const MapState& s, int64_t frames, int64_t id, int64_t stamp_ns, uint64_t generation,
                  const char* where) {
  EXPECT_EQ(s.frames, frames) << where;
  EXPECT_EQ(s.newest.id, id) << where;
  EXPECT_EQ(s.newest.stamp_ns, stamp_ns) << where;
  EXPECT_EQ(s.generation, generation) << where;
}

uint64_t bits(const VoxelSample& v) {
  uint32_t t, w;
  std::memcpy(&t, &v.tsdf_m, 4);
  std::memcpy(&w, &v.weight, 4);
  return uint64_t{t} | uint64_t{w} << 32;
}

bool same_bits(const ForceResult& a, const ForceResult& b) {
  const auto eq = [](double x, double y) { return std::memcmp(&x, &y, sizeof x) == 0; };
  for (int i = 0; i < 3; ++i) {
    if (!eq(a.force_W[i], b.force_W[i]) || !eq(a.gradient_W[i], b.gradient_W[i])) return false;
  }
  return eq(a.distance_m, b.distance_m) && eq(a.observed_fraction, b.observed_fraction) && a.status == b.status &&
         a.filled == b.filled && a.observed_count == b.observed_count;
}

bool same_bits(const std::vector<ForceResult>& a, const std::vector<ForceResult>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!same_bits(a[i], b[i])) return false;
  }
  return true;
}

bool same_bits(const VolumeData& a, const VolumeData& b) {
  return a.tsdf_m.size() == b.tsdf_m.size() &&
         std::memcmp(a.tsdf_m.data(), b.tsdf_m.data(), a.tsdf_m.size() * sizeof(float)) == 0 &&
         std::memcmp(a.weight.data(), b.weight.data(), a.weight.size() * sizeof(float)) == 0;
}

// Waits (spinning politely) until `counter` exceeds `value`. With value = counter.load() + 1 the
// other thread has completed an iteration that began after this call (the one in progress at the
// call ends with the first increment, the next one with the second).
void wait_past(const std::atomic<int64_t>& counter, int64_t value) {
  while (counter.load(std::memory_order_acquire) <= value) std::this_thread::yield();
}

// Two planar scenes, a table at z = 0 and one at z = 3 cm, seen from above: average merging then
// moves every voxel of the band through a new (tsdf, weight) pair each frame.
struct PlanarFrames {
  Intrinsics K = small_camera();
  Eigen::Matrix4d T_W_C = look_at_T_W_C({0.02, -0.03, 0.70}, {0, 0, 0}, Eigen::Vector3d::UnitY());
  DepthImage a, b;
  PlanarFrames() {
    Plane low, high;
    high.point_W = Eigen::Vector3d(0, 0, 0.03);
    a = render_depth(Scene({Solid(low)}), K, T_W_C, 0.1, 3.0);
    b = render_depth(Scene({Solid(high)}), K, T_W_C, 0.1, 3.0);
  }
  const DepthImage& frame(int64_t f) const { return f % 2 == 0 ? a : b; }
};

// The central 16 × 16 columns of the volume over the planes' band (z from −6 cm to +9 cm).
std::vector<std::array<int64_t, 3>> probe_voxels(const VolumeConfig& config) {
  std::vector<std::array<int64_t, 3>> probe;
  for (int64_t i = 24; i < 40; ++i) {
    for (int64_t j = 24; j < 40; ++j) {
      for (int64_t k = 0; k < config.dims[2]; ++k) {
        const double z = config.voxel_center_m(i, j, k).z();
        if (z > -0.06 && z < 0.09) probe.push_back({i, j, k});
      }
    }
  }
  return probe;
}

// Control points a few cm above the tables.
std::vector<Eigen::Vector3d> control_points() {
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < 16; ++i) p.emplace_back(-0.06 + 0.008 * i, 0.01 * (i % 5) - 0.02, 0.045 + 0.002 * (i % 3));
  return p;
}

ForceParams small_params() {
  ForceParams p;
  p.n = 5;
  p.sigma_samples = default_sigma_samples(5);
  return p;
}

// ---------------------------------------------------------------------------------------------
// Map state, one thread: frames count and stamp the newest frame, write() and reset() advance the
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
    if (backend == ForceBackend::kDevice) {
      std::vector<VoxelSample> sample(1);
      const std::array<int64_t, 3> ijk{0, 0, 0};
      EXPECT_THROW((void)query.read_voxels(std::span(&ijk, 1), sample), Error);
    }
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

// ---------------------------------------------------------------------------------------------
// Rule (force_query.h, kHost; tsdf_volume.h): a host query may read the volume from any thread
// while the owner thread integrates, and sees every voxel whole — its (tsdf, weight) pair is one
// of the states that voxel passes through — never older than the frames the map state counted
// before the read, never newer than the frames submitted after it, and never going back.
//
// The states are the probe voxels read back after each frame of the same sequence integrated
// with integrate() on a second volume (the GPU is deterministic: the same frames give the same
// bits). Three layouts: float32 with aligned rows (u64vec4 stores), float32 with nz = 62 (the
// per-voxel uint64_t stores) and compact16 (one uint per voxel).
//
// Shown to fail: with Float32Voxels::load as two 32-bit loads (tsdf, weight) this reported torn
// pairs — a tsdf of frame k with the weight of frame k + 1 — in both float32 layouts, 5 to 8 per
// run on the 2-core VM. A run that catches none is possible in principle (the window is two
// instructions wide); the reader is a tight loop over ~4000 voxels for 100 frames to make that
// unlikely. A correct loader can never fail it.
class TornFreeTest : public ThreadingTest, public ::testing::WithParamInterface<int> {};

TEST_P(TornFreeTest, HostReadsSeeOnlyStatesEachVoxelPassesThrough) {
  if (engine->device().type != DeviceType::kCpu) GTEST_SKIP() << "the host path applies to CPU devices";
  VolumeConfig config = small_volume(MergeScheme::kAverage);
  if (GetParam() == 1) config.dims[2] = 62;
  if (GetParam() == 2) config.storage = VoxelStorage::kCompact16;
  const PlanarFrames frames;
  const auto probe = probe_voxels(config);
  ASSERT_GT(probe.size(), 3000u);
  constexpr int64_t kFrames = 100;

  // The states: after 0, 1, … kFrames frames.
  std::vector<std::vector<uint64_t>> states;
  {
    TsdfVolume reference(*engine, config);
    ProjectiveIntegrator integrator(*engine, reference);
    ForceQuery reader(*engine, reference, ForceQueryOptions{ForceBackend::kHost});
    std::vector<VoxelSample> sample(probe.size());
    for (int64_t f = 0; f <= kFrames; ++f) {
      if (f > 0) integrator.integrate(reference, frames.frame(f - 1), frames.K, frames.T_W_C);
      (void)reader.read_voxels(probe, sample);
      std::vector<uint64_t>& s = states.emplace_back(probe.size());
      for (size_t p = 0; p < probe.size(); ++p) s[p] = bits(sample[p]);
    }
  }
  size_t changing = 0;  // probe voxels whose state changes on every frame
  for (size_t p = 0; p < probe.size(); ++p) {
    bool every = true;
    for (int64_t f = 1; f <= kFrames; ++f) every = every && states[size_t(f)][p] != states[size_t(f) - 1][p];
    changing += every;
  }
  EXPECT_GT(changing, probe.size() / 3) << "the scenes must move most probe voxels every frame";

  TsdfVolume volume(*engine, config);
  ProjectiveIntegrator integrator(*engine, volume, ProjectiveIntegratorOptions{2});
  ForceQuery reader(*engine, volume, ForceQueryOptions{ForceBackend::kHost});
  std::atomic<int64_t> submitted{0}, reads{0};
  std::atomic<bool> stop{false};
  struct Torn {
    size_t probe;
    uint64_t seen;
    int64_t lo, hi;
  };
  std::vector<Torn> torn;  // the reader's; read after join
  int64_t mid_frame_reads = 0, inconsistent = 0, frames_went_back = 0;
  std::thread reader_thread([&] {
    std::vector<VoxelSample> sample(probe.size());
    std::vector<int64_t> floor(probe.size(), 0);
    int64_t last_frames = 0;
    while (!stop.load(std::memory_order_acquire)) {
      const QueriedMap seen = reader.read_voxels(probe, sample);
      const int64_t hi = submitted.load(std::memory_order_acquire);
      const int64_t lo = seen.state.frames;
      inconsistent += !seen.consistent;
      frames_went_back += lo < last_frames;
      last_frames = lo;
      mid_frame_reads += lo < hi;
      for (size_t p = 0; p < probe.size(); ++p) {
        const uint64_t v = bits(sample[p]);
        int64_t k = std::max(lo, floor[p]);
        while (k <= hi && states[size_t(k)][p] != v) ++k;
        if (k > hi) {
          if (torn.size() < 8) torn.push_back({p, v, std::max(lo, floor[p]), hi});
        } else {
          floor[p] = k;
        }
      }
      reads.fetch_add(1, std::memory_order_acq_rel);
    }
  });
  wait_past(reads, 0);
  for (int64_t f = 0; f < kFrames; ++f) {
    submitted.store(f + 1, std::memory_order_release);  // before the device can touch the frame
    integrator.submit(volume, frames.frame(f), frames.K, frames.T_W_C, {}, FrameStamp{f, 1000 * f});
    (void)integrator.poll();
  }
  integrator.wait_idle();
  wait_past(reads, reads.load() + 1);  // at least one whole read begun after the last frame
  stop.store(true, std::memory_order_release);
  reader_thread.join();

  std::printf("[torn-free %d] %lld reads, %lld while frames were in flight, %zu of %zu voxels change every frame\n",
              GetParam(), (long long)reads.load(), (long long)mid_frame_reads, changing, probe.size());
  EXPECT_EQ(inconsistent, 0) << "no reset() or write() ran";
  EXPECT_EQ(frames_went_back, 0);
  for (const Torn& t : torn) {
    const auto& ijk = probe[t.probe];
    ADD_FAILURE() << "voxel (" << ijk[0] << ", " << ijk[1] << ", " << ijk[2] << ") read as bits 0x" << std::hex
                  << t.seen << std::dec << ", no state of frames " << t.lo << " … " << t.hi;
  }
  EXPECT_EQ(volume.frames_integrated(), kFrames);
}

std::string layout_name(const ::testing::TestParamInfo<int>& p) {
  return p.param == 0 ? "float32_aligned" : p.param == 1 ? "float32_unaligned" : "compact16";
}
INSTANTIATE_TEST_SUITE_P(Layouts, TornFreeTest, ::testing::Values(0, 1, 2), layout_name);

// ---------------------------------------------------------------------------------------------
// Rule (tsdf_volume.h): map_state() may be read from any thread while the owner integrates and
// resets, and is one consistent snapshot. Frame f of cycle c has id c·1000 + f and stamp id·1000
// + 7, and every cycle starts with a reset(): a torn snapshot breaks id ↔ frames ↔ stamp ↔
// generation, a stale one breaks monotonicity.
TEST_F(ThreadingTest, MapStateReadConcurrentlyWithIntegrationAndResetIsNeverTorn) {
  const PlanarFrames frames;
  // A coarse volume (32³ of 2 cm): short frames, many publications for the reader to meet.
  VolumeConfig config = VolumeConfig::cube(32, 0.64, 0.05, Eigen::Vector3d(-0.32, -0.32, -0.20));
  config.merge = MergeScheme::kAverage;
  TsdfVolume volume(*engine, config);
  ProjectiveIntegrator integrator(*engine, volume, ProjectiveIntegratorOptions{2});
  constexpr int64_t kCycles = 8, kFramesPerCycle = 100;
  std::atomic<int64_t> reads{0}, fallbacks{0};
  std::atomic<bool> stop{false};
  std::vector<std::string> broken;  // the reader's; read after join
  std::thread reader([&] {
    MapState last;
    while (!stop.load(std::memory_order_acquire)) {
      const MapState s = volume.map_state();
      const int64_t frames_now = volume.frames_integrated();
      const uint64_t generation_now = volume.generation();
      reads.fetch_add(1, std::memory_order_acq_rel);
      // map_state()'s documented fallback (tsdf_volume.h): every one of kMapStateTries reads met
      // the writer mid-update (descheduled there), so it returns the last read with the
      // generation made odd — one above the even generation() that follows, which a reset in
      // progress (odd before the snapshot, never lower after it) cannot give. It claims nothing:
      // no field of it is checked, and it is not the last snapshot.
      if (s.changing() && generation_now + 1 == s.generation) {
        fallbacks.fetch_add(1, std::memory_order_relaxed);
        continue;
      }
      std::string why;
      // The generation counts 2 per reset(), odd while one runs; cycle c runs after c + 1 resets.
      const int64_t cycle = int64_t((s.generation + 1) / 2) - 1 - (s.changing() ? 1 : 0);
      if (s.frames == 0 && (s.newest.id != -1 || s.newest.stamp_ns != -1)) why = "a stamp without frames";
      if (s.frames > 0) {
        if (s.newest.id != cycle * 1000 + s.frames - 1) why = "id does not match frames and generation";
        if (s.newest.stamp_ns != s.newest.id * 1000 + 7) why = "stamp does not match id";
      }
      if (s.generation < last.generation || (s.generation == last.generation && s.frames < last.frames)) {
        why = "went back";
      }
      if (generation_now < s.generation) why = "generation() older than the snapshot";
      if (generation_now == s.generation && !s.changing() && frames_now < s.frames) {
        why = "frames_integrated() older than the snapshot";
      }
      if (!why.empty() && broken.size() < 8) {
        broken.push_back(why + ": frames " + std::to_string(s.frames) + " id " + std::to_string(s.newest.id) +
                         " stamp " + std::to_string(s.newest.stamp_ns) + " generation " + std::to_string(s.generation));
      }
      last = s;
    }
  });
  wait_past(reads, 0);
  for (int64_t c = 0; c < kCycles; ++c) {
    volume.reset();
    for (int64_t f = 0; f < kFramesPerCycle; ++f) {
      const int64_t id = c * 1000 + f;
      integrator.submit(volume, frames.frame(f), frames.K, frames.T_W_C, {}, FrameStamp{id, id * 1000 + 7});
      (void)integrator.poll();
    }
    integrator.wait_idle();
  }
  wait_past(reads, reads.load() + 1);
  stop.store(true, std::memory_order_release);
  reader.join();
  std::printf("[map state] %lld snapshots, %lld of them the no-stable-copy fallback\n", (long long)reads.load(),
              (long long)fallbacks.load());
  for (const auto& b : broken) ADD_FAILURE() << b;
  expect_state(volume.map_state(), kFramesPerCycle, (kCycles - 1) * 1000 + kFramesPerCycle - 1,
               ((kCycles - 1) * 1000 + kFramesPerCycle - 1) * 1000 + 7, 2 * kCycles, "at the end");
}

// ---------------------------------------------------------------------------------------------
// Rule (engine.h): one Engine may be shared by threads, each with its own volume, integrator and
// query, created on that thread. Each thread's volume and device query equal the ones computed on
// one thread, bit for bit.
TEST_F(ThreadingTest, TwoThreadsShareOneEngineEachWithItsOwnVolume) {
  const Intrinsics K = small_camera();
  const auto views = three_views();
  const auto scenes = analytic_scenes();
  const std::vector<Eigen::Vector3d> points = control_points();
  struct Job {
    VolumeConfig config;
    std::vector<DepthImage> depth;
    VolumeData expected, got;
    std::vector<ForceResult> expected_forces, got_forces;
    std::string error;
  };
  std::array<Job, 2> jobs;
  for (size_t t = 0; t < jobs.size(); ++t) {
    jobs[t].config = small_volume(t == 0 ? MergeScheme::kAverage : MergeScheme::kExp);
    if (t == 1) jobs[t].config.storage = VoxelStorage::kCompact16;
    for (int f = 0; f < 6; ++f) {
      jobs[t].depth.push_back(render_depth(scenes[t == 0 ? 0 : 2].scene, K, views[size_t(f) % 3], 0.1, 3.0));
    }
    TsdfVolume volume(*engine, jobs[t].config);
    ProjectiveIntegrator integrator(*engine, volume);
    for (int f = 0; f < 6; ++f) integrator.integrate(volume, jobs[t].depth[size_t(f)], K, views[size_t(f) % 3]);
    jobs[t].expected = volume.read_all();
    ForceQuery query(*engine, volume, ForceQueryOptions{ForceBackend::kDevice});
    jobs[t].expected_forces = query.compute(points, small_params());
  }
  std::array<std::thread, 2> threads;
  for (size_t t = 0; t < jobs.size(); ++t) {
    threads[t] = std::thread([&, t] {
      try {
        Job& job = jobs[t];
        TsdfVolume volume(*engine, job.config);
        ProjectiveIntegrator integrator(*engine, volume, ProjectiveIntegratorOptions{2});
        ForceQuery query(*engine, volume, ForceQueryOptions{ForceBackend::kDevice});
        for (int round = 0; round < 2; ++round) {
          if (round == 1) volume.reset();
          for (int f = 0; f < 6; ++f) {
            integrator.submit(volume, job.depth[size_t(f)], K, views[size_t(f) % 3]);
            (void)integrator.poll();
          }
          integrator.wait_idle();
        }
        job.got = volume.read_all();
        job.got_forces = query.compute(points, small_params());
      } catch (const std::exception& e) {
        jobs[t].error = e.what();
      }
    });
  }
  for (auto& th : threads) th.join();
  for (size_t t = 0; t < jobs.size(); ++t) {
    EXPECT_EQ(jobs[t].error, "") << "thread " << t;
    EXPECT_TRUE(same_bits(jobs[t].got, jobs[t].expected)) << "thread " << t;
    EXPECT_TRUE(same_bits(jobs[t].got_forces, jobs[t].expected_forces)) << "thread " << t;
  }
}

// ---------------------------------------------------------------------------------------------
// Rule (projective_integrator.h, force_query.h): the owner thread calls submit() and poll()
// while other threads query. On the owner's side: never more frames in flight than slots, the
// frame count never goes back, and the volume ends as integrate() leaves it. On the queries' side:
// consistent (nothing reset or wrote), the frames seen never go back; a device query on a device
// with one queue sees whole frames — its result is, bit for bit, the result after some frame
// count between the frames complete before it and the frames submitted after it — and after
// wait_idle() every query equals the one on the reference volume.
TEST_F(ThreadingTest, SubmitAndPollOnOneThreadWhileOthersQuery) {
  const PlanarFrames frames;
  const VolumeConfig config = small_volume(MergeScheme::kAverage);
  const std::vector<Eigen::Vector3d> points = control_points();
  const std::vector<Eigen::Vector3d> device_points(points.begin(), points.begin() + 4);
  const ForceParams params = small_params();
  const bool cpu_device = engine->device().type == DeviceType::kCpu;
  const bool whole_frames = !engine->separate_query_queue();
  constexpr int64_t kFrames = 24;

  std::vector<std::vector<ForceResult>> device_after;  // device results after 0 … kFrames frames
  std::vector<ForceResult> host_final;
  VolumeData expected;
  {
    TsdfVolume reference(*engine, config);
    ProjectiveIntegrator integrator(*engine, reference);
    ForceQuery device(*engine, reference, ForceQueryOptions{ForceBackend::kDevice});
    for (int64_t f = 0; f <= kFrames; ++f) {
      if (f > 0) integrator.integrate(reference, frames.frame(f - 1), frames.K, frames.T_W_C);
      device_after.push_back(device.compute(device_points, params));
    }
    expected = reference.read_all();
    if (cpu_device)
      host_final = ForceQuery(*engine, reference, ForceQueryOptions{ForceBackend::kHost}).compute(points, params);
  }

  TsdfVolume volume(*engine, config);
  ProjectiveIntegrator integrator(*engine, volume, ProjectiveIntegratorOptions{2});
  std::atomic<int64_t> submitted{0}, host_queries{0}, device_queries{0};
  std::atomic<bool> stop{false};
  struct Log {
    int64_t inconsistent = 0, went_back = 0, not_a_whole_frame = 0;
    std::vector<ForceResult> last;
  };
  Log host_log, device_log;
  const auto query_loop = [&](ForceQuery& query, const std::vector<Eigen::Vector3d>& pts, Log& log,
                              std::atomic<int64_t>& count, bool check_whole_frames) {
    std::vector<ForceResult> out(pts.size());
    int64_t last_frames = 0;
    while (!stop.load(std::memory_order_acquire)) {
      const QueriedMap seen = query.compute(pts, params, out);
      const int64_t hi = submitted.load(std::memory_order_acquire);
      log.inconsistent += !seen.consistent;
      log.went_back += seen.state.frames < last_frames;
      last_frames = seen.state.frames;
      if (check_whole_frames) {
        bool found = false;
        for (int64_t k = seen.state.frames; k <= hi && !found; ++k) found = same_bits(out, device_after[size_t(k)]);
        log.not_a_whole_frame += !found;
      }
      count.fetch_add(1, std::memory_order_acq_rel);
    }
    log.last = query.compute(pts, params);
  };
  std::unique_ptr<ForceQuery> host_query;
  if (cpu_device) host_query = std::make_unique<ForceQuery>(*engine, volume, ForceQueryOptions{ForceBackend::kHost});
  ForceQuery device_query(*engine, volume, ForceQueryOptions{ForceBackend::kDevice});
  std::thread host_thread;
  if (host_query) host_thread = std::thread([&] { query_loop(*host_query, points, host_log, host_queries, false); });
  std::thread device_thread([&] { query_loop(device_query, device_points, device_log, device_queries, whole_frames); });
  if (host_query) wait_past(host_queries, 0);
  wait_past(device_queries, 0);

  int64_t went_back = 0, over_ring = 0, last_frames = 0;
  for (int64_t f = 0; f < kFrames; ++f) {
    submitted.store(f + 1, std::memory_order_release);
    integrator.submit(volume, frames.frame(f), frames.K, frames.T_W_C, {}, FrameStamp{f, f});
    over_ring += integrator.frames_in_flight() > int(integrator.ring_size());
    (void)integrator.poll();
    went_back += volume.frames_integrated() < last_frames;
    last_frames = volume.frames_integrated();
  }
  integrator.wait_idle();
  if (host_query) wait_past(host_queries, host_queries.load() + 1);
  wait_past(device_queries, device_queries.load() + 1);
  stop.store(true, std::memory_order_release);
  if (host_thread.joinable()) host_thread.join();
  device_thread.join();

  std::printf("[submit+poll] %lld host queries, %lld device queries during %lld frames\n",
              (long long)host_queries.load(), (long long)device_queries.load(), (long long)kFrames);
  EXPECT_EQ(over_ring, 0);
  EXPECT_EQ(went_back, 0);
  EXPECT_EQ(volume.frames_integrated(), kFrames);
  EXPECT_TRUE(same_bits(volume.read_all(), expected));
  for (const Log* log : {&host_log, &device_log}) {
    const char* which = log == &host_log ? "host" : "device";
    EXPECT_EQ(log->inconsistent, 0) << which;
    EXPECT_EQ(log->went_back, 0) << which;
  }
  EXPECT_EQ(device_log.not_a_whole_frame, 0) << "a device query on the one queue sees whole frames";
  EXPECT_TRUE(same_bits(device_log.last, device_after.back()));
  if (host_query) {
    EXPECT_TRUE(same_bits(host_log.last, host_final));
  }
}

// ---------------------------------------------------------------------------------------------
// Rule (tsdf_volume.h, force_query.h): reset() and write() may run on the owner thread while
// other threads query; nothing crashes, and every query flagged consistent read one whole state
// of the volume: its result equals, bit for bit, the result on that state alone (empty, field A
// or field B). Queries that overlapped a change are flagged not consistent and not checked.
TEST_F(ThreadingTest, ResetAndWriteWhileQueriesRunAreFlaggedNotConsistent) {
  const VolumeConfig config = small_volume(MergeScheme::kAverage);
  const std::vector<Eigen::Vector3d> points = control_points();
  const std::vector<Eigen::Vector3d> device_points(points.begin(), points.begin() + 4);
  const ForceParams params = small_params();
  const bool cpu_device = engine->device().type == DeviceType::kCpu;
  // Two exact truncated plane fields, at z = 0 and z = 3 cm.
  const auto field = [&](double height_m) {
    VolumeData d = VolumeData::box({0, 0, 0}, config.dims);
    for (int64_t i = 0; i < config.dims[0]; ++i) {
      for (int64_t j = 0; j < config.dims[1]; ++j) {
        for (int64_t k = 0; k < config.dims[2]; ++k) {
          const auto v = size_t(config.linear_index(i, j, k));
          const double sdf = config.voxel_center_m(i, j, k).z() - height_m;
          d.tsdf_m[v] = float(std::clamp(sdf, -config.truncation_distance_m, config.truncation_distance_m));
          d.weight[v] = 2.0f;
        }
      }
    }
    return d;
  };
  const std::array<VolumeData, 2> fields{field(0.0), field(0.03)};
  TsdfVolume volume(*engine, config);
  std::unique_ptr<ForceQuery> host_query;
  if (cpu_device) host_query = std::make_unique<ForceQuery>(*engine, volume, ForceQueryOptions{ForceBackend::kHost});
  ForceQuery device_query(*engine, volume, ForceQueryOptions{ForceBackend::kDevice});
  // The answers on each whole state: empty, A, B.
  std::array<std::vector<ForceResult>, 3> host_answers, device_answers;
  for (size_t s = 0; s < 3; ++s) {
    if (s == 0) {
      volume.reset();
    } else {
      volume.write(fields[s - 1]);
    }
    if (host_query) host_answers[s] = host_query->compute(points, params);
    device_answers[s] = device_query.compute(device_points, params);
  }
  ASSERT_FALSE(same_bits(host_answers[1], host_answers[2]));

  std::atomic<int64_t> host_queries{0}, device_queries{0};
  std::atomic<bool> stop{false};
  struct Log {
    int64_t consistent = 0, inconsistent = 0, wrong = 0, frames_seen = 0;
  };
  Log host_log, device_log;
  const auto query_loop = [&](ForceQuery& query, const std::vector<Eigen::Vector3d>& pts,
                              const std::array<std::vector<ForceResult>, 3>& answers, Log& log,
                              std::atomic<int64_t>& count) {
    std::vector<ForceResult> out(pts.size());
    while (!stop.load(std::memory_order_acquire)) {
      const QueriedMap seen = query.compute(pts, params, out);
      log.frames_seen += seen.state.frames;
      if (seen.consistent) {
        ++log.consistent;
        log.wrong += !(same_bits(out, answers[0]) || same_bits(out, answers[1]) || same_bits(out, answers[2]));
      } else {
        ++log.inconsistent;
      }
      count.fetch_add(1, std::memory_order_acq_rel);
    }
  };
  std::thread host_thread;
  if (host_query) {
    host_thread = std::thread([&] { query_loop(*host_query, points, host_answers, host_log, host_queries); });
  }
  std::thread device_thread(
      [&] { query_loop(device_query, device_points, device_answers, device_log, device_queries); });
  if (host_query) wait_past(host_queries, 0);
  wait_past(device_queries, 0);
  for (int round = 0; round < 8; ++round) {
    volume.write(fields[size_t(round) % 2]);
    volume.reset();
  }
  volume.write(fields[1]);
  if (host_query) wait_past(host_queries, host_queries.load() + 1);
  wait_past(device_queries, device_queries.load() + 1);
  stop.store(true, std::memory_order_release);
  if (host_thread.joinable()) host_thread.join();
  device_thread.join();

  std::printf("[reset/write] host %lld consistent, %lld not; device %lld consistent, %lld not\n",
              (long long)host_log.consistent, (long long)host_log.inconsistent, (long long)device_log.consistent,
              (long long)device_log.inconsistent);
  EXPECT_EQ(host_log.wrong, 0) << "a host query flagged consistent saw a mixture of states";
  EXPECT_EQ(device_log.wrong, 0) << "a device query flagged consistent saw a mixture of states";
  EXPECT_EQ(host_log.frames_seen + device_log.frames_seen, 0) << "no frame was integrated";
  EXPECT_EQ(volume.generation(), 2u * (3 + 17));
  if (host_query) {
    EXPECT_TRUE(same_bits(host_query->compute(points, params), host_answers[2]));
  }
}

// ---------------------------------------------------------------------------------------------
// Rule (cpu_tsdf_volume.h, cpu_projective_integrator.h, cpu_force_query.h, cpu_block_culler.h,
// force.h): the CPU twins and the optimised evaluator keep no hidden shared state. Separate
// volumes integrate on separate threads, each with its own CpuProjectiveIntegrator (which keeps
// forgetting's per-camera previous frame); one CpuForceQuery, one CpuBlockCuller and one set of
// slabs serve concurrent const calls (each thread its own ForceWorkspace); every result equals
// the one-thread result bit for bit.
TEST(ThreadingCpu, CpuTwinsOnSeparateThreadsAndConstCallsOnSharedObjects) {
  const Intrinsics K = small_camera();
  const auto views = three_views();
  const auto scene = analytic_scenes()[1].scene;
  const VolumeConfig config = small_volume(MergeScheme::kExp);
  std::vector<DepthImage> depth;
  for (const auto& T_W_C : views) depth.push_back(render_depth(scene, K, T_W_C, 0.1, 3.0));
  const std::vector<Eigen::Vector3d> points = control_points();
  const ForceParams params = small_params();

  // One thread.
  CpuTsdfVolume reference(config);
  CpuProjectiveIntegrator integrator;
  for (size_t f = 0; f < views.size(); ++f) integrator.integrate(reference, depth[f], K, views[f]);
  const VolumeData data = reference.read_all();
  const CpuForceQuery oracle(config, data);
  const std::vector<ForceResult> expected_forces = oracle.compute(points, params);
  const CpuBlockCuller culler(config);
  std::vector<BlockClass> expected_classes;
  for (const BlockVerdict& v : culler.classify(depth[0], K, views[0])) expected_classes.push_back(v.block_class);
  // The volume as float32 slabs of 16 planes (compute_forces_from_slabs's layout).
  const int64_t planes_per_slab = 16, plane_voxels = config.dims[1] * config.dims[2];
  std::vector<std::vector<float>> slab_words;
  std::vector<const void*> slabs;
  for (int64_t first = 0; first < config.dims[0]; first += planes_per_slab) {
    std::vector<float>& w = slab_words.emplace_back();
    for (int64_t v = first * plane_voxels; v < std::min(config.dims[0], first + planes_per_slab) * plane_voxels; ++v) {
      w.push_back(data.weight[size_t(v)] > 0 ? data.tsdf_m[size_t(v)] : 0.0f);
      w.push_back(data.weight[size_t(v)]);
    }
  }
  for (const auto& w : slab_words) slabs.push_back(w.data());
  std::vector<ForceResult> expected_host(points.size());
  ForceWorkspace workspace;
  compute_forces_from_slabs(config, slabs, planes_per_slab, points, params, expected_host, workspace);

  struct Got {
    VolumeData volume;
    std::vector<ForceResult> oracle, host;
    std::vector<BlockClass> classes;
  };
  std::array<Got, 2> got;
  std::array<std::thread, 2> threads;
  for (size_t t = 0; t < threads.size(); ++t) {
    threads[t] = std::thread([&, t] {
      CpuTsdfVolume mine(config);  // its own volume and integrator
      CpuProjectiveIntegrator my_integrator;
      for (size_t f = 0; f < views.size(); ++f) my_integrator.integrate(mine, depth[f], K, views[f]);
      got[t].volume = mine.read_all();
      got[t].oracle = oracle.compute(points, params);  // shared, const
      for (const BlockVerdict& v : culler.classify(depth[0], K, views[0])) got[t].classes.push_back(v.block_class);
      ForceWorkspace my_workspace;  // one workspace per thread
      got[t].host.resize(points.size());
      compute_forces_from_slabs(config, slabs, planes_per_slab, points, params, got[t].host, my_workspace);
    });
  }
  for (auto& th : threads) th.join();
  for (size_t t = 0; t < got.size(); ++t) {
    EXPECT_TRUE(same_bits(got[t].volume, data)) << "thread " << t;
    EXPECT_TRUE(same_bits(got[t].oracle, expected_forces)) << "thread " << t;
    EXPECT_TRUE(same_bits(got[t].host, expected_host)) << "thread " << t;
    EXPECT_EQ(got[t].classes, expected_classes) << "thread " << t;
  }
}

}  // namespace
}  // namespace forcefield
