// Our CPU reference in one case (CpuTsdfVolume + CpuProjectiveIntegrator).
#include <string>
#include <vector>

#include "forcefield/cpu_projective_integrator.h"
#include "forcefield/cpu_tsdf_volume.h"
#include "ours.h"
#include "timing.h"
#include "verification.h"

namespace bench_fusion {
namespace {

// Fuses frame f into the CPU reference: its one integration call. One integrator per volume, as
// the device's: forgetting's "came" rule keeps the camera's previous frame in it.
void fuse_cpu(ff::CpuProjectiveIntegrator& integrator, ff::CpuTsdfVolume& cpu, const Workload& w, size_t f) {
  integrator.integrate(cpu, w.frames[f].depth, w.K, w.frames[f].T_W_C, w.params);
}

}  // namespace

CpuReference verify_cpu_reference(const CaseRun& run, json& e) {
  const ff::VolumeConfig& config = run.config;
  const Workload& w = run.w;
  const int V = run.verify_frames;
  CpuReference out;
  progress("%s: cpu-reference verification (%d frames)", run.tag.c_str(), V);
  ff::CpuTsdfVolume cpu(config);
  ff::CpuProjectiveIntegrator integrator;
  auto fuse = [&](size_t f) { fuse_cpu(integrator, cpu, w, f); };
  for (int f = 0; f + 1 < V; ++f) fuse(size_t(f));
  std::vector<float> before = V > 1 ? cpu.read_all().weight : std::vector<float>(size_t(config.voxel_count()), 0.0f);
  fuse(size_t(V - 1));
  out.volume = cpu.read_all();
  out.touched = to_d(count_changed(before, out.volume.weight)) / to_d(config.voxel_count());
  json v;
  v["frames"] = V;
  v["vs_analytic"] = analytic_check(out.volume, config, w.scene, out.verified);
  v["touched_fraction_last_frame"] = out.touched;
  v["passed"] = out.verified;
  e["verification"] = v;
  progress("%s: cpu-reference %s (sign agreement %.2f %%, touched %.2f %%)", run.tag.c_str(),
           out.verified ? "verified" : "FAILED", 100 * v["vs_analytic"]["band_sign_agreement"].get<double>(),
           100 * out.touched);
  return out;
}

void time_cpu_reference(const CaseRun& run, const CpuReference& ref, json& e) {
  const ff::VolumeConfig& config = run.config;
  const Workload& w = run.w;
  if (ref.verified && !run.spec.cpu_timed()) {
    e["status"] = "verified, not timed: timed in the float32 case of this scheme";
  } else if (ref.verified) {
    ff::CpuTsdfVolume cpu(config);
    ff::CpuProjectiveIntegrator integrator;
    std::vector<double> wall, gms;
    time_frames(
        run.tag + " cpu-reference", run.cpu_frames, [&](size_t f) { fuse_cpu(integrator, cpu, w, f); },
        [] { return -1.0; }, wall, gms);
    e["metrics"] = metrics(wall, {}, config.voxel_count(), ref.touched,
                           "measured: weight changes on the CPU reference volume", 32.0, run.lim);
    e["frames_timed"] = run.cpu_frames;
  } else {
    e["status"] = "not timed: verification failed";
  }
}

}  // namespace bench_fusion
