#pragma once
// bench_fusion's command line: the options, --help, and their parsing.
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "common.h"
#include "forcefield/volume_config.h"

namespace bench_fusion {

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
  int repeats = -1;                // --repeats: interleaved repeats per size (interleaved.h); 0 = none
  std::string workload = "orbit";  // --workload: orbit (the frozen default) or wide (workload.h)
  // --forget-rate: forgetting's λ for ours and our CPU reference (IntegrationParams::forget_rate,
  // its other settings at their defaults; 0 = off, the paper's schemes). The peers do not forget.
  double forget_rate = 0.0;
  std::filesystem::path render_from;  // --render-from: only rewrite bench.md from this bench.json
  std::string command_line;
};

// The --help text, to stdout (asked for) or stderr (bad usage).
void usage(FILE* to);

// Fills `o` from argv (defaults for what is not given; o.command_line is argv joined). Returns
// false when --help was asked for (after printing it); throws ff::Error (kInvalidArgument) on bad
// usage.
bool parse_options(int argc, char** argv, Options& o);

}  // namespace bench_fusion
