// bench_fusion: the fusion-throughput benchmark suite (issue 5, first half). One executable, its
// own small harness (no Google Benchmark). It measures, on the same frames and the same volume
// geometry in one run: our GPU integration (ProjectiveIntegrator on the chosen Vulkan device), our CPU
// reference (CpuProjectiveIntegrator, single-threaded double precision) and, where they were found at
// configure time, OpenCV 4.6's KinectFusion TSDF volume and Open3D 0.16's UniformTSDFVolume and
// ScalableTSDFVolume; and the machine's limits (a STREAM-like host memcpy, a Vulkan
// vkCmdCopyBuffer on the device). It writes bench.json (every figure) and bench.md (the tables).
//
//   bench_fusion [--out DIR] [--quick] [--sizes 128,256,512] [--frames N] [--cpu-frames N]
//                [--device SUBSTRING] [--peers LIST] [--repeats R] [--validate] [--render-from bench.json]
//
// It never asserts a timing. It exits 1 when a volume fails its verification (that engine is then
// not timed), when a built peer raises an error, when a Vulkan validation message was recorded, or
// on an error; 2 on bad usage.
//
// The files of benchmarks/fusion/, one job each: options (the command line), workload (the
// frozen scene, orbit and frames), machine (facts and the copy limits), verification (every
// check), timing (the timed loop and the figures), ours_cpu_reference / ours_gpu (our engines in
// one case), peer.h + peers.cpp (the peer interface and harness) with one adapter per library
// (peer_kinfu, peer_open3d), report (bench.json's run-wide part, bench.md) and this file: the
// run, case by case.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <string>
#include <vector>

#include <unistd.h>

#include "cases.h"
#include "common.h"
#include "forcefield/engine.h"
#include "forcefield/error.h"
#include "interleaved.h"
#include "machine.h"
#include "options.h"
#include "ours.h"
#include "peer.h"
#include "report.h"
#include "workload.h"

namespace bench_fusion {
namespace {

int run(const Options& o) {
  const int threads = worker_threads();
  progress(
      "forcefield bench_fusion: sizes %s, %d frames (%d for CPU engines), out %s%s",
      [&] {
        std::string s;
        for (auto n : o.sizes) {
          if (!s.empty()) s += ',';
          s += std::to_string(n);
        }
        return s;
      }()
          .c_str(),
      o.frames, o.cpu_frames, o.out_dir.string().c_str(), o.quick ? " (quick)" : "");
  std::filesystem::create_directories(o.out_dir);

  json r = describe_run(o, threads);

  // ---- the device ----------------------------------------------------------------------------
  ff::EngineOptions eo;
  eo.device_substring = o.device;
  eo.enable_validation = o.validate;
  ff::Engine engine(eo);
  const ff::DeviceInfo& di = engine.device();
  r["device"] = {{"name", di.name},
                 {"type", ff::to_string(di.type)},
                 {"driver_name", di.driver_name},
                 {"driver_info", di.driver_info},
                 {"api_version", di.api_version},
                 {"timestamps", di.limits.timestamps},
                 {"timestamp_period_ns", di.limits.timestamp_period_ns},
                 {"max_storage_buffer_range_bytes", di.limits.max_storage_buffer_range},
                 {"device_local_heap_bytes", di.limits.device_local_heap_bytes},
                 {"validation", engine.validation_enabled()}};
  progress("device: %s (%s), %s %s", di.name.c_str(), ff::to_string(di.type), di.driver_name.c_str(),
           di.driver_info.c_str());

  // ---- limits --------------------------------------------------------------------------------
  const Limits lim = measure_limits(engine, o.quick, threads, r["limits"]);

  // ---- the workload --------------------------------------------------------------------------
  const Workload w = [&] {
    Workload made = make_workload(o.frames, o.workload);
    made.params.forget_rate = o.forget_rate;
    return made;
  }();
  r["workload"]["name"] = w.name;
  r["workload"]["forget_rate"] = w.params.forget_rate;
  if (w.params.forget_rate > 0) {
    progress(
        "forgetting on for ours and the CPU reference: rate %.3f, threshold %.2f mu, came %s (the peers do not forget)",
        w.params.forget_rate, w.params.forget_threshold_mu, ff::to_string(w.params.forget_came));
  }
  r["workload"]["scene"] = w.scene_text;
  r["workload"]["orbit"] = w.orbit_text;
  const int V = std::min(o.frames, kVerifyFrames);
  auto peers = make_peers(o, w, threads);
  r["engines"][kEngineOurs] = "TsdfVolume on " + di.name + " (" + std::string(ff::to_string(di.type)) + ")";
  r["engines"][kEngineCpu] =
      "built: CpuTsdfVolume, double precision, single-threaded (a reference, not a tuned engine)";
  for (const auto& p : peers) {
    r["engines"][p.name] = p.peer ? "built: " + p.peer->description() : p.status;
    progress("peer %s: %s", p.name.c_str(), r["engines"][p.name].get<std::string>().c_str());
  }

  bool all_verified = true, peer_errors = false;
  r["cases"] = json::array();
  for (const CaseSpec& cs : make_cases(o)) {
    const ff::VolumeConfig config = cs.config();
    const std::string tag = cs.tag();
    json c;
    cs.describe(c);
    c["voxels"] = config.voxel_count();
    c["voxel_size_m"] = config.voxel_size_m;
    json& engines = c["engines"];

    const CaseRun run{cs, config, tag, V, o.frames, o.cpu_frames, w, lim};

    // 1. CPU reference: verification on V frames (vs the analytic scene), touched fraction.
    CpuReference ref = verify_cpu_reference(run, engines[kEngineCpu]);
    all_verified = all_verified && ref.verified;

    // 2. Ours on the GPU: verification (vs the CPU reference volume), then timing.
    all_verified = run_ours_gpu(engine, run, ref.volume, engines[kEngineOurs]) && all_verified;

    // 3. CPU reference timing (ref, its verification volume, stays for the peers' voxel check).
    time_cpu_reference(run, ref, engines[kEngineCpu]);

    // 4. Peers (the running average only).
    for (auto& slot : peers) {
      if (!slot.peer) continue;
      if (!cs.peers_run()) {
        engines[slot.name]["status"] = "skipped: only the running average is available (see the average case)";
        continue;
      }
      const PeerOutcome po = run_peer_case(*slot.peer, slot.name, run, ref.volume, ref.touched, engines[slot.name]);
      all_verified = all_verified && (po.verified || po.error);
      peer_errors = peer_errors || po.error;
    }
    ref.volume = ff::VolumeData{};
    for (const auto& slot : peers) {
      if (!slot.peer) engines[slot.name]["status"] = slot.status;
    }
    r["cases"].push_back(c);
  }

  // 5. The interleaved repeats: the same minutes for every engine of a size (interleaved.h).
  r["interleaved"] = json::array();
  if (o.repeats > 0) {
    for (const int64_t n : o.sizes) {
      try {
        r["interleaved"].push_back(run_interleaved(engine, o, w, n, r["cases"], peers));
      } catch (const std::exception& e) {
        progress("%lld^3 interleaved repeats: error: %s", static_cast<long long>(n), e.what());
        r["interleaved"].push_back({{"size", n}, {"error", e.what()}});
        peer_errors = true;
      }
    }
  }

  r["machine"]["load_average_at_end"] = load_average();
  r["verification_passed"] = all_verified;
  r["peer_errors"] = peer_errors;
  r["validation_messages"] = engine.validation_messages();
  const bool validation_clean = engine.validation_message_count() == 0;

  write_report(r, o.out_dir);
  if (!all_verified) progress("FAILED: a volume did not pass its verification (see bench.md)");
  if (peer_errors) progress("FAILED: a built peer raised an error (see bench.json)");
  if (!validation_clean) {
    for (const auto& m : engine.validation_messages()) std::fprintf(stderr, "validation: %s\n", m.c_str());
    progress("FAILED: %zu Vulkan validation messages", engine.validation_message_count());
  }
  return all_verified && validation_clean && !peer_errors ? 0 : 1;
}

}  // namespace
}  // namespace bench_fusion

