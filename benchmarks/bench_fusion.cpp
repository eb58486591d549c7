// bench_fusion: the fusion-throughput benchmark suite (issue 5, first half). One executable, its
// own small harness (no Google Benchmark). It measures, on the same frames and the same volume
// geometry in one run: our GPU integration (ProjectiveIntegrator on the chosen Vulkan device), our CPU
// reference (CpuProjectiveIntegrator, single-threaded double precision) and, where they were found at
// configure time, OpenCV 4.6's KinectFusion TSDF volume and Open3D 0.16's UniformTSDFVolume and
// ScalableTSDFVolume; and the machine's limits (a STREAM-like host memcpy, a Vulkan
// vkCmdCopyBuffer on the device). It writes bench.json (every figure) and bench.md (the tables).
//
//   bench_fusion [--out DIR] [--quick] [--sizes 128,256,512] [--frames N] [--cpu-frames N]
//                [--device SUBSTRING] [--peers LIST] [--validate] [--render-from bench.json]
//
// It never asserts a timing. It exits 1 when a volume fails its verification (that engine is then
// not timed), when a built peer raises an error, when a Vulkan validation message was recorded, or
// on an error; 2 on bad usage.
//
// ---- Workload (FROZEN: see namespace workload) --------------------------------------------------
// A table (plane z = 0, solid below), a cylinder (5 cm diameter, 10 cm tall) standing on it at the
// origin and a box (10 × 6 × 5 cm, turned 30° about z) beside it, seen by a 640×480 pinhole camera
// (f = 615 px, c = (319.5, 239.5)) from an orbit arc around (0, 0, 0.05) m: radius 0.45 m, 0.30 m
// above the centre, frame f at azimuth −165° + 5°·f, looking at the centre. Depth is ray-cast by
// render_depth (valid range 0.1–3.0 m) and given D435 noise (apply_d435_noise, seed 1, frame index
// f). Volumes: N³ voxels over a 1.2 m cube with min corner (−0.6, −0.6, −0.3) m, μ = 0.15 m, no
// weight cap, merge scheme average, minimum or exp (n = 3). Frame f is the same in every run
// whatever --frames says (--frames only says how many of them are used).
//
// ---- Timing -------------------------------------------------------------------------------------
// Per (size, scheme, engine): a fresh volume; one untimed warm-up frame (frame 0) then a reset
// (not for the CPU reference, which has no JIT or lazy state); then frames 0 … N−1, each timed
// on its own. "wall" is host steady_clock around the engine's integrate call, submit to
// completion (for ours: validation, the depth upload into mapped memory, record, submit, fence
// wait). "gpu" is ProjectiveIntegrator::last_integration_gpu_ms() (timestamps around the dispatches).
// Peers: their integrate call alone (Peer::timed_call says what it includes); their inputs
// (kinfu's cv::Mat, Open3D's RGBDImage) are built untimed in Peer::create(), and Open3D's
// RGBDImage construction is timed separately for the record. The peers run in the average case
// of each size only (they have no other merge rule); the tables compare every scheme with it.
// Figures are medians over frames; the JSON keeps every frame.
//
// ---- Touched voxels and the bytes model ---------------------------------------------------------
// Touched = voxels whose stored value a frame changes (a valid observation: in front of the
// camera, inside the image, valid depth, sdf ≥ −μ). Measured for ours on the GPU: read the volume
// back before and after the last verification frame and count voxels whose weight changed (every
// scheme adds a positive weight to each observed voxel, no cap). Measured the same way on the CPU
// reference's own volume, and on Open3D's own voxels (Uniform and Scalable expose them). kinfu
// (no voxel access) uses the CPU reference's fraction of the same frame.
// Effective bytes per frame = touched voxels × (bytes read + written per touched voxel) + one read
// of the depth image (640·480·4 B). Per touched voxel: ours 8 B read + 8 B written (float tsdf,
// weight); CPU reference 16 + 16 (double, double); kinfu 2 + 2 (int8 tsdf, uint8 weight); Open3D
// 8 + 8 (its float tsdf_ and weight_; the TSDFVoxel stride of Uniform is larger and whole cache
// lines move, which the model ignores). Voxels that are visited but not changed cost no volume
// traffic in this model (ours reads no voxel it does not change), and depth reads hit the cache.
// The figure is then divided by each limit measured in the same run:
//   host copy: memcpy of two 256 MiB arrays, best of 5, (read + written bytes)/s, on 1 thread and
//   on all threads (the array split in equal parts); device copy: vkCmdCopyBuffer of a 128 MiB
//   device-local buffer, GPU timestamps, best of 5, (read + written)/s
//   (measure_device_copy_bandwidth_gbps in forcefield/bandwidth.h).
//
// ---- Verification (before timing, once per case and engine) ------------------------------------
// V = min(N, 3) verification frames (frames 0 … V−1) on a fresh volume.
//  * CPU reference vs the analytic scene: over up to 1e6 sampled observed voxels, the sign of the
//    stored distance must match the exact signed distance where 1 voxel ≤ |d| ≤ μ/2 (≥ 90 %; the
//    rest are the projective TSDF's known errors behind occluding edges). The error of voxels
//    within half a voxel of the surface is reported, not judged: the projective distance of the
//    far table, seen at a grazing angle, is off by the depth change across a pixel plus noise.
//  * ours vs the CPU reference on the same V frames, every voxel of the volume at every size (the
//    CPU volume exists anyway for its own check): a voxel agrees when both are unobserved, or both
//    are observed with |Δtsdf| ≤ 1e-4 m and |Δweight| ≤ 1e-4·max(1, w). ≥ 99.8 % of all voxels
//    must agree (the rest: float vs double at pixel boundaries and at sdf = −μ).
//  * peers: the surface points they extract (kinfu fetchPointsNormals, Open3D ExtractPointCloud)
//    must lie on the analytic surface: ≥ 100 points, median |d| ≤ ¼ voxel (half a voxel between
//    where a peer samples a voxel and where it reports it fails it; the per-axis offsets in the
//    JSON say which axis; a self-consistently shifted grid passes it, the voxel check does not).
//  * Open3D's voxels, read onto our grid (Uniform: all; Scalable: its allocated blocks, when its
//    world-anchored grid coincides with ours), vs the CPU reference's on the same V frames (the
//    average case): a voxel agrees when both leave it unobserved, or both observe it with the same
//    weight and |Δtsdf| ≤ 0.2 mm. Pass: ≥ 98 % of the band (reference |tsdf| < μ) agrees, ≥ 99 %
//    of the voxels both observed equally often, ≥ 99 % coverage of the reference's |tsdf| ≤ μ/2
//    voxels, and for Uniform ≥ 99 % of every voxel either observed. Negative controls run while
//    writing this (not part of the suite): Uniform's origin moved by s/2 along x passes the surface
//    check (a self-consistent grid) but fails the band (9.8 % agree at 128³, 13.4 % at 512³); Scalable read one voxel off
//    fails it (8 %); extrinsic = T_W_C instead of T_C_W fails both checks for both.
//    Kinfu exposes no voxels: surface points only.
//
// ---- Conventions mapped for the peers -----------------------------------------------------------
// kConventionsMarkdown (bench.md's last section, and docs/bench.md) is the full list. In short:
//  pose:   ours and kinfu camera → world (T_W_C); Open3D's extrinsic world → camera (T_C_W).
//  depth:  metres, float, invalid = 0 (what our upload also maps NaN/±inf/≤ min/> max to):
//          kinfu a CV_32FC1 Mat with depthFactor 1; Open3D an RGBDImage from
//          CreateFromColorAndDepth(dummy 3×8-bit colour, float depth, depth_scale 1, depth_trunc
//          3.0 m + 1 ulp), NoColor volumes. Built untimed in Peer::create().
//  truncation: μ = 0.15 m everywhere. Ours stores metres clamped to ≤ μ and skips sdf < −μ;
//          Open3D (sdf_trunc = μ) skips sdf ≤ −μ, stores min(1, sdf/μ); kinfu (truncDist = μ,
//          internally max(μ, 2.1 voxels)) skips sdf < −μ, stores min(1, sdf/μ) as int8.
//  voxel centre: ours min_corner + s·(i + ½); Open3D Uniform identical (origin = min corner);
//          Open3D Scalable is anchored at the world origin (s·(g + ½)) and coincides with ours when
//          min_corner/s is integral (N divisible by 4 here); kinfu 4.6's CPU integration samples
//          voxel (i, j, k) at pose·(s·(i, j, k + 1)), so its volume pose is a translation to
//          min_corner + s·(½, ½, −½) and its fetchPointsNormals points are moved by s·(−½, −½, +½).
//  projection: ours and Open3D nearest pixel; kinfu bilinear depth. sdf: ours (d − z)·‖p_C‖/z per
//          voxel; Open3D the pixel's ray-length factor; kinfu (SIMD path) the voxel's.
//  merge:  kinfu and Open3D only have the running average (weight 1 per observation; kinfu caps
//          the uint8 weight at 254, more than the frames used; Open3D does not cap); they run in
//          the "average" case of each size, and every scheme of ours is compared with that run.
//  extent: Uniform and kinfu cover exactly our cube. Scalable is unbounded: its depth has the
//          pixels whose back-projected point lies outside the cube grown by μ set to 0.
//  threads: lavapipe uses LP_NUM_THREADS (default: all cores); kinfu (cv::setNumThreads) and
//          Open3D (OMP_NUM_THREADS set in-process + omp_set_num_threads: its loops take
//          num_threads(EstimateMaxThreads()), the physical core count unless that variable is set)
//          get that count; the CPU reference is single-threaded. kinfu runs with OpenCL off.
//  reset:  Open3D 0.16's UniformTSDFVolume::Reset() clears its voxel vector (a following Integrate
//          writes past it), so its reset is a new volume.
#include <algorithm>
#include <barrier>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <memory>
#include <numeric>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <opencv2/core/version.hpp>
#include <spdlog/version.h>
#include <vulkan/vulkan_core.h>

#include "forcefield/bandwidth.h"
#include "forcefield/cpu_projective_integrator.h"
#include "forcefield/engine.h"
#include "forcefield/error.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "forcefield/volume_config.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"

#ifndef FORCEFIELD_HAVE_KINFU
#define FORCEFIELD_HAVE_KINFU 0
#endif
#ifndef FORCEFIELD_HAVE_OPEN3D
#define FORCEFIELD_HAVE_OPEN3D 0
#endif
#ifndef FORCEFIELD_HAVE_OPENMP
#define FORCEFIELD_HAVE_OPENMP 0
#endif
#ifndef FORCEFIELD_KINFU_NOT_BUILT
#define FORCEFIELD_KINFU_NOT_BUILT "headers not found at configure time"
#endif
#ifndef FORCEFIELD_OPEN3D_NOT_BUILT
#define FORCEFIELD_OPEN3D_NOT_BUILT "headers not found at configure time"
#endif
#ifndef FORCEFIELD_SOURCE_DIR
#define FORCEFIELD_SOURCE_DIR "."
#endif

#if FORCEFIELD_HAVE_KINFU
#include <opencv2/core.hpp>
#include <opencv2/core/ocl.hpp>
#include <opencv2/rgbd/volume.hpp>
#endif
#if FORCEFIELD_HAVE_OPEN3D
#include <open3d/camera/PinholeCameraIntrinsic.h>
#include <open3d/geometry/Image.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/RGBDImage.h>
#include <open3d/pipelines/integration/ScalableTSDFVolume.h>
#include <open3d/pipelines/integration/UniformTSDFVolume.h>
#include <open3d/utility/Parallel.h>
#if __has_include(<open3d/Open3DConfig.h>)
#include <open3d/Open3DConfig.h>
#endif
#endif
#if FORCEFIELD_HAVE_OPENMP
#include <omp.h>
#endif

namespace ff = forcefield;
using nlohmann::json;

namespace {

// ================================================================================================
// The workload. FROZEN: do not modify any constant here, or results stop being comparable with
// earlier runs and commits. Add a new, differently named workload instead.
// ================================================================================================
namespace workload {
constexpr int kWidth_px = 640;
constexpr int kHeight_px = 480;
constexpr double kFocal_px = 615.0;
constexpr double kCx_px = 319.5;
constexpr double kCy_px = 239.5;
constexpr double kMinDepth_m = 0.1;
constexpr double kMaxDepth_m = 3.0;
constexpr double kVolumeEdge_m = 1.2;
constexpr double kMinCorner_m[3] = {-0.6, -0.6, -0.3};
constexpr double kTruncation_m = 0.15;
constexpr double kExpN = 3.0;
constexpr uint64_t kNoiseSeed = 1;
constexpr double kOrbitCenter_m[3] = {0.0, 0.0, 0.05};
constexpr double kOrbitRadius_m = 0.45;
constexpr double kOrbitHeight_m = 0.30;
constexpr double kOrbitStartAzimuth_deg = -165.0;
constexpr double kOrbitStepAzimuth_deg = 5.0;
constexpr double kCylinderRadius_m = 0.025;
constexpr double kCylinderHeight_m = 0.10;
constexpr double kBoxCenter_m[3] = {0.12, 0.06, 0.025};
constexpr double kBoxSize_m[3] = {0.10, 0.06, 0.05};
constexpr double kBoxYaw_deg = 30.0;
}  // namespace workload

// Harness settings (not part of the workload: changing them changes run time and precision of
// the figures, not what is measured).
constexpr int kMaxFrames = 72;                       // 72 × 5° = the whole orbit
constexpr int kVerifyFrames = 3;                     // V = min(N, 3)
constexpr double kAgreeToleranceM = 1e-4;            // GPU float vs CPU double, per voxel
constexpr double kAgreeWeightRelTolerance = 1e-4;
constexpr double kMinAgreeFraction = 0.998;
constexpr double kMinSignAgreement = 0.90;           // CPU reference vs the analytic scene
constexpr int64_t kAnalyticSamples = 1000000;
constexpr int64_t kMinSurfacePoints = 100;
// Peer voxels vs the CPU reference (Open3D, whose grid coincides with ours): float vs double,
// Open3D's ray-length factor of the pixel instead of the voxel's ray (≤ 0.1 mm at |sdf| ≤ μ) and
// its incremental float walk along z. A half-voxel grid offset moves |Δ| by up to s/2 (≥ 1.2 mm at
// 512³) in the band and fails it.
constexpr double kPeerAgreeToleranceM = 2e-4;
constexpr double kPeerMinAgreeObserved = 0.99;     // of the voxels either engine observed
constexpr double kPeerMinAgreeBand = 0.98;         // of the voxels with |tsdf| < μ (not clamped)
constexpr double kPeerMinCoverage = 0.99;          // of the reference's voxels with |tsdf| ≤ μ/2
constexpr uint64_t kHostCopyBytes = 256ull << 20;    // per array
constexpr uint64_t kDeviceCopyBytes = 128ull << 20;
constexpr int kCopyRepeats = 5;
constexpr uint64_t kQuickHostCopyBytes = 32ull << 20;
constexpr uint64_t kQuickDeviceCopyBytes = 16ull << 20;

const char* const kEngineOurs = "forcefield-gpu";
const char* const kEngineCpu = "cpu-reference";
const char* const kPeerKinfu = "opencv-kinfu";
const char* const kPeerO3dUniform = "open3d-uniform";
const char* const kPeerO3dScalable = "open3d-scalable";

template <typename T>
double to_d(T v) {
  return static_cast<double>(v);
}

// ---- logging -----------------------------------------------------------------------------------
const auto g_start = std::chrono::steady_clock::now();

template <typename... Args>
void progress(const char* format, Args... args) {
  const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - g_start).count();
  std::fprintf(stderr, "[bench %7.1f s] ", t);
  if constexpr (sizeof...(Args) == 0) {
    std::fputs(format, stderr);
  } else {
    std::fprintf(stderr, format, args...);
  }
  std::fputc('\n', stderr);
}

