#include "options.h"

#include <cstdlib>
#include <sstream>

#include "forcefield/error.h"

namespace bench_fusion {
namespace {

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

}  // namespace

void usage(FILE* to) {
  std::fprintf(to,
               "usage: bench_fusion [options]\n"
               "  --out DIR           output directory for bench.json and bench.md (default out/bench)\n"
               "  --quick             CI smoke: sizes 32,64, 2 frames, small bandwidth probes (< 60 s)\n"
               "  --sizes LIST        comma-separated volume resolutions N (N³ voxels over 1.2 m);\n"
               "                      default 128,256,512\n"
               "  --frames N          frames of the frozen orbit to fuse per case (default 10, max %d)\n"
               "  --cpu-frames N      frames timed for the CPU reference and peers (default: --frames)\n"
               "  --workload NAME     orbit (the frozen default: a small object from an arc) or wide (a\n"
               "                      table with boxes from a full orbit 1.1 m out: half the volume in view)\n"
               "                      or cluttered (a 5x5 grid of objects from 0.9 m: the truncation band\n"
               "                      over most of the table)\n"
               "  --device SUBSTRING  Vulkan device whose name contains SUBSTRING\n"
               "  --peers LIST        optional peers: kinfu,open3d-uniform,open3d-scalable, all or none\n"
               "                      (default all; our CPU reference always runs)\n"
               "  --storage LIST      voxel layouts of ours: float32,compact16 (default both; compact16\n"
               "                      cases run every scheme, the peers and CPU timing run once per size)\n"
               "  --validate          enable the Khronos validation layer (or FORCEFIELD_VALIDATION=1)\n"
               "  --repeats R         after the cases, per size: every verified engine (each scheme and\n"
               "                      storage of ours, each peer) on its own volume, frame by frame in\n"
               "                      rotating order, R times; the ratios to the peers come from these\n"
               "                      (default 3, --quick 1; 0 = none)\n"
               "  --forget-rate L     forgetting for ours and our CPU reference (as fuse/serve's --forget-rate;\n"
               "                      serve's default is 0.5): what a scene that changes costs; the peers do\n"
               "                      not forget (default 0 = off)\n"
               "  --render-from FILE  run nothing: write bench.md into --out from an earlier run's bench.json\n",
               kMaxFrames);
}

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
    } else if (arg == "--workload") {
      o.workload = value();
      if (o.workload != "orbit" && o.workload != "wide" && o.workload != "cluttered") {
        throw ff::Error(ff::ErrorCode::kInvalidArgument,
                        "--workload: expected orbit, wide or cluttered, got '" + o.workload + "'");
      }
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
    } else if (arg == "--repeats") {
      o.repeats = parse_int("--repeats", value(), 0, 20);
    } else if (arg == "--forget-rate") {
      const std::string text = value();
      char* end = nullptr;
      const double v = std::strtod(text.c_str(), &end);
      if (text.empty() || *end != '\0' || !(v >= 0.0 && v < 1.0)) {
        throw ff::Error(ff::ErrorCode::kInvalidArgument, "--forget-rate wants a number in [0, 1), got '" + text + "'");
      }
      o.forget_rate = v;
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
  if (o.repeats < 0) o.repeats = o.quick ? 1 : 3;
  return true;
}

}  // namespace bench_fusion
