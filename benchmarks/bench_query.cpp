// Force-query latency: host call → results on the host, for 1, 16 and 64 control points,
// n ∈ {7, 15}, s ∈ {1, 2}, paced at 1 kHz like a control loop, once on an idle engine and once
// while frames are integrated continuously at camera rate into the same volume (by integrate(),
// or with --fusion submit by ProjectiveIntegrator::submit() + poll(), the asynchronous path).
// Writes query.json and query.md to --out. Measures; asserts nothing about time.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "forcefield/error.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"

namespace ff = forcefield;
using Clock = std::chrono::steady_clock;

namespace {

// Workload. FROZEN: do not modify, or results stop being comparable.
constexpr int kResolution = 256;  // voxels per axis over kVolumeEdge_m
constexpr double kVolumeEdge_m = 1.2;
constexpr double kTruncation_m = 0.15;
constexpr int kFrames = 12;              // fused before the queries; cycled while integrating
constexpr double kCameraRate_hz = 30.0;  // integration rate of the "integrating" mode
constexpr double kLoopRate_hz = 1000.0;  // query pacing
constexpr uint64_t kPointSeed = 11;
constexpr int kDeviceQueriesOnCpu = 500;  // device-pass queries per case on a CPU device

struct Stats {
  double median_us = 0, p99_us = 0, p999_us = 0, max_us = 0;
  int over_1ms = 0, queries = 0;
  double mean_gpu_us = -1;
};

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(std::ceil(q * double(v.size())) - 1));
  return v[i];
}