double now_ms() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// ---- options -----------------------------------------------------------------------------------
struct Options {
  std::filesystem::path out_dir = "out/bench";
  bool quick = false;
  std::vector<int64_t> sizes;
  int frames = 0;
  int cpu_frames = 0;  // frames timed for the CPU-side engines (0 = same as frames)
  std::string device;
  std::set<std::string> peers{kPeerKinfu, kPeerO3dUniform, kPeerO3dScalable};
  std::vector<ff::VoxelStorage> storages{ff::VoxelStorage::kFloat32, ff::VoxelStorage::kCompact16};
  bool validate = false;
  std::filesystem::path render_from;  // --render-from: only rewrite bench.md from this bench.json
  std::string command_line;
};

void usage(FILE* to) {
  std::fprintf(to,
               "usage: bench_fusion [options]\n"
               "  --out DIR           output directory for bench.json and bench.md (default out/bench)\n"
               "  --quick             CI smoke: sizes 32,64, 2 frames, small bandwidth probes (< 60 s)\n"
               "  --sizes LIST        comma-separated volume resolutions N (N³ voxels over 1.2 m);\n"
               "                      default 128,256,512\n"
               "  --frames N          frames of the frozen orbit to fuse per case (default 10, max %d)\n"
               "  --cpu-frames N      frames timed for the CPU reference and peers (default: --frames)\n"
               "  --device SUBSTRING  Vulkan device whose name contains SUBSTRING\n"
               "  --peers LIST        optional peers: kinfu,open3d-uniform,open3d-scalable, all or none\n"
               "                      (default all; our CPU reference always runs)\n"
               "  --storage LIST      voxel layouts of ours: float32,compact16 (default both; compact16\n"
               "                      cases run every scheme, the peers and CPU timing run once per size)\n"
               "  --validate          enable the Khronos validation layer (or FORCEFIELD_VALIDATION=1)\n"
               "  --render-from FILE  run nothing: write bench.md into --out from an earlier run's bench.json\n",
               kMaxFrames);
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string item;
  std::istringstream is(s);
  while (std::getline(is, item, sep)) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

int parse_int(const std::string& flag, const std::string& text, long lo, long hi) {
  char* end = nullptr;
  const long v = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || v < lo || v > hi) {
    throw ff::Error(ff::ErrorCode::kInvalidArgument, flag + " wants an integer in [" + std::to_string(lo) + ", " +
                                                         std::to_string(hi) + "], got '" + text + "'");
  }
  return static_cast<int>(v);
}

// Returns false when --help was asked for.
bool parse_options(int argc, char** argv, Options& o) {
  for (int a = 0; a < argc; ++a) {
    if (a > 0) o.command_line += ' ';
    o.command_line += argv[a];
  }
  bool sizes_given = false, frames_given = false;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    auto value = [&]() -> std::string {
      if (a + 1 >= argc) throw ff::Error(ff::ErrorCode::kInvalidArgument, arg + " needs a value");
      return argv[++a];
    };
    if (arg == "--help" || arg == "-h") {
      usage(stdout);
      return false;
    } else if (arg == "--out") {
      o.out_dir = value();
    } else if (arg == "--quick") {
      o.quick = true;
    } else if (arg == "--storage") {
      o.storages.clear();
      for (const auto& s : split(value(), ',')) o.storages.push_back(ff::parse_voxel_storage(s));
      if (o.storages.empty()) throw ff::Error(ff::ErrorCode::kInvalidArgument, "--storage is empty");
    } else if (arg == "--sizes") {
      o.sizes.clear();
      for (const auto& s : split(value(), ',')) o.sizes.push_back(parse_int("--sizes", s, 8, 1024));
      if (o.sizes.empty()) throw ff::Error(ff::ErrorCode::kInvalidArgument, "--sizes is empty");
      sizes_given = true;
    } else if (arg == "--frames") {
      o.frames = parse_int("--frames", value(), 1, kMaxFrames);
      frames_given = true;
    } else if (arg == "--cpu-frames") {
      o.cpu_frames = parse_int("--cpu-frames", value(), 1, kMaxFrames);
    } else if (arg == "--device") {
      o.device = value();
    } else if (arg == "--peers") {
      o.peers.clear();
      for (const auto& p : split(value(), ',')) {
        if (p == "all") {
          o.peers = {kPeerKinfu, kPeerO3dUniform, kPeerO3dScalable};
        } else if (p == "none" || p == "cpu" || p == kEngineCpu) {
          // the CPU reference always runs
        } else if (p == "kinfu" || p == kPeerKinfu) {
          o.peers.insert(kPeerKinfu);
        } else if (p == "open3d-uniform" || p == "uniform") {
          o.peers.insert(kPeerO3dUniform);
        } else if (p == "open3d-scalable" || p == "scalable") {
          o.peers.insert(kPeerO3dScalable);
        } else if (p == "open3d") {
          o.peers.insert(kPeerO3dUniform);
          o.peers.insert(kPeerO3dScalable);
        } else {
          throw ff::Error(ff::ErrorCode::kInvalidArgument, "--peers: unknown peer '" + p + "'");
        }
      }
    } else if (arg == "--render-from") {
      o.render_from = value();
    } else if (arg == "--validate") {
      o.validate = true;
    } else {
      throw ff::Error(ff::ErrorCode::kInvalidArgument, "unknown option '" + arg + "' (see --help)");
    }
  }
  if (!sizes_given) o.sizes = o.quick ? std::vector<int64_t>{32, 64} : std::vector<int64_t>{128, 256, 512};
  if (!frames_given) o.frames = o.quick ? 2 : 10;
  if (o.cpu_frames == 0 || o.cpu_frames > o.frames) o.cpu_frames = o.frames;
  return true;
}

// ---- machine facts -----------------------------------------------------------------------------
std::string run_command(const std::string& cmd) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return out;
  char buf[256];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  pclose(p);
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return out;
}

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  for (const char* key : {"model name", "Hardware", "Processor", "cpu model"}) {
    in.clear();
    in.seekg(0);
    while (std::getline(in, line)) {
      if (line.rfind(key, 0) == 0) {
        const auto colon = line.find(':');
        if (colon != std::string::npos) {
          std::string v = line.substr(colon + 1);
          v.erase(0, v.find_first_not_of(" \t"));
          if (!v.empty()) return v;
        }
      }
    }
  }
  return "unknown";
}

int cpuinfo_processors() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  int n = 0;
  while (std::getline(in, line)) n += line.rfind("processor", 0) == 0;
  return n;
}

uint64_t memory_total_bytes() {
  std::ifstream in("/proc/meminfo");
  std::string key;
  uint64_t kib = 0;
  while (in >> key) {
    if (key == "MemTotal:") {
      in >> kib;
      return kib * 1024;
    }
    in.ignore(std::numeric_limits<std::streamsize>::max(), '\n');
  }
  return 0;
}

// /proc/loadavg's three load averages: other work on the machine skews every timing.
json load_average() {
  std::ifstream in("/proc/loadavg");
  double a = 0, b = 0, c = 0;
  if (!(in >> a >> b >> c)) return nullptr;
  return json{{"1_min", a}, {"5_min", b}, {"15_min", c}};
}

std::string utc_now_iso8601() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