namespace {

// Open3D's OpenMP runtime (libgomp) spins its worker threads for a while after each parallel
// region before they sleep (the default wait policy: GOMP_SPINCOUNT 300 000). In the interleaved
// repeats the engine timed right after Open3D then shared the two cores with those spinning
// threads: in rotating order that is always our average case, which measured 1.2-1.3x slower than
// minimum and exp in the same run (16.2 vs 12.4-13.0 ms at 256³; with OMP_WAIT_POLICY=PASSIVE
// 11.7 vs 11.6-12.1, Open3D itself no slower: docs/bench.md). libgomp reads the policy when it is
// loaded, before main(), so the benchmark sets it and runs itself again, once; a policy the user
// set is kept. Sleeping between frames instead would also let kinfu's TBB pool go cold (kinfu
// measured 28-31 ms against 27 with it).
void passive_openmp_or_reexec(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY") != nullptr) return;
  setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
  setenv("FORCEFIELD_BENCH_OMP_WAIT_POLICY_SET", "1", 1);
  execv("/proc/self/exe", argv);
  // No /proc: go on with the default policy, which bench.json then records (report.cpp).
  unsetenv("OMP_WAIT_POLICY");
  unsetenv("FORCEFIELD_BENCH_OMP_WAIT_POLICY_SET");
  std::fprintf(stderr,
               "bench_fusion: note: could not re-run with OMP_WAIT_POLICY=PASSIVE; peers' spinning threads may "
               "slow the engine timed after them\n");
}

}  // namespace

int main(int argc, char** argv) {
  passive_openmp_or_reexec(argv);
  bench_fusion::Options o;
  try {
    if (!bench_fusion::parse_options(argc, argv, o)) return 0;
  } catch (const forcefield::Error& e) {
    std::fprintf(stderr, "bench_fusion: %s\n", e.what());
    bench_fusion::usage(stderr);
    return 2;
  }
  try {
    if (!o.render_from.empty()) return bench_fusion::render_only(o);
    return bench_fusion::run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_fusion: error: %s\n", e.what());
    return 1;
  }
}
