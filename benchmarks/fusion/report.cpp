#include "report.h"

#include <fstream>
#include <thread>

#include <Eigen/Core>
#include <opencv2/core/version.hpp>
#include <spdlog/version.h>
#include <vulkan/vulkan_core.h>
#if FORCEFIELD_HAVE_OPEN3D && __has_include(<open3d/Open3DConfig.h>)
#include <open3d/Open3DConfig.h>
#endif

#include "forcefield/error.h"
#include "machine.h"
#include "workload.h"

namespace bench_fusion {
namespace {

void write_text(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  if (!out) throw ff::Error(ff::ErrorCode::kIo, "could not write " + path.string());
}

}  // namespace

json describe_run(const Options& o, int threads) {
  json r;
  r["schema"] = "forcefield.bench_fusion/1";
  r["date_utc"] = utc_now_iso8601();
  r["command_line"] = o.command_line;
  r["git"] = git_state();
  r["machine"]["cpu_model"] = cpu_model();
  r["machine"]["logical_cores"] = cpuinfo_processors();
  r["machine"]["hardware_concurrency"] = std::thread::hardware_concurrency();
  r["machine"]["memory_total_bytes"] = memory_total_bytes();
  r["machine"]["load_average_at_start"] = load_average();
  r["threads"]["workers"] = threads;
  r["threads"]["LP_NUM_THREADS"] = std::getenv("LP_NUM_THREADS") ? std::getenv("LP_NUM_THREADS") : "";
  r["threads"]["cpu_reference"] = 1;
  // Whether this process runs with libgomp's passive wait policy (main.cpp) and who set it.
  r["threads"]["OMP_WAIT_POLICY"] = std::getenv("OMP_WAIT_POLICY") ? std::getenv("OMP_WAIT_POLICY") : "";
  r["threads"]["OMP_WAIT_POLICY_set_by"] =
      std::getenv("FORCEFIELD_BENCH_OMP_WAIT_POLICY_SET") ? "bench_fusion" : "the environment";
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
  r["options"] = {{"quick", o.quick},
                  {"sizes", o.sizes},
                  {"frames", o.frames},
                  {"cpu_frames", o.cpu_frames},
                  {"verify_frames", std::min(o.frames, kVerifyFrames)},
                  {"device", o.device},
                  {"validate", o.validate}};
  r["workload"] = {
      {"image_px", {workload::kWidth_px, workload::kHeight_px}},
      {"intrinsics_px",
       {{"fx", workload::kFocal_px}, {"fy", workload::kFocal_px}, {"cx", workload::kCx_px}, {"cy", workload::kCy_px}}},
      {"depth_range_m", {workload::kMinDepth_m, workload::kMaxDepth_m}},
      {"scene",
       "table plane z=0 (solid below); cylinder r=0.025 m h=0.10 m at the origin; box 0.10x0.06x0.05 m at "
       "(0.12, 0.06, 0.025) m, yaw 30 deg"},
      {"noise", "apply_d435_noise, default D435NoiseParams, seed 1, frame index f"},
      {"orbit", "center (0,0,0.05) m, radius 0.45 m, height 0.30 m, azimuth -165 + 5*f deg, looking at the center"},
      {"volume_edge_m", workload::kVolumeEdge_m},
      {"min_corner_m", {workload::kMinCorner_m[0], workload::kMinCorner_m[1], workload::kMinCorner_m[2]}},
      {"truncation_m", workload::kTruncation_m},
      {"exp_n", workload::kExpN},
      {"max_weight", 0.0}};
  return r;
}

void write_report(const json& r, const std::filesystem::path& out_dir) {
  const auto json_path = out_dir / "bench.json";
  const auto md_path = out_dir / "bench.md";
  write_text(json_path, r.dump(2) + "\n");
  write_text(md_path, write_markdown(r));
  progress("wrote %s and %s", json_path.string().c_str(), md_path.string().c_str());
}

int render_only(const Options& o) {
  std::ifstream in(o.render_from);
  if (!in) throw ff::Error(ff::ErrorCode::kIo, "could not read " + o.render_from.string());
  const json r = json::parse(in);
  std::filesystem::create_directories(o.out_dir);
  const auto md_path = o.out_dir / "bench.md";
  write_text(md_path, write_markdown(r));
  progress("wrote %s from %s", md_path.string().c_str(), o.render_from.string().c_str());
  return 0;
}

}  // namespace bench_fusion