int worker_threads() {
  if (const char* lp = std::getenv("LP_NUM_THREADS"); lp && *lp) {
    const int n = std::atoi(lp);
    if (n > 0) return n;
  }
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

// ---- statistics --------------------------------------------------------------------------------
json summary(std::vector<double> v) {
  json j;
  j["per_frame"] = v;
  if (v.empty()) return j;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  j["median"] = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  j["mean"] = std::accumulate(v.begin(), v.end(), 0.0) / to_d(n);
  j["min"] = v.front();
  j["max"] = v.back();
  return j;
}

// ---- machine limits: STREAM-like host copy ------------------------------------------------------
json measure_host_copy(uint64_t bytes, int repeats, int threads) {
  std::vector<unsigned char> a(bytes, 1), b(bytes, 0);  // first touch of every page, untimed
  auto best_gbps = [&](int t_count) {
    double best_s = std::numeric_limits<double>::infinity();
    const uint64_t chunk = (bytes / static_cast<uint64_t>(t_count)) & ~uint64_t{63};
    auto part = [&](int t) {
      const uint64_t first = chunk * static_cast<uint64_t>(t);
      const uint64_t len = t == t_count - 1 ? bytes - first : chunk;
      std::memcpy(b.data() + first, a.data() + first, len);
    };
    std::barrier sync(t_count);
    std::vector<std::thread> workers;
    for (int t = 1; t < t_count; ++t) {
      workers.emplace_back([&, t] {
        for (int r = 0; r < repeats; ++r) {
          sync.arrive_and_wait();
          part(t);
          sync.arrive_and_wait();
        }
      });
    }
    for (int r = 0; r < repeats; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      sync.arrive_and_wait();
      part(0);
      sync.arrive_and_wait();
      best_s = std::min(best_s, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    for (auto& w : workers) w.join();
    return 2.0 * to_d(bytes) / best_s / 1e9;
  };
  json j;
  j["array_bytes"] = bytes;
  j["repeats"] = repeats;
  j["method"] = "memcpy between two arrays, best of repeats, (bytes read + bytes written) per second";
  j["single_thread_gb_per_s"] = best_gbps(1);
  j["all_threads"] = threads;
  j["all_threads_gb_per_s"] = best_gbps(threads);
  volatile unsigned char sink = b[bytes / 2];  // keep the copies observable
  (void)sink;
  return j;
}

// ---- the frames --------------------------------------------------------------------------------
struct Frame {
  ff::DepthImage depth;       // metres, 0 = invalid (as rendered + noise)
  std::vector<float> peer_m;  // same, every invalid value (non-finite, ≤ min, > max) mapped to 0
  Eigen::Matrix4d T_W_C;
};

struct Workload {
  ff::Scene scene;
  ff::Intrinsics K;
  ff::IntegrationParams params;
  std::vector<Frame> frames;
};

ff::Scene make_scene() {
  ff::Plane table;  // z = 0, solid below
  ff::Cylinder cylinder;
  cylinder.base_center_W = Eigen::Vector3d::Zero();
  cylinder.radius_m = workload::kCylinderRadius_m;
  cylinder.height_m = workload::kCylinderHeight_m;
  ff::Box box;
  box.center_W = Eigen::Vector3d(workload::kBoxCenter_m[0], workload::kBoxCenter_m[1], workload::kBoxCenter_m[2]);
  box.size_m = Eigen::Vector3d(workload::kBoxSize_m[0], workload::kBoxSize_m[1], workload::kBoxSize_m[2]);
  box.R_W_B = Eigen::AngleAxisd(workload::kBoxYaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return ff::Scene({ff::Solid(table), ff::Solid(cylinder), ff::Solid(box)});
}

Workload make_workload(int frames) {
  Workload w;
  w.scene = make_scene();
  w.K.width = workload::kWidth_px;
  w.K.height = workload::kHeight_px;
  w.K.fx = w.K.fy = workload::kFocal_px;
  w.K.cx = workload::kCx_px;
  w.K.cy = workload::kCy_px;
  w.params = ff::IntegrationParams{workload::kMinDepth_m, workload::kMaxDepth_m};
  const Eigen::Vector3d center(workload::kOrbitCenter_m[0], workload::kOrbitCenter_m[1], workload::kOrbitCenter_m[2]);
  const double end_deg = workload::kOrbitStartAzimuth_deg + workload::kOrbitStepAzimuth_deg * (frames - 1);
  const auto poses = ff::orbit_trajectory(center, workload::kOrbitRadius_m, workload::kOrbitHeight_m,
                                          workload::kOrbitStartAzimuth_deg, end_deg, frames);
  ff::D435NoiseParams noise;
  noise.seed = workload::kNoiseSeed;
  for (int f = 0; f < frames; ++f) {
    Frame fr;
    fr.T_W_C = poses[static_cast<size_t>(f)];
    const ff::DepthImage clean =
        ff::render_depth(w.scene, w.K, fr.T_W_C, workload::kMinDepth_m, workload::kMaxDepth_m);
    fr.depth = ff::apply_d435_noise(clean, w.K.fx, noise, static_cast<uint64_t>(f));
    fr.peer_m.resize(fr.depth.depth_m.size());
    for (size_t p = 0; p < fr.peer_m.size(); ++p) {
      const float d = fr.depth.depth_m[p];
      const bool valid = std::isfinite(d) && d > workload::kMinDepth_m && d <= workload::kMaxDepth_m;
      fr.peer_m[p] = valid ? d : 0.0f;
    }
    w.frames.push_back(std::move(fr));
    progress("workload: rendered frame %d/%d (azimuth %.0f deg)", f + 1, frames,
             workload::kOrbitStartAzimuth_deg + workload::kOrbitStepAzimuth_deg * f);
  }
  return w;
}

ff::VolumeConfig make_config(int64_t n, ff::MergeScheme merge) {
  ff::VolumeConfig c = ff::VolumeConfig::cube(
      n, workload::kVolumeEdge_m, workload::kTruncation_m,
      Eigen::Vector3d(workload::kMinCorner_m[0], workload::kMinCorner_m[1], workload::kMinCorner_m[2]));
  c.merge = merge;
  c.exp_n = workload::kExpN;
  c.max_weight = 0.0;
  return c;
}

// ---- verification ------------------------------------------------------------------------------
struct Agreement {
  int64_t voxels = 0, agree = 0, observed_either = 0, agree_observed = 0;
  double max_abs_diff_m = 0;
};

Agreement compare_volumes(const ff::VolumeData& test, const ff::VolumeData& ref,
                          double weight_rel_tolerance = kAgreeWeightRelTolerance) {
  Agreement a;
  a.voxels = static_cast<int64_t>(ref.weight.size());
  for (size_t v = 0; v < ref.weight.size(); ++v) {
    const bool t_obs = test.weight[v] > 0, r_obs = ref.weight[v] > 0;
    const double diff = std::abs(double(test.tsdf_m[v]) - double(ref.tsdf_m[v]));
    const double wdiff = std::abs(double(test.weight[v]) - double(ref.weight[v]));
    const bool ok = t_obs == r_obs && diff <= kAgreeToleranceM &&
                    wdiff <= weight_rel_tolerance * std::max(1.0, double(ref.weight[v]));
    a.agree += ok;
    if (t_obs || r_obs) {
      ++a.observed_either;
      a.agree_observed += ok;
    }
    if (t_obs && r_obs) a.max_abs_diff_m = std::max(a.max_abs_diff_m, diff);
  }
  return a;
}

int64_t count_changed(const std::vector<float>& before, const std::vector<float>& after) {
  int64_t n = 0;
  for (size_t v = 0; v < after.size(); ++v) n += before[v] != after[v];
  return n;
}

// Observed voxels against the exact signed distance of the scene (on a sample).
json analytic_check(const ff::VolumeData& data, const ff::VolumeConfig& c, const ff::Scene& scene, bool& passed) {
  const int64_t voxels = c.voxel_count();
  int64_t observed = 0;
  for (float w : data.weight) observed += w > 0;
  std::mt19937_64 rng(12345);
  std::uniform_int_distribution<int64_t> pick(0, voxels - 1);
  const bool all = observed <= kAnalyticSamples;
  const double s = c.voxel_size_m, mu = c.truncation_distance_m;
  int64_t sampled = 0, band = 0, band_sign_ok = 0;
  std::vector<double> near_abs_err_m;
  auto visit = [&](int64_t v) {
    const int64_t k = v % c.dims[2], j = (v / c.dims[2]) % c.dims[1], i = v / (c.dims[1] * c.dims[2]);
    const double d = scene.signed_distance(c.voxel_center_m(i, j, k));
    const double t = data.tsdf_m[static_cast<size_t>(v)];
    ++sampled;
    if (std::abs(d) >= s && std::abs(d) <= 0.5 * mu) {
      ++band;
      band_sign_ok += (d > 0) == (t > 0);
    }
    if (std::abs(d) <= 0.5 * s) near_abs_err_m.push_back(std::abs(t - d));
  };
  if (all) {
    for (int64_t v = 0; v < voxels; ++v) {
      if (data.weight[static_cast<size_t>(v)] > 0) visit(v);
    }
  } else {
    for (int64_t tries = 0; sampled < kAnalyticSamples && tries < 100 * kAnalyticSamples; ++tries) {
      const int64_t v = pick(rng);
      if (data.weight[static_cast<size_t>(v)] > 0) visit(v);
    }
  }
  std::sort(near_abs_err_m.begin(), near_abs_err_m.end());
  const size_t near = near_abs_err_m.size();
  json j;
  j["method"] = "observed voxels (all, or a uniform sample) vs the scene's exact signed distance d";
  j["observed_fraction"] = to_d(observed) / to_d(voxels);
  j["sampled_voxels"] = sampled;
  j["band_voxels"] = band;
  j["band_definition"] = "1 voxel <= |d| <= mu/2";
  j["band_sign_agreement"] = band ? to_d(band_sign_ok) / to_d(band) : 0.0;
  j["near_surface_voxels"] = near;
  j["near_surface_definition"] = "|d| <= voxel/2";
  // Informational: the projective distance of a voxel on a surface seen at a grazing angle (the
  // far table) is off by the depth change across the pixel it lands in, plus the noise.
  j["near_surface_mean_abs_error_m"] =
      near ? std::accumulate(near_abs_err_m.begin(), near_abs_err_m.end(), 0.0) / to_d(near) : 0.0;
  j["near_surface_median_abs_error_m"] = near ? near_abs_err_m[near / 2] : 0.0;
  j["criteria"] = "observed > 0 and band sign agreement >= 90 %";
  passed = observed > 0 && band > 0 && to_d(band_sign_ok) >= kMinSignAgreement * to_d(band);
  j["passed"] = passed;
  return j;
}

json surface_points_check(const std::vector<Eigen::Vector3d>& points, const ff::Scene& scene, double voxel_m,
                          bool& passed) {
  std::vector<double> d, signed_d, by_axis[3];
  d.reserve(points.size());
  signed_d.reserve(points.size());
  for (const auto& p : points) {
    signed_d.push_back(scene.signed_distance(p));
    d.push_back(std::abs(signed_d.back()));
    // Signed distance along the surface normal, grouped by the normal's dominant world axis: a
    // voxel-convention mismatch shows as a bias of a fraction of a voxel along one axis.
    Eigen::Vector3d n = scene.sdf_gradient(p);
    Eigen::Index axis = 0;
    n.cwiseAbs().maxCoeff(&axis);
    by_axis[axis].push_back(signed_d.back() * (n[axis] > 0 ? 1.0 : -1.0));
  }
  json bias = json::object();
  for (int a = 0; a < 3; ++a) {
    auto& v = by_axis[a];
    if (v.empty()) continue;
    std::sort(v.begin(), v.end());
    bias[std::string(1, "xyz"[a])] = {{"points", v.size()}, {"median_m", v[v.size() / 2]}};
  }
  std::sort(d.begin(), d.end());
  std::sort(signed_d.begin(), signed_d.end());
  json j;
  j["method"] = "surface points extracted by the engine vs the scene's exact signed distance";
  j["points"] = d.size();
  const double median = d.empty() ? INFINITY : d[d.size() / 2];
  j["median_abs_distance_m"] = d.empty() ? json(nullptr) : json(median);
  j["p90_abs_distance_m"] = d.empty() ? json(nullptr) : json(d[d.size() * 9 / 10]);
  // A bias (points consistently in front of or behind the surface) shows a convention mismatch.
  j["median_signed_distance_m"] = signed_d.empty() ? json(nullptr) : json(signed_d[signed_d.size() / 2]);
  j["median_offset_along_normal_by_axis_m"] = bias;  // sign: + = the point lies towards +axis of the surface
  j["criteria"] = ">= 100 points, median |d| <= voxel/4";
  passed = static_cast<int64_t>(d.size()) >= kMinSurfacePoints && median <= 0.25 * voxel_m;
  j["passed"] = passed;
  return j;
}

// A peer's voxels on our grid (where its grid coincides with ours): what the voxel check reads.
struct PeerVoxels {
  ff::VolumeData data;          // tsdf_m in metres (the peer's sdf/μ × μ), weight (0 = not observed)
  std::vector<uint8_t> stored;  // 1 where the peer holds the voxel (dense: all; Scalable: allocated blocks)
  int64_t stored_inside = 0;    // voxels the peer holds inside our cube
  int64_t stored_outside = 0;   // voxels it holds outside (Scalable only; not compared)
  // Sparse (Scalable): each frame updates only the blocks near that frame's surface points, so a
  // free-space voxel of a block one frame skips legitimately misses that observation.
  bool sparse = false;
};

// The peer's voxels against the CPU reference's on the same V frames (average scheme). A voxel the
// peer stores agrees when both leave it unobserved, or both observe it with the same weight and
// |Δtsdf| ≤ kPeerAgreeToleranceM. Judged: agreement in the band (reference observed, |tsdf| < μ:
// not clamped, so a grid offset or a wrong pose shows), agreement of the voxels both observed the
// same number of times, coverage (the reference's voxels with |tsdf| ≤ μ/2 the peer observed: a
// sparse peer that skipped blocks fails it) and, for a dense peer, agreement over every voxel
// either observed (a sparse one skips free space by design: reported, not judged).
json peer_voxel_check(const PeerVoxels& p, const ff::VolumeData& ref, const ff::VolumeConfig& c, bool& passed) {
  const double mu = c.truncation_distance_m;
  int64_t observed_either = 0, agree_observed = 0, band = 0, agree_band = 0, weight_mismatch = 0;
  int64_t peer_only = 0, ref_only = 0, cover_ref = 0, cover_peer = 0, same_weight = 0, same_weight_agree = 0;
  double max_band_diff = 0;
  std::vector<float> band_diff;
  for (size_t v = 0; v < ref.weight.size(); ++v) {
    const bool r_obs = ref.weight[v] > 0, p_obs = p.data.weight[v] > 0;
    if (r_obs && std::abs(ref.tsdf_m[v]) <= 0.5 * mu) {
      ++cover_ref;
      cover_peer += p_obs;
    }
    if (!p.stored[v] || !(r_obs || p_obs)) continue;
    ++observed_either;
    const double diff = std::abs(double(p.data.tsdf_m[v]) - double(ref.tsdf_m[v]));
    const bool same_w = std::abs(double(p.data.weight[v]) - double(ref.weight[v])) <=
                        kAgreeWeightRelTolerance * std::max(1.0, double(ref.weight[v]));
    const bool ok = r_obs && p_obs && same_w && diff <= kPeerAgreeToleranceM;
    agree_observed += ok;
    peer_only += p_obs && !r_obs;
    ref_only += r_obs && !p_obs;
    weight_mismatch += r_obs && p_obs && !same_w;
    if (r_obs && p_obs && same_w) {
      ++same_weight;
      same_weight_agree += ok;
    }
    if (r_obs && std::abs(ref.tsdf_m[v]) < mu * (1 - 1e-6)) {
      ++band;
      agree_band += ok;
      if (p_obs) {
        band_diff.push_back(static_cast<float>(diff));
        max_band_diff = std::max(max_band_diff, diff);
      }
    }
  }
  double median_band_diff = NAN;
  if (!band_diff.empty()) {
    auto mid = band_diff.begin() + static_cast<std::ptrdiff_t>(band_diff.size() / 2);
    std::nth_element(band_diff.begin(), mid, band_diff.end());
    median_band_diff = *mid;
  }
  json j;
  j["method"] = "the peer's voxels on our grid vs the CPU reference's (same frames), voxels the peer stores";
  j["stored_voxels_inside_cube"] = p.stored_inside;
  j["stored_voxels_outside_cube"] = p.stored_outside;
  j["observed_either"] = observed_either;
  j["agree_fraction_observed"] = observed_either ? to_d(agree_observed) / to_d(observed_either) : 0.0;
  j["band_voxels"] = band;
  j["band_definition"] = "reference observed, |tsdf| < mu (not clamped)";
  j["agree_fraction_band"] = band ? to_d(agree_band) / to_d(band) : 0.0;
  j["median_abs_diff_band_m"] = std::isfinite(median_band_diff) ? json(median_band_diff) : json(nullptr);
  j["max_abs_diff_band_m"] = max_band_diff;
  j["peer_only_observed"] = peer_only;
  j["reference_only_observed"] = ref_only;
  j["weight_mismatch"] = weight_mismatch;
  j["both_observed_same_weight"] = same_weight;
  j["agree_fraction_same_weight"] = same_weight ? to_d(same_weight_agree) / to_d(same_weight) : 0.0;
  j["sparse"] = p.sparse;
  j["coverage_definition"] = "reference observed, |tsdf| <= mu/2";
  j["coverage"] = cover_ref ? to_d(cover_peer) / to_d(cover_ref) : 0.0;
  j["tolerance_m"] = kPeerAgreeToleranceM;
  j["criteria"] = std::string("agree_fraction_band >= 0.98, agree_fraction_same_weight >= 0.99, coverage >= 0.99") +
                  (p.sparse ? " (sparse: agree_fraction_observed reported, not judged)" : ", agree_fraction_observed >= 0.99");
  passed = observed_either > 0 && band > 0 && same_weight > 0 && to_d(agree_band) >= kPeerMinAgreeBand * to_d(band) &&
           to_d(same_weight_agree) >= kPeerMinAgreeObserved * to_d(same_weight) &&
           to_d(cover_peer) >= kPeerMinCoverage * to_d(cover_ref) &&
           (p.sparse || to_d(agree_observed) >= kPeerMinAgreeObserved * to_d(observed_either));
  j["passed"] = passed;
  return j;
}

// ---- metrics -----------------------------------------------------------------------------------
struct Limits {
  double host_copy_1t_gbps = 0, host_copy_all_gbps = 0, device_copy_gbps = 0;
};

json metrics(const std::vector<double>& wall_ms, const std::vector<double>& gpu_ms, int64_t voxels,
             double touched_fraction, const std::string& touched_source, double bytes_per_touched_voxel,
             const Limits& lim) {
  json m;
  m["ms_per_frame_wall"] = summary(wall_ms);
  const bool have_gpu = !gpu_ms.empty() && std::all_of(gpu_ms.begin(), gpu_ms.end(), [](double x) { return x >= 0; });
  m["ms_per_frame_gpu"] = have_gpu ? summary(gpu_ms) : json(nullptr);
  const double ms = have_gpu ? m["ms_per_frame_gpu"]["median"].get<double>() : m["ms_per_frame_wall"]["median"].get<double>();
  m["basis"] = have_gpu ? "gpu_timestamps_median" : "host_wall_median";
  m["ms_per_frame"] = ms;
  const double s = ms * 1e-3;
  const double touched = touched_fraction * to_d(voxels);
  m["volume_voxels"] = voxels;
  m["touched_fraction"] = touched_fraction;
  m["touched_fraction_source"] = touched_source;
  m["volume_gvoxels_per_s"] = to_d(voxels) / s / 1e9;
  m["touched_gvoxels_per_s"] = touched / s / 1e9;
  const double depth_bytes = to_d(int64_t{workload::kWidth_px} * workload::kHeight_px * 4);
  const double bytes = touched * bytes_per_touched_voxel + depth_bytes;
  m["bytes_per_touched_voxel"] = bytes_per_touched_voxel;
  m["bytes_per_frame"] = bytes;
  const double gbps = bytes / s / 1e9;
  m["effective_gb_per_s"] = gbps;
  m["fraction_of_device_copy"] = lim.device_copy_gbps > 0 ? gbps / lim.device_copy_gbps : 0.0;
  m["fraction_of_host_copy_1_thread"] = gbps / lim.host_copy_1t_gbps;
  m["fraction_of_host_copy_all_threads"] = gbps / lim.host_copy_all_gbps;
  m["bandwidth_bound_ms_per_frame_device_copy"] = lim.device_copy_gbps > 0 ? bytes / (lim.device_copy_gbps * 1e9) * 1e3 : 0.0;
  m["bandwidth_bound_ms_per_frame_host_copy_all_threads"] = bytes / (lim.host_copy_all_gbps * 1e9) * 1e3;
  return m;
}

// Times frames 0 … n−1; `integrate(f)` does one frame, `gpu_ms()` returns its GPU time or < 0.
void time_frames(const std::string& label, int n, const std::function<void(size_t)>& integrate,
                 const std::function<double()>& gpu_ms, std::vector<double>& wall_out, std::vector<double>& gpu_out) {
  for (int f = 0; f < n; ++f) {
    const double t0 = now_ms();
    integrate(static_cast<size_t>(f));
    const double wall = now_ms() - t0;
    wall_out.push_back(wall);
    const double g = gpu_ms();
    if (g >= 0) gpu_out.push_back(g);
    if (g >= 0) {
      progress("%s: frame %d/%d  %.2f ms wall, %.2f ms GPU", label.c_str(), f + 1, n, wall, g);
    } else {
      progress("%s: frame %d/%d  %.2f ms wall", label.c_str(), f + 1, n, wall);
    }
  }
}

// ---- peers -------------------------------------------------------------------------------------
// A peer fuses the workload's frames into a volume of a given config; the harness verifies and
// times it. Everything a peer needs per frame that is not its integration call (input images in
// its format, poses in its convention) is built in create(), untimed; prepare_ms_per_frame() says
// what that costs, for the record.
class Peer {
 public:
  virtual ~Peer() = default;
  virtual void create(const ff::VolumeConfig& config) = 0;
  virtual void integrate(size_t frame) = 0;  // the timed call
  virtual void reset() = 0;                  // an empty volume of the same config (untimed)
  virtual std::vector<Eigen::Vector3d> surface_points() = 0;
  // The peer's voxels on our grid, when it exposes them and its voxel centres coincide with ours
  // (false otherwise: then only its surface points are checked).
  virtual bool read_voxels(const ff::VolumeConfig&, PeerVoxels&) { return false; }
  virtual void destroy() = 0;
  virtual double bytes_per_touched_voxel() const = 0;
  virtual std::string description() const = 0;
  virtual std::string timed_call() const = 0;  // what one timed frame includes
  virtual json grid_mapping(const ff::VolumeConfig& config) const = 0;
  virtual double prepare_ms_per_frame() const { return NAN; }
};

#if FORCEFIELD_HAVE_KINFU
// Where kinfu's integration samples voxel (i, j, k), in voxels from the volume pose: (i, j, k + 1).
// Translating its pose by min corner + s·(½, ½, −½) makes that our centre. Found with the surface
// check's per-axis offsets (OpenCV 4.6.0, Debian 4.6.0+dfsg-12).
constexpr double kKinfuSampleShift[3] = {0.5, 0.5, -0.5};
constexpr int kKinfuMaxWeight = 254;  // its uint8 weight: maxWeight must stay < 255

// OpenCV 4.6 KinectFusion TSDF volume (cv::kinfu::Volume of VolumeType::TSDF, CPU path).
class KinfuPeer final : public Peer {
 public:
  KinfuPeer(const Workload& w, int threads) : w_(w), threads_(threads) {
    cv::ocl::setUseOpenCL(false);  // the CPU TSDFVolume, not the OpenCL one
    cv::setNumThreads(threads);
    cv_threads_ = cv::getNumThreads();
    for (const auto& f : w.frames) {
      // CV_32FC1 metres with depthFactor 1: kinfu's Depth type, so integrate() converts nothing.
      depth_.push_back(cv::Mat(w.K.height, w.K.width, CV_32FC1, const_cast<float*>(f.peer_m.data())).clone());
      cv::Matx44f T = cv::Matx44f::eye();
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) T(r, c) = static_cast<float>(f.T_W_C(r, c));  // camera → world
      poses_.push_back(T);
    }
    intr_ = cv::kinfu::Intr(static_cast<float>(w.K.fx), static_cast<float>(w.K.fy), static_cast<float>(w.K.cx),
                            static_cast<float>(w.K.cy));
  }
  void create(const ff::VolumeConfig& c) override {
    // kinfu 4.6's CPU integration samples voxel (i, j, k) at pose·(s·(i, j, k + 1)) (its z walk
    // adds the step before using the point), so a pure translation to min corner + s·(½, ½, −½)
    // puts every kinfu voxel on our voxel's centre min corner + s·(i + ½, j + ½, k + ½).
    cv::Matx44f pose = cv::Matx44f::eye();
    for (int a = 0; a < 3; ++a) pose(a, 3) = static_cast<float>(c.min_corner_m[a] + kKinfuSampleShift[a] * c.voxel_size_m);
    constexpr float kRaycastStepFactor = 0.25f;  // raycasting only; unused by integration
    volume_ = cv::kinfu::makeVolume(cv::kinfu::VolumeType::TSDF, static_cast<float>(c.voxel_size_m), pose,
                                    kRaycastStepFactor, static_cast<float>(c.truncation_distance_m), kKinfuMaxWeight,
                                    static_cast<float>(workload::kMaxDepth_m),
                                    cv::Vec3i(static_cast<int>(c.dims[0]), static_cast<int>(c.dims[1]),
                                              static_cast<int>(c.dims[2])));
    if (!volume_) throw std::runtime_error("cv::kinfu::makeVolume returned null");
    voxel_m_ = c.voxel_size_m;
  }
  void integrate(size_t f) override { volume_->integrate(depth_[f], 1.0f, poses_[f], intr_); }
  void reset() override { volume_->reset(); }
  std::vector<Eigen::Vector3d> surface_points() override {
    cv::Mat points, normals;
    volume_->fetchPointsNormals(points, normals);  // world frame (the volume pose applied)
    std::vector<Eigen::Vector3d> out;
    if (points.empty()) return out;
    CV_Assert(points.depth() == CV_32F && points.channels() >= 3);
    // fetchPointsNormals reports voxel (i, j, k) at pose·(s·(i + ½, j + ½, k + ½)), not where the
    // integration sampled it (pose·(s·(i, j, k + 1))): without this correction its points sit
    // +s/2 off the analytic surface along x and y and −s/2 along z (measured by the check below).
    const cv::Mat flat = points.reshape(1, static_cast<int>(points.total()));
    for (int r = 0; r < flat.rows; ++r) {
      const float* p = flat.ptr<float>(r);
      out.emplace_back(p[0] - 0.5 * voxel_m_, p[1] - 0.5 * voxel_m_, p[2] + 0.5 * voxel_m_);
    }
    return out;
  }
  void destroy() override { volume_ = cv::Ptr<cv::kinfu::Volume>(); }
  double bytes_per_touched_voxel() const override { return 4.0; }  // int8 tsdf + uint8 weight, read + written
  std::string description() const override {
    return "cv::kinfu::makeVolume(VolumeType::TSDF), CPU (OpenCL off), " + std::to_string(cv_threads_) +
           " threads (cv::setNumThreads(" + std::to_string(threads_) + "), cv::getNumThreads() = " +
           std::to_string(cv_threads_) + "), truncDist = mu, maxWeight " + std::to_string(kKinfuMaxWeight) +
           ", OpenCV " CV_VERSION;
  }
  std::string timed_call() const override {
    return "Volume::integrate(depth CV_32FC1 metres, depthFactor 1, cameraPose, intrinsics): the whole dense sweep";
  }
  json grid_mapping(const ff::VolumeConfig& c) const override {
    return {{"voxel_centres_coincide", true},
            {"how", "volume pose = translation to min_corner + s*(1/2, 1/2, -1/2) (its integration samples "
                    "pose*(s*(i, j, k+1))); surface points moved by s*(-1/2, -1/2, +1/2)"},
            {"voxel_check", "not possible: cv::kinfu::Volume exposes no voxels (surface points only)"},
            {"truncDist_m", std::max(c.truncation_distance_m, 2.1 * c.voxel_size_m)}};
  }

 private:
  const Workload& w_;
  int threads_;
  int cv_threads_ = 0;
  std::vector<cv::Mat> depth_;
  std::vector<cv::Matx44f> poses_;
  cv::kinfu::Intr intr_;
  cv::Ptr<cv::kinfu::Volume> volume_;
  double voxel_m_ = 0;
};
#endif

#if FORCEFIELD_HAVE_OPEN3D
constexpr double kO3dDepthScale = 1.0;  // its depth image holds metres already (float)
// RGBDImage::CreateFromColorAndDepth zeroes depth >= depth_trunc: just above our 3.0 m maximum.
const double kO3dDepthTrunc_m = std::nextafter(workload::kMaxDepth_m, 2 * workload::kMaxDepth_m);
constexpr int kO3dUnitResolution = 16;    // ScalableTSDFVolume's volume_unit_resolution (its default)
constexpr int kO3dDepthSamplingStride = 4;  // ScalableTSDFVolume's depth_sampling_stride (its default)

// Open3D 0.16 legacy integration pipeline: UniformTSDFVolume (dense) or ScalableTSDFVolume
// (hashed blocks of 16³).
class Open3dPeer final : public Peer {
 public:
  Open3dPeer(const Workload& w, bool scalable, int threads)
      : w_(w), scalable_(scalable), threads_(threads),
        intr_(w.K.width, w.K.height, w.K.fx, w.K.fy, w.K.cx, w.K.cy) {
    // Open3D 0.16's integration loops are `omp parallel for num_threads(EstimateMaxThreads())`, and
    // EstimateMaxThreads() is the number of physical cores unless OMP_NUM_THREADS (or OMP_DYNAMIC)
    // is set, when it is omp_get_max_threads(). So: the variable for Open3D's test (libgomp read
    // its environment at start-up already) and omp_set_num_threads for the count it then returns.
    setenv("OMP_NUM_THREADS", std::to_string(threads).c_str(), 1);
#if FORCEFIELD_HAVE_OPENMP
    omp_set_num_threads(threads);  // the calling thread's nthreads ICV: Open3D runs on this thread
#endif
    o3d_threads_ = open3d::utility::EstimateMaxThreads();
    for (const auto& f : w.frames) extrinsics_.push_back(f.T_W_C.inverse());  // world → camera (T_C_W)
  }
  void create(const ff::VolumeConfig& c) override {
    config_ = c;
    images_.clear();
    std::vector<double> prepare_ms;
    cropped_pixels_ = valid_pixels_ = 0;
    for (size_t f = 0; f < w_.frames.size(); ++f) images_.push_back(make_image(f, c, prepare_ms));
    std::sort(prepare_ms.begin(), prepare_ms.end());
    prepare_ms_ = prepare_ms.empty() ? NAN : prepare_ms[prepare_ms.size() / 2];  // median: the first call warms up
    make_volume();
  }
  void integrate(size_t f) override { volume_->Integrate(*images_[f], intr_, extrinsics_[f]); }
  void reset() override {
    if (scalable_) {
      volume_->Reset();  // drops every block
    } else {
      // Open3D 0.16's UniformTSDFVolume::Reset() is voxels_.clear(): the next Integrate would write
      // past an empty vector. A new volume is the reset (allocated and zeroed untimed, as ours).
      volume_.reset();
      make_volume();
    }
  }
  std::vector<Eigen::Vector3d> surface_points() override {
    const auto cloud = volume_->ExtractPointCloud();
    return cloud ? cloud->points_ : std::vector<Eigen::Vector3d>{};
  }
  bool read_voxels(const ff::VolumeConfig& c, PeerVoxels& out) override {
    std::array<int64_t, 3> offset{};
    if (!grid_offset(c, offset)) return false;
    const double mu = c.truncation_distance_m;
    out.data = ff::VolumeData::box({0, 0, 0}, c.dims);
    out.stored.assign(out.data.weight.size(), 0);
    out.stored_inside = out.stored_outside = 0;
    out.sparse = scalable_;
    auto put = [&](int64_t i, int64_t j, int64_t k, const open3d::geometry::TSDFVoxel& vox) {
      if (i < 0 || j < 0 || k < 0 || i >= c.dims[0] || j >= c.dims[1] || k >= c.dims[2]) {
        ++out.stored_outside;
        return;
      }
      const auto n = static_cast<size_t>(out.data.index(i, j, k));
      out.data.tsdf_m[n] = vox.weight_ > 0 ? static_cast<float>(vox.tsdf_ * mu) : static_cast<float>(mu);
      out.data.weight[n] = vox.weight_;
      out.stored[n] = 1;
      ++out.stored_inside;
    };
    if (!scalable_) {
      const auto& u = static_cast<const open3d::pipelines::integration::UniformTSDFVolume&>(*volume_);
      const int64_t r = u.resolution_;
      for (int64_t i = 0; i < r; ++i)
        for (int64_t j = 0; j < r; ++j)
          for (int64_t k = 0; k < r; ++k) put(i, j, k, u.voxels_[static_cast<size_t>(u.IndexOf(int(i), int(j), int(k)))]);
      return true;
    }
    // Scalable: block b holds global voxels 16·b + (0 … 15); global voxel g has its centre at
    // s·(g + ½), ours i at min_corner + s·(i + ½), so i = g − min_corner/s = g + offset.
    const auto& sc = static_cast<const open3d::pipelines::integration::ScalableTSDFVolume&>(*volume_);
    for (const auto& [index, unit] : sc.volume_units_) {
      if (!unit.volume_) continue;
      const auto& u = *unit.volume_;
      const int64_t r = u.resolution_;
      for (int64_t a = 0; a < r; ++a)
        for (int64_t b = 0; b < r; ++b)
          for (int64_t d = 0; d < r; ++d)
            put(index.x() * r + a + offset[0], index.y() * r + b + offset[1], index.z() * r + d + offset[2],
                u.voxels_[static_cast<size_t>(u.IndexOf(int(a), int(b), int(d)))]);
    }
    return true;
  }
  void destroy() override {
    volume_.reset();
    images_.clear();
  }
  double bytes_per_touched_voxel() const override { return 16.0; }  // float tsdf_ + weight_, read + written
  std::string description() const override {
    std::string s = scalable_ ? "open3d::pipelines::integration::ScalableTSDFVolume(voxel_length s, sdf_trunc mu, NoColor, "
                                "volume_unit_resolution " + std::to_string(kO3dUnitResolution) +
                                    ", depth_sampling_stride " + std::to_string(kO3dDepthSamplingStride) + ")"
                              : "open3d::pipelines::integration::UniformTSDFVolume(length N*s, resolution N, sdf_trunc mu, "
                                "NoColor, origin min_corner)";
    s += ", " + std::to_string(o3d_threads_) + " OpenMP threads (OMP_NUM_THREADS=" + std::to_string(threads_) +
#if FORCEFIELD_HAVE_OPENMP
         " and omp_set_num_threads(" + std::to_string(threads_) + ")" +
#else
         " only: OpenMP not found at configure time" +
#endif
         "; open3d::utility::EstimateMaxThreads() = " + std::to_string(o3d_threads_) + ")";
    s += ", TSDFVoxel " + std::to_string(sizeof(open3d::geometry::TSDFVoxel)) + " B";
#ifdef OPEN3D_VERSION
    s += ", Open3D " OPEN3D_VERSION;
#endif
    return s;
  }
  std::string timed_call() const override {
    return scalable_ ? "ScalableTSDFVolume::Integrate(RGBDImage, intrinsic, extrinsic): its distance-multiplier "
                       "image, the point cloud of every 4th pixel, block lookup and allocation, and the sweep of "
                       "every touched 16^3 block; the RGBD image construction is excluded"
                     : "UniformTSDFVolume::Integrate(RGBDImage, intrinsic, extrinsic): its distance-multiplier "
                       "image and the whole dense sweep; the RGBD image construction is excluded";
  }
  json grid_mapping(const ff::VolumeConfig& c) const override {
    json j;
    std::array<int64_t, 3> offset{};
    const bool ok = grid_offset(c, offset);
    j["voxel_centres_coincide"] = ok;
    if (scalable_) {
      j["how"] = "Scalable's grid is fixed at the world origin: global voxel g has its centre at s*(g + 1/2); "
                 "it coincides with ours (min_corner + s*(i + 1/2)) when min_corner/s is an integer vector, "
                 "then i = g - min_corner/s";
      if (ok) j["global_voxel_of_our_voxel_0"] = {-offset[0], -offset[1], -offset[2]};
      j["extent"] = "unbounded: depth pixels whose point lies outside the cube grown by mu are set to 0 "
                    "(so it allocates blocks for our region only); blocks it allocates outside are not compared";
      j["cropped_valid_pixels_fraction"] = valid_pixels_ ? to_d(cropped_pixels_) / to_d(valid_pixels_) : 0.0;
    } else {
      j["how"] = "origin = min_corner, length = N*s: its voxel (x, y, z) has its centre at origin + s*(x + 1/2, "
                 "y + 1/2, z + 1/2), x-major with z fastest, exactly ours";
    }
    j["voxel_check"] = ok ? "every voxel it stores vs the CPU reference" : "not possible (grids differ): surface points only";
    j["rgbd_image"] = "RGBDImage::CreateFromColorAndDepth(dummy 3x8-bit colour, float depth in metres, depth_scale " +
                      fmt_num(kO3dDepthScale) + ", depth_trunc " + fmt_num(kO3dDepthTrunc_m) +
                      " m, convert_rgb_to_intensity false), built before timing (median ms per frame)";
    j["prepare_ms_per_frame"] = prepare_ms_;
    return j;
  }
  double prepare_ms_per_frame() const override { return prepare_ms_; }

 private:
  static std::string fmt_num(double v) {
    std::ostringstream os;
    os.precision(17);
    os << v;
    return os.str();
  }
  // The shift from Open3D's global voxel index to ours, when the grids coincide (Uniform: always,
  // offset 0).
  bool grid_offset(const ff::VolumeConfig& c, std::array<int64_t, 3>& offset) const {
    offset = {0, 0, 0};
    if (!scalable_) return true;
    for (int a = 0; a < 3; ++a) {
      const double g = -c.min_corner_m[a] / c.voxel_size_m;
      offset[a] = std::llround(g);
      if (std::abs(g - to_d(offset[a])) > 1e-6) return false;
    }
    return true;
  }
  void make_volume() {
    namespace integ = open3d::pipelines::integration;
    const ff::VolumeConfig& c = config_;
    if (c.dims[0] != c.dims[1] || c.dims[0] != c.dims[2]) throw std::runtime_error("Open3D peers need a cubic volume");
    if (scalable_) {
      volume_ = std::make_unique<integ::ScalableTSDFVolume>(c.voxel_size_m, c.truncation_distance_m,
                                                            integ::TSDFVolumeColorType::NoColor, kO3dUnitResolution,
                                                            kO3dDepthSamplingStride);
    } else {
      volume_ = std::make_unique<integ::UniformTSDFVolume>(c.voxel_size_m * to_d(c.dims[0]), static_cast<int>(c.dims[0]),
                                                           c.truncation_distance_m, integ::TSDFVolumeColorType::NoColor,
                                                           c.min_corner_m);
    }
  }
  std::shared_ptr<open3d::geometry::RGBDImage> make_image(size_t f, const ff::VolumeConfig& c,
                                                         std::vector<double>& prepare_ms) {
    const Frame& fr = w_.frames[f];
    std::vector<float> d = fr.peer_m;
    if (scalable_) {
      // Unbounded volume: drop the pixels whose surface point lies outside our cube grown by μ.
      const Eigen::Vector3d lo = c.min_corner_m - Eigen::Vector3d::Constant(c.truncation_distance_m);
      const Eigen::Vector3d hi = c.min_corner_m +
                                 Eigen::Vector3d(to_d(c.dims[0]), to_d(c.dims[1]), to_d(c.dims[2])) * c.voxel_size_m +
                                 Eigen::Vector3d::Constant(c.truncation_distance_m);
      for (int v = 0; v < w_.K.height; ++v) {
        for (int u = 0; u < w_.K.width; ++u) {
          float& z = d[static_cast<size_t>(v) * static_cast<size_t>(w_.K.width) + static_cast<size_t>(u)];
          if (z <= 0) continue;
          ++valid_pixels_;
          const Eigen::Vector3d p_C((u - w_.K.cx) / w_.K.fx * z, (v - w_.K.cy) / w_.K.fy * z, z);
          const Eigen::Vector3d p_W = fr.T_W_C.topLeftCorner<3, 3>() * p_C + fr.T_W_C.topRightCorner<3, 1>();
          if ((p_W.array() < lo.array()).any() || (p_W.array() > hi.array()).any()) {
            z = 0;
            ++cropped_pixels_;
          }
        }
      }
    }
    // What a caller hands Open3D: a colour image (unused with NoColor, but RGBDImage has one) and
    // a depth image in its units, made into an RGBDImage with depth_scale / depth_trunc.
    open3d::geometry::Image depth, color;
    depth.Prepare(w_.K.width, w_.K.height, 1, 4);
    color.Prepare(w_.K.width, w_.K.height, 3, 1);
    std::memcpy(depth.data_.data(), d.data(), d.size() * sizeof(float));
    const double t0 = now_ms();
    auto rgbd = open3d::geometry::RGBDImage::CreateFromColorAndDepth(color, depth, kO3dDepthScale, kO3dDepthTrunc_m,
                                                                     /*convert_rgb_to_intensity=*/false);
    prepare_ms.push_back(now_ms() - t0);
    if (!rgbd || rgbd->depth_.bytes_per_channel_ != 4) throw std::runtime_error("CreateFromColorAndDepth failed");
    return rgbd;
  }

  const Workload& w_;
  bool scalable_;
  int threads_;
  int o3d_threads_ = 0;
  ff::VolumeConfig config_;
  open3d::camera::PinholeCameraIntrinsic intr_;
  std::vector<Eigen::Matrix4d> extrinsics_;
  std::vector<std::shared_ptr<open3d::geometry::RGBDImage>> images_;
  std::unique_ptr<open3d::pipelines::integration::TSDFVolume> volume_;
  double prepare_ms_ = NAN;
  int64_t cropped_pixels_ = 0, valid_pixels_ = 0;
};
#endif

struct PeerSlot {
  std::string name;
  std::string status;  // "built" | "skipped: …"
  std::unique_ptr<Peer> peer;
};

std::vector<PeerSlot> make_peers(const Options& o, const Workload& w, int threads) {
  std::vector<PeerSlot> peers;
  auto add = [&](const char* name, bool built, const std::function<std::unique_ptr<Peer>()>& make,
                 const char* why_not_built = "") {
    PeerSlot slot;
    slot.name = name;
    if (!o.peers.count(name)) {
      slot.status = "skipped: not requested (--peers)";
    } else if (!built) {
      slot.status = std::string("skipped: not built (") + why_not_built + ")";
    } else {
      try {
        slot.peer = make();
        slot.status = "built";
      } catch (const std::exception& e) {
        slot.status = std::string("skipped: could not be set up: ") + e.what();
      }
    }
    peers.push_back(std::move(slot));
  };
  (void)w;
  (void)threads;
#if FORCEFIELD_HAVE_KINFU
  add(kPeerKinfu, true, [&] { return std::unique_ptr<Peer>(new KinfuPeer(w, threads)); });
#else
  add(kPeerKinfu, false, {}, FORCEFIELD_KINFU_NOT_BUILT);
#endif
#if FORCEFIELD_HAVE_OPEN3D
  add(kPeerO3dUniform, true, [&] { return std::unique_ptr<Peer>(new Open3dPeer(w, false, threads)); });
  add(kPeerO3dScalable, true, [&] { return std::unique_ptr<Peer>(new Open3dPeer(w, true, threads)); });
#else
  add(kPeerO3dUniform, false, {}, FORCEFIELD_OPEN3D_NOT_BUILT);
  add(kPeerO3dScalable, false, {}, FORCEFIELD_OPEN3D_NOT_BUILT);
#endif
  return peers;
}

// ---- markdown ----------------------------------------------------------------------------------
std::string fmt(double v, int precision) {
  if (!std::isfinite(v)) return "–";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", precision, v);
  return buf;
}
std::string fmt_ms(double v) { return fmt(v, v < 10 ? 2 : (v < 100 ? 1 : 0)); }
std::string pct(double fraction, int precision = 1) { return fmt(100.0 * fraction, precision) + " %"; }

const std::vector<std::string>& engine_order() {
  static const std::vector<std::string> order{kEngineOurs, kEngineCpu, kPeerKinfu, kPeerO3dUniform, kPeerO3dScalable};
  return order;
}

double jnum(const json& j, const char* key, double fallback = NAN) {
  return j.contains(key) && j[key].is_number() ? j[key].get<double>() : fallback;
}

// The conventions each peer was mapped to (bench.md's last section; docs/bench.md carries it).
const char* const kConventionsMarkdown =
    "## Conventions mapped\n\n"
    "Every engine fuses the same frames (same depth values, same poses) into the same N³ grid over the "
    "same 1.2 m cube; where a peer's API differs, this is how it was mapped.\n\n"
    "- **Pose:** ours takes T_W_C (camera → world). kinfu's cameraPose is camera → world too (a Matx44f "
    "of T_W_C). Open3D's extrinsic is world → camera: T_C_W = T_W_C⁻¹, inverted in double.\n"
    "- **Depth and its units:** float metres, invalid = 0 (non-finite, ≤ 0.1 m or > 3.0 m) for every "
    "engine. kinfu: a CV_32FC1 Mat with depthFactor 1 (its own depth type, so integrate converts "
    "nothing); truncateThreshold 3.0 m, which cuts nothing. Open3D: a 1-channel float Image in metres "
    "made into an RGBDImage with CreateFromColorAndDepth(dummy 640×480 3×8-bit colour, depth, "
    "depth_scale = 1, depth_trunc = 3.0 m + 1 ulp — it zeroes depth ≥ depth_trunc, so a 3.0 m pixel "
    "survives —, convert_rgb_to_intensity = false), volumes with TSDFVolumeColorType::NoColor.\n"
    "- **Truncation (μ = 0.15 m):** ours skips sdf < −μ and stores min(sdf, μ) in metres. Open3D "
    "sdf_trunc = μ: it integrates when sdf > −sdf_trunc and stores min(1, sdf/sdf_trunc) (compared × μ). "
    "kinfu truncDist = μ (it uses max(truncDist, 2.1 voxels), which is μ for N ≥ 17): it integrates "
    "when sdf ≥ −truncDist and stores min(1, sdf/truncDist) as int8. Only the sdf = −μ boundary "
    "differs.\n"
    "- **Voxel centres:** ours min_corner + s·(i + ½), x-major, z fastest. Open3D Uniform: origin = "
    "min_corner, length = N·s, resolution N; its voxel (x, y, z) has its centre at origin + s·(x + ½, "
    "y + ½, z + ½) in the same order: identical. Open3D Scalable (voxel_length s, "
    "volume_unit_resolution 16, depth_sampling_stride 4, its defaults) has no origin parameter: its "
    "blocks sit on a grid anchored at the world origin, global voxel g at s·(g + ½). That coincides "
    "with ours when min_corner/s is an integer vector; here min_corner/s = (−N/2, −N/2, −N/4), so for "
    "every N divisible by 4 (all sizes run by default and by --quick) our voxel i is its global voxel "
    "i − N·(½, ½, ¼). For other N the grids differ by a fraction of a voxel: its voxel check is then "
    "skipped (bench.json says so) and only its surface points are checked. kinfu 4.6's CPU "
    "integration samples voxel (i, j, k) at pose·(s·(i, j, k + 1)), so its volume pose is a "
    "translation to min_corner + s·(½, ½, −½); its fetchPointsNormals reports voxel (i, j, k) at "
    "pose·(s·(i + ½, j + ½, k + ½)), so the check moves those points by s·(−½, −½, +½) (both found "
    "from the per-axis offsets of its surface points).\n"
    "- **Projection and sdf:** ours: nearest pixel floor(u + ½), sdf = (d − z)·‖p_C‖/z along the ray "
    "through the voxel centre. Open3D: nearest pixel floor(u + ½) (a 0.0001 px margin at the image "
    "border), sdf = (d − z)·‖((u − cx)/fx, (v − cy)/fy, 1)‖ of the pixel (≤ 0.1 mm from ours at "
    "|sdf| ≤ μ). kinfu: bilinear depth of the four neighbouring pixels (all four valid), sdf = "
    "(d − z)·‖p_C‖/z of the voxel in its SIMD path (the x86-64 build), of the pixel in its scalar path.\n"
    "- **Merge and weights:** ours by scheme, no weight cap (max_weight 0). Open3D: running average, "
    "float weight + 1 per observation, no cap. kinfu: running average, uint8 weight + 1, capped at "
    "maxWeight = 254 (more than the frames fused, never reached). The peers have no other merge rule: "
    "they run in the average case of each size, and the ratios compare each of our schemes with that "
    "run.\n"
    "- **Extent:** Uniform and kinfu cover exactly the cube. Scalable is unbounded: it gets depth with "
    "the pixels whose back-projected point lies outside the cube grown by μ set to 0 (the fraction is "
    "in bench.json), so it allocates blocks for our region only; blocks it holds outside the cube are "
    "not compared, and voxels in its blocks that look through a zeroed pixel stay unobserved.\n"
    "- **Threads:** lavapipe LP_NUM_THREADS (default: all cores) = n; kinfu cv::setNumThreads(n) "
    "(Debian's OpenCV runs it on TBB); Open3D OMP_NUM_THREADS = n set in the process plus "
    "omp_set_num_threads(n) (the libgomp Open3D links): its 0.16 integration loops use "
    "num_threads(EstimateMaxThreads()), which is the physical core count unless OMP_NUM_THREADS is "
    "set, and omp_get_max_threads() when it is. Each engine's line above gives the count it reported "
    "back. Our CPU reference is single-threaded (a double-precision reference, not a tuned CPU "
    "engine).\n"
    "- **What a timed frame includes:** ours: validation, the depth upload into mapped memory, record, "
    "submit, fence wait (GPU timestamps separately). CPU reference: integrate(). kinfu: "
    "Volume::integrate() (the dense sweep; its depth is already CV_32F). Open3D Uniform: Integrate() "
    "(its per-call distance-multiplier image and the dense sweep). Open3D Scalable: Integrate() (the "
    "multiplier image, a point cloud of every 4th pixel, block lookup and allocation, the sweep of every "
    "touched 16³ block). Excluded for Open3D: the RGBDImage construction (timed separately, under "
    "Engines) and Scalable's crop. Every engine: a fresh volume, one untimed warm-up frame, a reset, "
    "then the timed frames; Open3D Uniform's reset is a new volume, because Open3D 0.16's "
    "UniformTSDFVolume::Reset() empties its voxel vector and a following Integrate would write past it.\n";

std::string write_markdown(const json& r) {
  std::ostringstream md;
  const json& dev = r["device"];
  md << "# forcefield fusion benchmark\n\n";
  md << "- **Date (UTC):** " << r["date_utc"].get<std::string>() << "\n";
  md << "- **Device:** " << dev["name"].get<std::string>() << " (" << dev["type"].get<std::string>() << "), driver "
     << dev["driver_name"].get<std::string>() << " " << dev["driver_info"].get<std::string>() << ", Vulkan "
     << dev["api_version"].get<std::string>() << "\n";
  md << "- **CPU:** " << r["machine"]["cpu_model"].get<std::string>() << ", " << r["machine"]["logical_cores"].get<int>()
     << " logical cores, " << fmt(jnum(r["machine"], "memory_total_bytes") / double(1ull << 30), 1) << " GiB\n";
  md << "- **Threads:** lavapipe/LP_NUM_THREADS and peers " << r["threads"]["workers"].get<int>()
     << "; CPU reference 1 (single-threaded)\n";
  auto load = [](const json& l) { return l.is_object() ? fmt(l["1_min"].get<double>(), 2) : std::string("?"); };
  md << "- **Load average (1 min):** " << load(r["machine"]["load_average_at_start"]) << " at start, "
     << load(r["machine"]["load_average_at_end"]) << " at end (other work on the machine skews the timings)\n";
  md << "- **Git:** " << r["git"]["revision"].get<std::string>() << (r["git"]["dirty"].get<bool>() ? " (dirty)" : "")
     << "\n";
  const json& lib = r["libraries"];
  md << "- **Libraries:** Vulkan headers " << lib["vulkan_headers"].get<std::string>() << ", Eigen "
     << lib["eigen"].get<std::string>() << ", OpenCV " << lib["opencv"].get<std::string>() << ", spdlog "
     << lib["spdlog"].get<std::string>() << ", Open3D " << lib["open3d"].get<std::string>() << ", "
     << lib["compiler"].get<std::string>() << "\n";
  md << "- **Command:** `" << r["command_line"].get<std::string>() << "`\n";
  md << "- **Frames:** " << r["options"]["frames"].get<int>() << " timed per case for ours, "
     << r["options"]["cpu_frames"].get<int>() << " for the CPU reference and peers; "
     << r["options"]["verify_frames"].get<int>() << " verification frames\n\n";

  md << "Workload (frozen): 640×480 depth of a table + a 5 cm × 10 cm cylinder + a 10 × 6 × 5 cm box "
        "(render_depth, D435 noise seed 1) from an orbit arc (radius 0.45 m, 0.30 m up, azimuth "
        "−165° + 5°·f); N³ voxels over a 1.2 m cube, μ = 0.15 m. All figures are medians over frames. "
        "Every figure, per frame, is in bench.json.\n\n";
  md << "Ours integrates in two passes: `cull.comp` classifies every 8³ block against a min/max depth "
        "pyramid of the frame (skip: outside the frustum, no valid depth, or more than μ behind the "
        "surface; free: wholly in the image, every footprint pixel valid and μ in front of it, so every "
        "voxel merges +μ without projecting; general: per-voxel projection) and appends every block it "
        "does not skip to a general or a free work list per slab; `integrate.comp` then runs once per "
        "list, specialised for it (on a CPU device as a few workgroups looping over the list, on a GPU "
        "as one workgroup per block through an indirect dispatch). Cases marked **compact16** store each voxel in "
        "4 bytes (int16 tsdf/μ, binary16 weight; `engine/include/forcefield/voxel_codec.h`) and are "
        "verified against the CPU reference run with the same rounding; the CPU reference is timed in "
        "the float32 cases only and the peers in the float32 average case.\n\n";

  const json& lim = r["limits"];
  md << "## Machine limits (measured in this run)\n\n";
  md << "| probe | GB/s | how |\n|---|---:|---|\n";
  md << "| host memcpy, 1 thread | " << fmt(lim["host_copy"]["single_thread_gb_per_s"].get<double>(), 2)
     << " | two " << lim["host_copy"]["array_bytes"].get<uint64_t>() / (1 << 20)
     << " MiB arrays, best of " << lim["host_copy"]["repeats"].get<int>() << ", read + written bytes |\n";
  md << "| host memcpy, " << lim["host_copy"]["all_threads"].get<int>() << " threads | "
     << fmt(lim["host_copy"]["all_threads_gb_per_s"].get<double>(), 2) << " | same, array split in equal parts |\n";
  md << "| Vulkan vkCmdCopyBuffer, device-local | " << fmt(jnum(lim["device_copy"], "gb_per_s"), 2) << " | "
     << lim["device_copy"]["buffer_bytes"].get<uint64_t>() / (1 << 20)
     << " MiB, GPU timestamps, best of " << lim["device_copy"]["repeats"].get<int>() << ", read + written bytes |\n\n";

  md << "## Verification (before timing)\n\n";
  md << "Every engine is verified on the first " << r["options"]["verify_frames"].get<int>()
     << " frames of the case before it is timed; one that fails is not timed and says so in every "
        "table below. One row per check.\n\n";
  md << "| size | scheme | engine | check | figure | pass |\n|---|---|---|---|---|---|\n";
  auto mm = [](const json& j, const char* key, int precision) {
    return j.contains(key) && j[key].is_number() ? fmt(j[key].get<double>() * 1e3, precision) : std::string("–");
  };
  for (const auto& c : r["cases"]) {
    const std::string size = std::to_string(c["size"].get<int>()) + "³";
    for (const std::string& name : engine_order()) {
      if (!c["engines"].contains(name)) continue;
      const json& e = c["engines"][name];
      auto row = [&](const std::string& check, const std::string& figure, bool passed) {
        md << "| " << size << " | " << c["scheme"].get<std::string>() << " | " << name << " | " << check << " | " << figure
           << " | " << (passed ? "yes" : "**NO — failed**") << " |\n";
      };
      if (!e.contains("verification")) {
        if (e.contains("status") && e["status"].get<std::string>().rfind("error", 0) == 0) {
          row("could not run", e["status"].get<std::string>(), false);
        }
        continue;
      }
      const json& v = e["verification"];
      if (v.contains("vs_cpu_reference")) {
        const json& a = v["vs_cpu_reference"];
        row("vs CPU reference, every voxel",
            pct(a["agree_fraction"].get<double>(), 3) + " agree (" + pct(a["agree_fraction_observed"].get<double>(), 2) +
                " of observed), max \\|Δ\\| " + fmt(a["max_abs_diff_m"].get<double>() * 1e3, 4) + " mm",
            v["passed"].get<bool>());
      } else if (v.contains("vs_analytic")) {
        const json& a = v["vs_analytic"];
        row("vs analytic scene",
            "sign " + pct(a["band_sign_agreement"].get<double>(), 2) + " (1 voxel ≤ \\|d\\| ≤ μ/2), median \\|error\\| " +
                fmt(a["near_surface_median_abs_error_m"].get<double>() * 1e3, 1) + " mm at \\|d\\| ≤ voxel/2",
            v["passed"].get<bool>());
      }
      if (v.contains("surface_points")) {
        const json& a = v["surface_points"];
        row("surface points vs analytic",
            std::to_string(a["points"].get<int64_t>()) + " points, median \\|d\\| " + mm(a, "median_abs_distance_m", 2) +
                " mm",
            a["passed"].get<bool>());
      }
      if (e.contains("grid_mapping") && !e["grid_mapping"]["voxel_centres_coincide"].get<bool>()) {
        md << "| " << size << " | " << c["scheme"].get<std::string>() << " | " << name
           << " | voxels vs CPU reference | not compared: its voxel centres do not coincide with ours at this size | – |\n";
      }
      if (v.contains("voxels_vs_cpu_reference")) {
        const json& a = v["voxels_vs_cpu_reference"];
        row("voxels vs CPU reference (" + std::to_string(a["stored_voxels_inside_cube"].get<int64_t>()) + " stored)",
            "agree: " + pct(a["agree_fraction_band"].get<double>(), 2) + " of \\|tsdf\\| < μ (median \\|Δ\\| " +
                mm(a, "median_abs_diff_band_m", 3) + " mm), " + pct(a["agree_fraction_same_weight"].get<double>(), 2) +
                " of same-weight, " + pct(a["agree_fraction_observed"].get<double>(), 2) + " of observed" +
                (a["sparse"].get<bool>() ? " (not judged: sparse)" : "") + "; coverage " +
                pct(a["coverage"].get<double>(), 2),
            a["passed"].get<bool>());
      }
    }
  }
  md << "\nA GPU voxel agrees when both volumes leave it unobserved, or both observe it with |Δtsdf| ≤ 0.1 mm "
        "and the same weight (relative 1e-4). Max |Δ| is over voxels both observe: the few whose centre "
        "projects within float rounding of a pixel border take the neighbouring pixel's depth, which "
        "differs by centimetres at depth edges. The analytic check's error near the surface is that of "
        "the projective distance (the far table is seen at a grazing angle), reported, not judged.\n\n"
        "Peers: their extracted surface points (kinfu fetchPointsNormals, Open3D ExtractPointCloud) must "
        "lie on the analytic surface (≥ 100 points, median |d| ≤ voxel/4; half a voxel between where a "
        "peer samples a voxel and where it reports it fails it, a self-consistently shifted grid does "
        "not). Open3D's voxels are also compared with the CPU reference's on our grid "
        "(average scheme, same frames), over the voxels the peer stores: a voxel agrees when both leave "
        "it unobserved, or both observe it with the same weight and |Δtsdf| ≤ 0.2 mm (Open3D stores sdf/μ; "
        "compared as metres). Pass: ≥ 98 % of the voxels with |tsdf| < μ agree (where a grid offset or a "
        "wrong pose shows; the clamped free space agrees anyway), ≥ 99 % of those both observed equally "
        "often, the peer observed ≥ 99 % of the reference's voxels with |tsdf| ≤ μ/2 (coverage: "
        "Scalable's blocks must hold the surface) and, for Uniform, ≥ 99 % of all voxels either "
        "observed. Scalable integrates each frame only into the blocks near that frame's surface "
        "points, so free-space voxels of a block a frame skips miss that observation: its "
        "all-observed figure is reported, not judged. kinfu exposes no voxels, so only its surface "
        "points are checked.\n\n";

  md << "## Integration throughput\n\n";
  md << "ms/frame: GPU = timestamps around the dispatches, wall = host submit → completion of one "
        "integrate call. Throughput and bandwidth use GPU time for ours, wall time otherwise. Touched "
        "= voxels a frame changes. Effective GB/s = touched × bytes per touched voxel + the depth "
        "image, per second (see below). Open3D Scalable runs one OpenMP parallel region per touched 16³ "
        "block (hundreds to thousands per frame), so when other work shares the cores its frames spread "
        "over orders of magnitude (min–max); the medians below are what the ratios use.\n\n";
  md << "| size | scheme | engine | ms/frame GPU | ms/frame wall | wall min–max | Gvox/s (volume) | Gvox/s (touched) | "
        "touched | eff. GB/s | of device copy | of host copy 1 thr | of host copy all thr |\n";
  md << "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& c : r["cases"]) {
    const std::string size = std::to_string(c["size"].get<int>()) + "³";
    for (const std::string& name : engine_order()) {
      if (!c["engines"].contains(name) || !c["engines"][name].contains("metrics")) continue;
      const json& m = c["engines"][name]["metrics"];
      const double gpu = m["ms_per_frame_gpu"].is_object() ? m["ms_per_frame_gpu"]["median"].get<double>() : NAN;
      md << "| " << size << " | " << c["scheme"].get<std::string>() << " | " << name << " | " << fmt_ms(gpu) << " | "
         << fmt_ms(m["ms_per_frame_wall"]["median"].get<double>()) << " | "
         << fmt_ms(m["ms_per_frame_wall"]["min"].get<double>()) << "–" << fmt_ms(m["ms_per_frame_wall"]["max"].get<double>())
         << " | " << fmt(jnum(m, "volume_gvoxels_per_s"), 3)
         << " | " << fmt(jnum(m, "touched_gvoxels_per_s"), 3) << " | " << pct(jnum(m, "touched_fraction")) << " | "
         << fmt(jnum(m, "effective_gb_per_s"), 2) << " | " << pct(jnum(m, "fraction_of_device_copy")) << " | "
         << pct(jnum(m, "fraction_of_host_copy_1_thread")) << " | " << pct(jnum(m, "fraction_of_host_copy_all_threads"))
         << " |\n";
    }
  }
  md << "\n";

  // Ratios: peer wall ms / our wall ms (> 1: ours is faster), each of our schemes against each
  // peer's average run of the same size (the peers have no other merge rule), and against the
  // fastest verified peer of that size.
  const std::vector<std::string> peer_names{kPeerKinfu, kPeerO3dUniform, kPeerO3dScalable};
  auto wall_of = [](const json& c, const std::string& name) -> double {
    if (!c["engines"].contains(name)) return NAN;
    const json& e = c["engines"][name];
    return e.contains("metrics") ? e["metrics"]["ms_per_frame_wall"]["median"].get<double>() : NAN;
  };
  // The case a peer ran in for case c: the average case of the same size.
  auto peer_case = [&](const json& c) -> const json* {
    for (const auto& c2 : r["cases"]) {
      if (c2["size"] == c["size"] && c2["scheme"] == "average") return &c2;
    }
    return nullptr;
  };
  // Why a peer has no time in case c (short, for a table cell).
  auto why_not = [&](const json* pc, const std::string& name) -> std::string {
    if (!pc || !(*pc)["engines"].contains(name)) return "–";
    const json& e = (*pc)["engines"][name];
    const std::string st = e.contains("status") ? e["status"].get<std::string>() : "";
    if (e.contains("verification") && !e["verification"]["passed"].get<bool>()) return "**failed verification**";
    if (st.rfind("error", 0) == 0) return "**error**";
    if (st.find("not built") != std::string::npos) return "not built";
    if (st.find("not requested") != std::string::npos) return "not run";
    return "–";
  };
  md << "## What the block culling buys\n\n"
     << "Blocks of 8³ voxels as `cull.comp` classified the last timed frame, and ours on the first "
     << r["options"]["cpu_frames"].get<int>()
     << " frames again with culling off (`ProjectiveIntegrator::set_block_culling(false)`: every block is listed as "
        "general and every voxel takes the per-voxel path; the volume is bit-identical). Wall ms/frame, medians.\n\n";
  md << "| size | scheme | skipped | free space | general | ms/frame culled | ms/frame culling off | speed-up |\n"
     << "|---|---|---:|---:|---:|---:|---:|---:|\n";
  for (const json& c : r["cases"]) {
    const json& e = c["engines"][kEngineOurs];
    if (!e.contains("culling") || !e.contains("metrics")) continue;
    const json& cu = e["culling"];
    const double on = e["metrics"]["ms_per_frame_wall"]["median"].get<double>();
    md << "| " << c["size"].get<int>() << "³ | " << c["scheme"].get<std::string>() << " | ";
    if (cu.contains("blocks_last_frame")) {
      const json& b = cu["blocks_last_frame"];
      md << pct(b["skipped_fraction"].get<double>()) << " | " << pct(b["free_space_fraction"].get<double>()) << " | "
         << pct(b["general_fraction"].get<double>()) << " | ";
    } else {
      md << "– | – | – | ";
    }
    md << fmt_ms(on) << " | ";
    if (cu.contains("unculled_ms_per_frame_wall")) {
      const double off = cu["unculled_ms_per_frame_wall"]["median"].get<double>();
      md << fmt_ms(off) << " | " << fmt(off / on, 2) << "× |\n";
    } else {
      md << "– | – |\n";
    }
  }
  md << "\n";

  md << "## Ours vs each peer\n\n";
  md << "Host wall ms/frame for every engine (the same clock for all: submit → completion for ours); "
        "ratio = peer ÷ ours, so > 1 means ours is faster. The peers only have the running average "
        "(weight 1 per observation), so each of our schemes is compared with each peer's one run at the "
        "same size (its average case), and with the fastest verified peer of that size. The CPU reference "
        "is ours (double precision, single-threaded), listed last for scale, scheme for scheme.\n\n";
  md << "| size | scheme | ours (ms) |";
  for (const auto& p : peer_names) md << " " << p << " (ms) | ratio |";
  md << " fastest peer | (ms) | ratio | cpu-reference (ms) | ratio |\n|---|---|---:|";
  for (size_t i = 0; i < peer_names.size(); ++i) md << "---:|---:|";
  md << "---|---:|---:|---:|---:|\n";
  auto ratio = [](double peer, double ours) {
    return std::isfinite(peer) && std::isfinite(ours) ? fmt(peer / ours, 2) + "×" : std::string("–");
  };
  for (const auto& c : r["cases"]) {
    const double ours = wall_of(c, kEngineOurs);
    const json* pc = peer_case(c);
    md << "| " << c["size"].get<int>() << "³ | " << c["scheme"].get<std::string>() << " | " << fmt_ms(ours) << " |";
    double best = NAN;
    std::string best_name = "–";
    for (const auto& p : peer_names) {
      const double t = pc ? wall_of(*pc, p) : NAN;
      if (std::isfinite(t)) {
        md << " " << fmt_ms(t) << " | " << ratio(t, ours) << " |";
        if (!std::isfinite(best) || t < best) {
          best = t;
          best_name = p;
        }
      } else {
        md << " " << why_not(pc, p) << " | – |";
      }
    }
    const double cpu = wall_of(c, kEngineCpu);
    md << " " << best_name << " | " << fmt_ms(best) << " | " << ratio(best, ours) << " | " << fmt_ms(cpu) << " | "
       << ratio(cpu, ours) << " |\n";
  }
  md << "\n";

  md << "## Engines\n\n";
  for (const std::string& name : engine_order()) {
    if (!r["engines"].contains(name)) continue;
    md << "- **" << name << "**: " << r["engines"][name].get<std::string>() << "\n";
    // What its timed call includes, and what was built before timing (from its first run).
    for (const auto& c : r["cases"]) {
      if (!c["engines"].contains(name) || !c["engines"][name].contains("timed_call")) continue;
      const json& e = c["engines"][name];
      md << "  - timed: " << e["timed_call"].get<std::string>() << "\n";
      if (e.contains("grid_mapping") && e["grid_mapping"].contains("rgbd_image")) {
        md << "  - excluded: " << e["grid_mapping"]["rgbd_image"].get<std::string>() << ":";
        for (const auto& c2 : r["cases"]) {
          if (c2["engines"].contains(name) && c2["engines"][name].contains("excluded_prepare_ms_per_frame")) {
            md << " " << fmt(c2["engines"][name]["excluded_prepare_ms_per_frame"].get<double>(), 2) << " ms/frame at "
               << c2["size"].get<int>() << "³;";
          }
        }
        md << " not in its time\n";
      }
      break;
    }
  }
  md << "\n";

  md << "## Bytes model\n\n"
        "Effective bytes per frame = touched voxels × bytes per touched voxel + 640·480·4 B (one read of "
        "the depth image). Bytes per touched voxel (read + written): forcefield-gpu 8 + 8 (float tsdf, "
        "weight); cpu-reference 16 + 16 (double, double); opencv-kinfu 2 + 2 (int8 tsdf, uint8 weight); "
        "Open3D 8 + 8 (float tsdf_, weight_; its TSDFVoxel is 48 B with the unused colour and grid index, "
        "and whole cache lines move, which the model ignores). Voxels that are visited but not changed "
        "cost nothing in the model (depth reads hit the cache). Touched fraction: voxels whose weight "
        "changed between two readbacks around one frame (the last verification frame), measured on each "
        "engine's own volume for ours, the CPU reference and Open3D; kinfu (no voxel access) uses the CPU "
        "reference's figure. The fraction of a limit is effective GB/s ÷ that limit's GB/s, both counting "
        "bytes read plus bytes written.\n\n";
  md << kConventionsMarkdown;
  return md.str();
}

// ---- the cases ---------------------------------------------------------------------------------
// One case = one volume configuration every engine runs. A new dimension (say, the voxel storage
// format) is one more field here and one more loop in make_cases(); the case loop, the JSON and
// the tables read the fields through CaseSpec.
struct CaseSpec {
  int64_t size = 0;
  ff::MergeScheme scheme = ff::MergeScheme::kAverage;
  ff::VoxelStorage storage = ff::VoxelStorage::kFloat32;

  bool compact() const { return storage == ff::VoxelStorage::kCompact16; }
  ff::VolumeConfig config() const {
    ff::VolumeConfig c = make_config(size, scheme);
    c.storage = storage;
    return c;
  }
  // "average" or "average compact16": the scheme column of every table.
  std::string label() const { return std::string(ff::to_string(scheme)) + (compact() ? " compact16" : ""); }
  std::string tag() const { return std::to_string(size) + "^3 " + label(); }
  // The peers only have the running average (weight 1 per observation): they run in the float32
  // average case of each size, and the tables compare every case of ours with that run.
  bool peers_run() const { return scheme == ff::MergeScheme::kAverage && !compact(); }
  // The CPU reference is timed once per scheme (its own storage is double either way).
  bool cpu_timed() const { return !compact(); }
  // Bytes a touched voxel moves on the device: read + write of 8 (float32) or 4 (compact16).
  double device_bytes_per_touched_voxel() const { return compact() ? 8.0 : 16.0; }
  // Compact voxels round the weight to binary16 on both sides; float vs double merging may land
  // on either side of a rounding boundary (one ulp, 2^-10 relative).
  double weight_rel_tolerance() const { return compact() ? 0x1p-10 : kAgreeWeightRelTolerance; }
  void describe(json& c) const {
    c["size"] = size;
    c["scheme"] = label();
    c["merge"] = ff::to_string(scheme);
    c["storage"] = ff::to_string(storage);
  }
};

std::vector<CaseSpec> make_cases(const Options& o) {
  std::vector<CaseSpec> cases;
  for (const int64_t n : o.sizes) {
    for (const ff::VoxelStorage storage : o.storages) {
      for (const ff::MergeScheme scheme : {ff::MergeScheme::kAverage, ff::MergeScheme::kMinimum, ff::MergeScheme::kExp}) {
        cases.push_back(CaseSpec{n, scheme, storage});
      }
    }
  }
  return cases;
}

// One peer in one case: verification on V frames (surface points vs the analytic scene, and its
// voxels vs the CPU reference's `ref` where its grid coincides with ours), its own touched
// fraction where it exposes voxels, then — only if verified — a fresh volume, one untimed warm-up
// frame, a reset, and the timed frames.
struct PeerOutcome {
  bool verified = false;
  bool error = false;
};

PeerOutcome run_peer_case(Peer& peer, const std::string& name, const ff::VolumeConfig& config, const std::string& tag,
                          int V, int timed_frames, const Workload& w, const ff::VolumeData& ref, double cpu_touched,
                          const Limits& lim, json& pe) {
  PeerOutcome out;
  try {
    progress("%s: %s verification (%d frames)", tag.c_str(), name.c_str(), V);
    peer.create(config);
    pe["grid_mapping"] = peer.grid_mapping(config);
    pe["timed_call"] = peer.timed_call();
    for (int f = 0; f + 1 < V; ++f) peer.integrate(size_t(f));
    PeerVoxels vox;
    std::vector<float> before;
    const bool has_voxels = peer.read_voxels(config, vox);
    if (has_voxels) before = std::move(vox.data.weight);
    vox = PeerVoxels{};  // at 512³ every copy is 0.5–1 GiB next to the peer's own volume
    peer.integrate(size_t(V - 1));
    json v;
    v["frames"] = V;
    bool surface_ok = false, voxels_ok = true;
    v["surface_points"] = surface_points_check(peer.surface_points(), w.scene, config.voxel_size_m, surface_ok);
    double touched = cpu_touched;
    std::string touched_source = "the CPU reference's measured fraction (same frame)";
    if (has_voxels && peer.read_voxels(config, vox)) {
      v["voxels_vs_cpu_reference"] = peer_voxel_check(vox, ref, config, voxels_ok);
      touched = to_d(count_changed(before, vox.data.weight)) / to_d(config.voxel_count());
      touched_source = "measured: weight changes of its own voxels around the last verification frame";
      v["touched_fraction_last_frame"] = touched;
    }
    before = {};
    vox = PeerVoxels{};
    out.verified = surface_ok && voxels_ok;
    v["passed"] = out.verified;
    pe["verification"] = v;
    progress("%s: %s %s (surface %s%s)", tag.c_str(), name.c_str(), out.verified ? "verified" : "FAILED",
             surface_ok ? "ok" : "FAILED", has_voxels ? (voxels_ok ? ", voxels ok" : ", voxels FAILED") : "");
    if (out.verified) {
      peer.reset();
      peer.integrate(0);  // warm-up, untimed
      peer.reset();
      std::vector<double> wall, gms;
      time_frames(tag + " " + name, timed_frames, [&](size_t f) { peer.integrate(f); }, [] { return -1.0; }, wall, gms);
      pe["metrics"] = metrics(wall, {}, config.voxel_count(), touched, touched_source, peer.bytes_per_touched_voxel(), lim);
      pe["frames_timed"] = timed_frames;
      if (std::isfinite(peer.prepare_ms_per_frame())) pe["excluded_prepare_ms_per_frame"] = peer.prepare_ms_per_frame();
    } else {
      pe["status"] = "not timed: verification failed";
    }
  } catch (const std::exception& e) {
    pe["status"] = std::string("error: ") + e.what();
    progress("%s: %s error: %s", tag.c_str(), name.c_str(), e.what());
    out.error = true;  // a built peer that cannot run is a bug in this file
  }
  peer.destroy();
  return out;
}

// ================================================================================================
int run(const Options& o) {
  const int threads = worker_threads();
  progress("forcefield bench_fusion: sizes %s, %d frames (%d for CPU engines), out %s%s", [&] {
    std::string s;
    for (auto n : o.sizes) {
      if (!s.empty()) s += ',';
      s += std::to_string(n);
    }
    return s;
  }().c_str(), o.frames, o.cpu_frames, o.out_dir.string().c_str(), o.quick ? " (quick)" : "");
  std::filesystem::create_directories(o.out_dir);

  json r;
  r["schema"] = "forcefield.bench_fusion/1";
  r["date_utc"] = utc_now_iso8601();
  r["command_line"] = o.command_line;
  {
    const std::string dir = FORCEFIELD_SOURCE_DIR;
    const std::string rev = run_command("git -C '" + dir + "' rev-parse HEAD 2>/dev/null");
    r["git"]["revision"] = rev.empty() ? "unknown" : rev;
    r["git"]["dirty"] = !run_command("git -C '" + dir + "' status --porcelain --untracked-files=no 2>/dev/null").empty();
  }
  r["machine"]["cpu_model"] = cpu_model();
  r["machine"]["logical_cores"] = cpuinfo_processors();
  r["machine"]["hardware_concurrency"] = std::thread::hardware_concurrency();
  r["machine"]["memory_total_bytes"] = memory_total_bytes();
  r["machine"]["load_average_at_start"] = load_average();
  r["threads"]["workers"] = threads;
  r["threads"]["LP_NUM_THREADS"] = std::getenv("LP_NUM_THREADS") ? std::getenv("LP_NUM_THREADS") : "";
  r["threads"]["cpu_reference"] = 1;
  {
    json& lib = r["libraries"];
    lib["vulkan_headers"] = std::to_string(VK_API_VERSION_MAJOR(VK_HEADER_VERSION_COMPLETE)) + "." +
                            std::to_string(VK_API_VERSION_MINOR(VK_HEADER_VERSION_COMPLETE)) + "." +
                            std::to_string(VK_HEADER_VERSION);
    lib["eigen"] = std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "." +
                   std::to_string(EIGEN_MINOR_VERSION);
    lib["opencv"] = CV_VERSION;
    lib["spdlog"] = std::to_string(SPDLOG_VER_MAJOR) + "." + std::to_string(SPDLOG_VER_MINOR) + "." +
                    std::to_string(SPDLOG_VER_PATCH);
    lib["nlohmann_json"] = std::to_string(NLOHMANN_JSON_VERSION_MAJOR) + "." +
                           std::to_string(NLOHMANN_JSON_VERSION_MINOR) + "." +
                           std::to_string(NLOHMANN_JSON_VERSION_PATCH);
#if FORCEFIELD_HAVE_OPEN3D && defined(OPEN3D_VERSION)
    lib["open3d"] = OPEN3D_VERSION;
#else
    lib["open3d"] = FORCEFIELD_HAVE_OPEN3D ? "built (version unknown)" : "not built";
#endif
    lib["opencv_kinfu"] = FORCEFIELD_HAVE_KINFU ? "built" : "not built";
#ifdef __clang__
    lib["compiler"] = std::string("clang ") + __clang_version__;
#else
    lib["compiler"] = std::string("gcc ") + __VERSION__;
#endif
  }
  r["options"] = {{"quick", o.quick}, {"sizes", o.sizes}, {"frames", o.frames}, {"cpu_frames", o.cpu_frames},
                  {"verify_frames", std::min(o.frames, kVerifyFrames)}, {"device", o.device},
                  {"validate", o.validate}};
  r["workload"] = {
      {"image_px", {workload::kWidth_px, workload::kHeight_px}},
      {"intrinsics_px", {{"fx", workload::kFocal_px}, {"fy", workload::kFocal_px}, {"cx", workload::kCx_px}, {"cy", workload::kCy_px}}},
      {"depth_range_m", {workload::kMinDepth_m, workload::kMaxDepth_m}},
      {"scene", "table plane z=0 (solid below); cylinder r=0.025 m h=0.10 m at the origin; box 0.10x0.06x0.05 m at "
                "(0.12, 0.06, 0.025) m, yaw 30 deg"},
      {"noise", "apply_d435_noise, default D435NoiseParams, seed 1, frame index f"},
      {"orbit", "center (0,0,0.05) m, radius 0.45 m, height 0.30 m, azimuth -165 + 5*f deg, looking at the center"},
      {"volume_edge_m", workload::kVolumeEdge_m},
      {"min_corner_m", {workload::kMinCorner_m[0], workload::kMinCorner_m[1], workload::kMinCorner_m[2]}},
      {"truncation_m", workload::kTruncation_m},
      {"exp_n", workload::kExpN},
      {"max_weight", 0.0}};

  // ---- the device ----------------------------------------------------------------------------
  ff::EngineOptions eo;
  eo.device_substring = o.device;
  eo.enable_validation = o.validate;
  ff::Engine engine(eo);
  const ff::DeviceInfo& di = engine.device();
  r["device"] = {{"name", di.name}, {"type", ff::to_string(di.type)}, {"driver_name", di.driver_name},
                 {"driver_info", di.driver_info}, {"api_version", di.api_version},
                 {"timestamps", di.limits.timestamps}, {"timestamp_period_ns", di.limits.timestamp_period_ns},
                 {"max_storage_buffer_range_bytes", di.limits.max_storage_buffer_range},
                 {"device_local_heap_bytes", di.limits.device_local_heap_bytes},
                 {"validation", engine.validation_enabled()}};
  progress("device: %s (%s), %s %s", di.name.c_str(), ff::to_string(di.type), di.driver_name.c_str(), di.driver_info.c_str());

  // ---- limits --------------------------------------------------------------------------------
  Limits lim;
  {
    const uint64_t host_bytes = o.quick ? kQuickHostCopyBytes : kHostCopyBytes;
    progress("limits: host memcpy of 2 x %llu MiB, 1 and %d threads", (unsigned long long)(host_bytes >> 20), threads);
    json host = measure_host_copy(host_bytes, kCopyRepeats, threads);
    lim.host_copy_1t_gbps = host["single_thread_gb_per_s"].get<double>();
    lim.host_copy_all_gbps = host["all_threads_gb_per_s"].get<double>();
    progress("limits: host copy %.2f GB/s (1 thread), %.2f GB/s (%d threads)", lim.host_copy_1t_gbps,
             lim.host_copy_all_gbps, threads);
    r["limits"]["host_copy"] = host;
    uint64_t dev_bytes = o.quick ? kQuickDeviceCopyBytes : kDeviceCopyBytes;
    json dev;
    dev["buffer_bytes"] = dev_bytes;
    dev["repeats"] = kCopyRepeats;
    dev["method"] = di.limits.timestamps
                        ? "vkCmdCopyBuffer device-local -> device-local, GPU timestamps, best of repeats, (read + written) bytes/s"
                        : "vkCmdCopyBuffer device-local -> device-local, host wall submit->fence, best of repeats";
    try {
      lim.device_copy_gbps = ff::measure_device_copy_bandwidth_gbps(engine, dev_bytes, kCopyRepeats);
      dev["gb_per_s"] = lim.device_copy_gbps;
      progress("limits: device copy %.2f GB/s", lim.device_copy_gbps);
    } catch (const ff::Error& e) {
      dev["gb_per_s"] = nullptr;
      dev["error"] = e.what();
      progress("limits: device copy failed: %s", e.what());
    }
    r["limits"]["device_copy"] = dev;
  }

  // ---- the workload --------------------------------------------------------------------------
  const Workload w = make_workload(o.frames);
  const int V = std::min(o.frames, kVerifyFrames);
  auto peers = make_peers(o, w, threads);
  r["engines"][kEngineOurs] = "TsdfVolume on " + di.name + " (" + std::string(ff::to_string(di.type)) + ")";
  r["engines"][kEngineCpu] = "built: CpuTsdfVolume, double precision, single-threaded (a reference, not a tuned engine)";
  for (const auto& p : peers) {
    r["engines"][p.name] = p.peer ? "built: " + p.peer->description() : p.status;
    progress("peer %s: %s", p.name.c_str(), r["engines"][p.name].get<std::string>().c_str());
  }

  bool all_verified = true, peer_errors = false;
  r["cases"] = json::array();
  for (const CaseSpec& cs : make_cases(o)) {
    {
      const ff::VolumeConfig config = cs.config();
      const std::string tag = cs.tag();
      json c;
      cs.describe(c);
      c["voxels"] = config.voxel_count();
      c["voxel_size_m"] = config.voxel_size_m;
      json& engines = c["engines"];

      // 1. CPU reference: verification on V frames (vs the analytic scene), touched fraction.
      ff::VolumeData ref;
      double cpu_touched = 0;
      bool cpu_ok = false;
      {
        progress("%s: cpu-reference verification (%d frames)", tag.c_str(), V);
        ff::CpuTsdfVolume cpu(config);
        const ff::CpuProjectiveIntegrator cpu_twin;
        for (int f = 0; f + 1 < V; ++f) cpu_twin.integrate(cpu, w.frames[size_t(f)].depth, w.K, w.frames[size_t(f)].T_W_C, w.params);
        std::vector<float> before = V > 1 ? cpu.read_all().weight : std::vector<float>(size_t(config.voxel_count()), 0.0f);
        cpu_twin.integrate(cpu, w.frames[size_t(V - 1)].depth, w.K, w.frames[size_t(V - 1)].T_W_C, w.params);
        ref = cpu.read_all();
        cpu_touched = to_d(count_changed(before, ref.weight)) / to_d(config.voxel_count());
        json v;
        v["frames"] = V;
        v["vs_analytic"] = analytic_check(ref, config, w.scene, cpu_ok);
        v["touched_fraction_last_frame"] = cpu_touched;
        v["passed"] = cpu_ok;
        engines[kEngineCpu]["verification"] = v;
        progress("%s: cpu-reference %s (sign agreement %.2f %%, touched %.2f %%)", tag.c_str(), cpu_ok ? "verified" : "FAILED",
                 100 * v["vs_analytic"]["band_sign_agreement"].get<double>(), 100 * cpu_touched);
      }
      all_verified = all_verified && cpu_ok;

      // 2. Ours on the GPU: verification (vs the CPU reference volume), then timing.
      {
        progress("%s: forcefield-gpu verification (%d frames)", tag.c_str(), V);
        ff::TsdfVolume gpu(engine, config);
        ff::ProjectiveIntegrator gpu_integrator(engine, gpu);
        for (int f = 0; f + 1 < V; ++f) gpu_integrator.integrate(gpu, w.frames[size_t(f)].depth, w.K, w.frames[size_t(f)].T_W_C, w.params);
        std::vector<float> before = V > 1 ? gpu.read_all().weight : std::vector<float>(size_t(config.voxel_count()), 0.0f);
        gpu_integrator.integrate(gpu, w.frames[size_t(V - 1)].depth, w.K, w.frames[size_t(V - 1)].T_W_C, w.params);
        ff::VolumeData after = gpu.read_all();
        const double touched = to_d(count_changed(before, after.weight)) / to_d(config.voxel_count());
        before.clear();
        before.shrink_to_fit();
        const Agreement a = compare_volumes(after, ref, cs.weight_rel_tolerance());
        bool analytic_ok = false;
        json v;
        v["frames"] = V;
        v["vs_cpu_reference"] = {
            {"voxels", a.voxels},
            {"agree", a.agree},
            {"agree_fraction", to_d(a.agree) / to_d(a.voxels)},
            {"observed_either", a.observed_either},
            {"agree_fraction_observed", a.observed_either ? to_d(a.agree_observed) / to_d(a.observed_either) : 1.0},
            {"max_abs_diff_m", a.max_abs_diff_m},
            {"tolerance_m", kAgreeToleranceM},
            {"weight_rel_tolerance", cs.weight_rel_tolerance()},
            {"criteria", "agree_fraction >= 0.998 over every voxel of the volume"}};
        v["vs_analytic"] = analytic_check(after, config, w.scene, analytic_ok);  // informational
        after = ff::VolumeData{};
        v["touched_fraction_last_frame"] = touched;
        v["touched_fraction_method"] = "voxels whose weight changed between readbacks before and after the last verification frame";
        const bool ok = to_d(a.agree) >= kMinAgreeFraction * to_d(a.voxels);
        v["passed"] = ok;
        engines[kEngineOurs]["verification"] = v;
        progress("%s: forcefield-gpu %s (%.4f %% of voxels agree, %.3f %% of observed; touched %.2f %%)", tag.c_str(),
                 ok ? "verified" : "FAILED", 100 * to_d(a.agree) / to_d(a.voxels),
                 a.observed_either ? 100 * to_d(a.agree_observed) / to_d(a.observed_either) : 100.0, 100 * touched);
        all_verified = all_verified && ok;
        if (ok) {
          gpu.reset();
          gpu_integrator.integrate(gpu, w.frames[0].depth, w.K, w.frames[0].T_W_C, w.params);  // warm-up, untimed
          gpu.reset();
          std::vector<double> wall, gms;
          time_frames(tag + " forcefield-gpu", o.frames,
                      [&](size_t f) { gpu_integrator.integrate(gpu, w.frames[f].depth, w.K, w.frames[f].T_W_C, w.params); },
                      [&] { return gpu_integrator.last_integration_gpu_ms(); }, wall, gms);
          engines[kEngineOurs]["metrics"] =
              metrics(wall, gms, config.voxel_count(), touched, "measured: weight changes between GPU readbacks",
                      cs.device_bytes_per_touched_voxel(), lim);
          engines[kEngineOurs]["frames_timed"] = o.frames;
          {  // What the block culling buys: how it classified the last frame, and the same frames
             // with culling off (bit-identical results, IntegrationTest.BlockCulling*).
            const auto stats = gpu_integrator.last_block_stats();
            json cull;
            if (stats.available) {
              const double blocks = to_d(stats.skipped + stats.free_space + stats.general);
              cull["blocks_last_frame"] = {{"skipped", stats.skipped}, {"free_space", stats.free_space},
                                           {"general", stats.general},
                                           {"skipped_fraction", to_d(stats.skipped) / blocks},
                                           {"free_space_fraction", to_d(stats.free_space) / blocks},
                                           {"general_fraction", to_d(stats.general) / blocks}};
            }
            if (!cs.compact()) {
              gpu.reset();
              gpu_integrator.set_block_culling(false);
              std::vector<double> wall_off, gms_off;
              time_frames(tag + " forcefield-gpu, culling off", o.cpu_frames,
                          [&](size_t f) { gpu_integrator.integrate(gpu, w.frames[f].depth, w.K, w.frames[f].T_W_C, w.params); },
                          [&] { return gpu_integrator.last_integration_gpu_ms(); }, wall_off, gms_off);
              gpu_integrator.set_block_culling(true);
              cull["unculled_frames_timed"] = o.cpu_frames;
              cull["unculled_ms_per_frame_wall"] = summary(wall_off);
              if (!gms_off.empty()) cull["unculled_ms_per_frame_gpu"] = summary(gms_off);
            }
            engines[kEngineOurs]["culling"] = cull;
          }
        } else {
          engines[kEngineOurs]["status"] = "not timed: verification failed";
        }
      }

      // 3. CPU reference timing (ref, its verification volume, stays for the peers' voxel check).
      if (cpu_ok && !cs.cpu_timed()) {
        engines[kEngineCpu]["status"] = "verified, not timed: timed in the float32 case of this scheme";
      } else if (cpu_ok) {
        ff::CpuTsdfVolume cpu(config);
        const ff::CpuProjectiveIntegrator cpu_twin;
        std::vector<double> wall, gms;
        time_frames(tag + " cpu-reference", o.cpu_frames,
                    [&](size_t f) { cpu_twin.integrate(cpu, w.frames[f].depth, w.K, w.frames[f].T_W_C, w.params); },
                    [] { return -1.0; }, wall, gms);
        engines[kEngineCpu]["metrics"] =
            metrics(wall, {}, config.voxel_count(), cpu_touched, "measured: weight changes on the CPU reference volume", 32.0, lim);
        engines[kEngineCpu]["frames_timed"] = o.cpu_frames;
      } else {
        engines[kEngineCpu]["status"] = "not timed: verification failed";
      }

      // 4. Peers (the running average only).
      for (auto& slot : peers) {
        if (!slot.peer) continue;
        if (!cs.peers_run()) {
          engines[slot.name]["status"] = "skipped: only the running average is available (see the average case)";
          continue;
        }
        const PeerOutcome po = run_peer_case(*slot.peer, slot.name, config, tag, V, o.cpu_frames, w, ref, cpu_touched, lim,
                                             engines[slot.name]);
        all_verified = all_verified && (po.verified || po.error);
        peer_errors = peer_errors || po.error;
      }
      ref = ff::VolumeData{};
      for (const auto& slot : peers) {
        if (!slot.peer) engines[slot.name]["status"] = slot.status;
      }
      r["cases"].push_back(c);
    }
  }

  r["machine"]["load_average_at_end"] = load_average();
  r["verification_passed"] = all_verified;
  r["peer_errors"] = peer_errors;
  r["validation_messages"] = engine.validation_messages();
  const bool validation_clean = engine.validation_message_count() == 0;

  const auto json_path = o.out_dir / "bench.json";
  const auto md_path = o.out_dir / "bench.md";
  {
    std::ofstream out(json_path);
    out << r.dump(2) << "\n";
    if (!out) throw ff::Error(ff::ErrorCode::kIo, "could not write " + json_path.string());
  }
  {
    std::ofstream out(md_path);
    out << write_markdown(r);
    if (!out) throw ff::Error(ff::ErrorCode::kIo, "could not write " + md_path.string());
  }
  progress("wrote %s and %s", json_path.string().c_str(), md_path.string().c_str());
  if (!all_verified) progress("FAILED: a volume did not pass its verification (see bench.md)");
  if (peer_errors) progress("FAILED: a built peer raised an error (see bench.json)");
  if (!validation_clean) {
    for (const auto& m : engine.validation_messages()) std::fprintf(stderr, "validation: %s\n", m.c_str());
    progress("FAILED: %zu Vulkan validation messages", engine.validation_message_count());
  }
  return all_verified && validation_clean && !peer_errors ? 0 : 1;
}

// --render-from: bench.md from a bench.json (the tables and text of this build, the figures of
// that run).
int render_only(const Options& o) {
  std::ifstream in(o.render_from);
  if (!in) throw ff::Error(ff::ErrorCode::kIo, "could not read " + o.render_from.string());
  const json r = json::parse(in);
  std::filesystem::create_directories(o.out_dir);
  const auto md_path = o.out_dir / "bench.md";
  std::ofstream out(md_path);
  out << write_markdown(r);
  if (!out) throw ff::Error(ff::ErrorCode::kIo, "could not write " + md_path.string());
  progress("wrote %s from %s", md_path.string().c_str(), o.render_from.string().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  try {
    if (!parse_options(argc, argv, o)) return 0;
  } catch (const ff::Error& e) {
    std::fprintf(stderr, "bench_fusion: %s\n", e.what());
    usage(stderr);
    return 2;
  }
  try {
    if (!o.render_from.empty()) return render_only(o);
    return run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_fusion: error: %s\n", e.what());
    return 1;
  }
}
