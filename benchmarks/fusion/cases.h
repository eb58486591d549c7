#pragma once
// The cases of bench_fusion: the volume configurations every engine runs, and what one engine
// needs to run one of them.
#include <cstdint>
#include <string>
#include <vector>

#include "common.h"
#include "machine.h"
#include "options.h"
#include "verification.h"
#include "workload.h"

namespace bench_fusion {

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

// Every size × storage × scheme the options ask for, in table order.
std::vector<CaseSpec> make_cases(const Options& o);

// One case as the engines run it: its volume, its frames (V verification frames, then timed
// frames: `frames` for ours, `cpu_frames` for the CPU reference, the peers and ours with culling
// off) and the limits its figures are divided by.
struct CaseRun {
  const CaseSpec& spec;
  ff::VolumeConfig config;
  std::string tag;  // "128^3 average": the progress lines' prefix
  int verify_frames = 0;
  int frames = 0;
  int cpu_frames = 0;
  const Workload& w;
  const Limits& lim;
};

}  // namespace bench_fusion