Stats run_queries(ff::ForceQuery& query, const std::vector<Eigen::Vector3d>& points, const ff::ForceParams& params,
                  int count) {
  std::vector<double> us;
  us.reserve(size_t(count));
  double gpu_sum = 0;
  int gpu_n = 0;
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / kLoopRate_hz));
  auto next = Clock::now();
  for (int q = 0; q < count; ++q) {
    std::this_thread::sleep_until(next);
    const auto t0 = Clock::now();
    const auto results = query.compute(points, params);
    const auto t1 = Clock::now();
    us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    if (query.last_gpu_ms() >= 0) gpu_sum += 1e3 * query.last_gpu_ms(), ++gpu_n;
    next += period;
    if (next < t1) next = t1;  // a late query does not make the next ones burst
    if (results.size() != points.size()) throw ff::Error(ff::ErrorCode::kInvalidArgument, "result count");
  }
  Stats s;
  s.queries = count;
  s.median_us = percentile(us, 0.5);
  s.p99_us = percentile(us, 0.99);
  s.p999_us = percentile(us, 0.999);
  s.max_us = *std::max_element(us.begin(), us.end());
  s.over_1ms = int(std::count_if(us.begin(), us.end(), [](double v) { return v > 1000.0; }));
  if (gpu_n) s.mean_gpu_us = gpu_sum / gpu_n;
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  std::filesystem::path out_dir = "out/bench";
  int queries = 10000;
  bool quick = false;
  std::string device;
  std::string paths = "both";                             // which force paths to measure: host, device or both
  std::string modes = "both";                             // idle, integrating or both
  std::string fusion_call = "integrate";                  // how the integrating mode fuses: integrate|submit
  int only_points = 0, only_n = 0, only_s = 0;            // --only P,N,S: one case (0 = all)
  ff::VoxelStorage storage = ff::VoxelStorage::kFloat32;  // the frozen workload's; --storage to compare
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--out" && i + 1 < argc)
      out_dir = argv[++i];
    else if (a == "--queries" && i + 1 < argc)
      queries = std::stoi(argv[++i]);
    else if (a == "--device" && i + 1 < argc)
      device = argv[++i];
    else if (a == "--path" && i + 1 < argc)
      paths = argv[++i];
    else if (a == "--mode" && i + 1 < argc)
      modes = argv[++i];
    else if (a == "--fusion" && i + 1 < argc)
      fusion_call = argv[++i];
    else if (a == "--storage" && i + 1 < argc) {
      try {
        storage = ff::parse_voxel_storage(argv[++i]);
      } catch (const ff::Error& e) {
        std::fprintf(stderr, "bench_query: %s\n", e.what());
        return 2;
      }
    } else if (a == "--only" && i + 1 < argc) {
      if (std::sscanf(argv[++i], "%d,%d,%d", &only_points, &only_n, &only_s) != 3) {
        std::fprintf(stderr, "bench_query: --only takes POINTS,N,S\n");
        return 2;
      }
    } else if (a == "--quick")
      quick = true;
    else {
      std::fprintf(stderr,
                   "usage: bench_query [--out DIR] [--queries N] [--quick] [--device SUBSTRING]\n"
                   "                   [--path host|device|both] [--mode idle|integrating|both] [--only POINTS,N,S]\n"
                   "                   [--storage float32|compact16] [--fusion integrate|submit]\n"
                   "  --path  which force path to measure (default both; host exists on CPU devices only)\n"
                   "  --mode  idle engine, integration at camera rate, or both (default)\n"
                   "  --only  one case, e.g. 16,15,2 (points, n, s); default every case\n"
                   "  --storage  voxel storage of the volume (default float32, the committed workload)\n"
                   "  --fusion  how the integrating mode fuses frames: integrate() (default, blocking) or\n"
                   "            submit() + poll() (asynchronous, ring of 2)\n");
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }
  if ((paths != "host" && paths != "device" && paths != "both") ||
      (modes != "idle" && modes != "integrating" && modes != "both") ||
      (fusion_call != "integrate" && fusion_call != "submit")) {
    std::fprintf(stderr,
                 "bench_query: --path takes host|device|both, --mode idle|integrating|both, "
                 "--fusion integrate|submit\n");
    return 2;
  }
  if (quick) queries = std::min(queries, 50);
  try {
    ff::EngineOptions options;
    options.device_substring = device;
    ff::Engine engine(options);
    // The scene: table top z = 0 and a 5 cm × 10 cm cylinder, seen along an arc.
    ff::Plane table;
    ff::Cylinder cylinder;
    cylinder.radius_m = 0.025;
    cylinder.height_m = 0.10;
    const ff::Scene scene({ff::Solid(table), ff::Solid(cylinder)});
    const ff::Intrinsics K = ff::pinhole(615.0, 615.0, 319.5, 239.5, 640, 480);
    const auto poses = ff::orbit_trajectory({0, 0, 0.05}, 0.45, 0.30, -165, -15, kFrames);
    std::vector<ff::DepthImage> frames;
    for (size_t f = 0; f < poses.size(); ++f) {
      frames.push_back(ff::apply_d435_noise(ff::render_depth(scene, K, poses[f], 0.1, 3.0), K.fx, {}, f));
    }
    const int resolution = quick ? 64 : kResolution;
    ff::VolumeConfig config = ff::VolumeConfig::cube(resolution, kVolumeEdge_m, kTruncation_m, {-0.6, -0.6, -0.3});
    config.merge = ff::MergeScheme::kExp;
    config.storage = storage;
    ff::TsdfVolume volume(engine, config);
    ff::ProjectiveIntegrator fusion(engine, volume);
    for (size_t f = 0; f < poses.size(); ++f) fusion.integrate(volume, frames[f], K, poses[f]);
    // Both paths where both exist: the device pass (force.comp) and, on CPU devices, the host
    // path over the volume's memory. On a CPU device the device pass is slow (it is lavapipe
    // emulating a GPU), so it runs kDeviceQueriesOnCpu queries per case to keep the suite short.
    std::vector<std::unique_ptr<ff::ForceQuery>> backends;
    if (paths != "host") {
      backends.push_back(
          std::make_unique<ff::ForceQuery>(engine, volume, ff::ForceQueryOptions{ff::ForceBackend::kDevice}));
    }
    if (paths != "device") {
      auto automatic = std::make_unique<ff::ForceQuery>(engine, volume);
      if (automatic->backend() == ff::ForceBackend::kHost) backends.push_back(std::move(automatic));
    }
    const bool cpu_device = engine.device().type == ff::DeviceType::kCpu;

    // Control points 2–8 cm from the cylinder, around its upper half (like a gripper's).
    std::mt19937_64 rng(kPointSeed);
    std::uniform_real_distribution<double> angle(0, 2 * M_PI), radius(0.045, 0.105), height(0.05, 0.14);
    std::vector<Eigen::Vector3d> all_points;
    for (int i = 0; i < 64; ++i) {
      const double a = angle(rng), r = radius(rng);
      all_points.emplace_back(r * std::cos(a), r * std::sin(a), height(rng));
    }

    nlohmann::json report;
    report["device"] = engine.device().name;
    report["driver"] = engine.device().driver_info;
    report["volume"] = {{"resolution", resolution},
                        {"edge_m", kVolumeEdge_m},
                        {"truncation_m", kTruncation_m},
                        {"storage", ff::to_string(storage)}};
    report["queries_per_case"] = queries;
    report["loop_rate_hz"] = kLoopRate_hz;
    report["fusion_call"] = fusion_call;
    std::string md =
        "# Force-query latency\n\nDevice: " + engine.device().name + " (" + engine.device().driver_info + "). Volume " +
        std::to_string(resolution) + "³ over 1.2 m, μ = 0.15 m, " + ff::to_string(storage) + " voxels. " +
        std::to_string(queries) +
        " queries per case paced at 1 kHz; latency = host call → results "
        "on the host. Fill: plane fit (default); Ψ tanh; trilinear d.\n\n"
        "| path | mode | points | n | s | queries | median µs | p99 µs | p99.9 µs | max µs | > 1 ms | GPU µs (mean) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const bool integrating : {false, true}) {
      if ((integrating && modes == "idle") || (!integrating && modes == "integrating")) continue;
      std::atomic<bool> stop{false};
      std::atomic<int> integrated{0};
      std::thread integrator;
      if (integrating) {
        integrator = std::thread([&] {
          const auto period =
              std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / kCameraRate_hz));
          auto next = Clock::now();
          for (size_t f = 0; !stop; ++f) {
            std::this_thread::sleep_until(next);
            if (fusion_call == "submit") {
              fusion.submit(volume, frames[f % frames.size()], K, poses[f % poses.size()]);
              (void)fusion.poll();
            } else {
              fusion.integrate(volume, frames[f % frames.size()], K, poses[f % poses.size()]);
            }
            ++integrated;
            next += period;
            if (next < Clock::now()) next = Clock::now();
          }
          fusion.wait_idle();
        });
      }
      const auto t0 = Clock::now();
      for (auto& query_ptr : backends) {
        ff::ForceQuery& query = *query_ptr;
        const char* path = ff::to_string(query.backend());
        const int case_queries = query.backend() == ff::ForceBackend::kDevice && cpu_device
                                     ? std::min(queries, kDeviceQueriesOnCpu)
                                     : queries;
        for (const int count : {1, 16, 64}) {
          for (const int n : {7, 15}) {
            for (const int s : {1, 2}) {
              if (only_points && (count != only_points || n != only_n || s != only_s)) continue;
              ff::ForceParams params;
              params.n = n;
              params.step = s;
              params.sigma_samples = ff::default_sigma_samples(n);
              const std::vector<Eigen::Vector3d> points(all_points.begin(), all_points.begin() + count);
              (void)query.compute(points, params);  // warm-up
              const Stats st = run_queries(query, points, params, case_queries);
              const char* mode = integrating ? "integrating" : "idle";
              std::fprintf(stderr,
                           "bench_query: %-6s %-11s %2d points n=%2d s=%d: median %.0f us, p99 %.0f us, p99.9 %.0f us, "
                           "%d over 1 ms\n",
                           path, mode, count, n, s, st.median_us, st.p99_us, st.p999_us, st.over_1ms);
              report["cases"].push_back({{"path", path},
                                         {"mode", mode},
                                         {"points", count},
                                         {"n", n},
                                         {"step", s},
                                         {"median_us", st.median_us},
                                         {"p99_us", st.p99_us},
                                         {"p999_us", st.p999_us},
                                         {"max_us", st.max_us},
                                         {"over_1ms", st.over_1ms},
                                         {"queries", st.queries},
                                         {"mean_gpu_us", st.mean_gpu_us}});
              char row[256];
              std::snprintf(row, sizeof row,
                            "| %s | %s | %d | %d | %d | %d | %.0f | %.0f | %.0f | %.0f | %d | %.0f |\n", path, mode,
                            count, n, s, st.queries, st.median_us, st.p99_us, st.p999_us, st.max_us, st.over_1ms,
                            st.mean_gpu_us);
              md += row;
            }
          }
        }
      }
      stop = true;
      if (integrator.joinable()) integrator.join();
      if (integrating) {
        const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
        report["integration_rate_hz"] = integrated / seconds;
        md += "\nWhile integrating with " + fusion_call + "(): " + std::to_string(integrated.load()) +
              " frames fused in " + std::to_string(seconds) + " s (" + std::to_string(integrated / seconds) +
              " Hz; target 30 Hz).\n";
      }
    }
    std::filesystem::create_directories(out_dir);
    std::ofstream(out_dir / "query.json") << report.dump(2) << '\n';
    std::ofstream(out_dir / "query.md") << md;
    std::fprintf(stderr, "bench_query: wrote %s/query.json and query.md\n", out_dir.string().c_str());
    if (engine.validation_message_count() > 0) {
      std::fprintf(stderr, "bench_query: %zu validation messages\n", engine.validation_message_count());
      return 1;
    }
  } catch (const ff::Error& e) {
    std::fprintf(stderr, "bench_query: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
