// Ours on the GPU in one case (TsdfVolume + ProjectiveIntegrator).
#include <string>
#include <vector>

#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "ours.h"
#include "timing.h"
#include "verification.h"

namespace bench_fusion {

bool run_ours_gpu(ff::Engine& engine, const CaseRun& run, const ff::VolumeData& ref, json& e) {
  const CaseSpec& cs = run.spec;
  const ff::VolumeConfig& config = run.config;
  const std::string& tag = run.tag;
  const Workload& w = run.w;
  const int V = run.verify_frames;
  progress("%s: forcefield-gpu verification (%d frames)", tag.c_str(), V);
  ff::TsdfVolume gpu(engine, config);
  ff::ProjectiveIntegrator integrator(engine, gpu);
  // Fuses frame f: the one call every verification, warm-up and timed frame goes through.
  auto fuse = [&](size_t f) { integrator.integrate(gpu, w.frames[f].depth, w.K, w.frames[f].T_W_C, w.params); };
  for (int f = 0; f + 1 < V; ++f) fuse(size_t(f));
  std::vector<float> before = V > 1 ? gpu.read_all().weight : std::vector<float>(size_t(config.voxel_count()), 0.0f);
  fuse(size_t(V - 1));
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
  v["touched_fraction_method"] =
      "voxels whose weight changed between readbacks before and after the last verification frame";
  const bool ok = to_d(a.agree) >= kMinAgreeFraction * to_d(a.voxels);
  v["passed"] = ok;
  e["verification"] = v;
  progress("%s: forcefield-gpu %s (%.4f %% of voxels agree, %.3f %% of observed; touched %.2f %%)", tag.c_str(),
           ok ? "verified" : "FAILED", 100 * to_d(a.agree) / to_d(a.voxels),
           a.observed_either ? 100 * to_d(a.agree_observed) / to_d(a.observed_either) : 100.0, 100 * touched);
  if (ok) {
    gpu.reset();
    fuse(0);  // warm-up, untimed
    gpu.reset();
    std::vector<double> wall, gms;
    time_frames(
        tag + " forcefield-gpu", run.frames, fuse, [&] { return integrator.last_integration_gpu_ms(); }, wall, gms);
    e["metrics"] = metrics(wall, gms, config.voxel_count(), touched, "measured: weight changes between GPU readbacks",
                           cs.device_bytes_per_touched_voxel(), run.lim);
    e["frames_timed"] = run.frames;
    {  // What the block culling buys: how it classified the last frame, and the same frames
       // with culling off (bit-identical results, IntegrationTest.BlockCulling*).
      const auto stats = integrator.last_block_stats();
      json cull;
      if (stats.available) {
        const double blocks = to_d(stats.skipped + stats.free_space + stats.general);
        cull["blocks_last_frame"] = {{"skipped", stats.skipped},
                                     {"free_space", stats.free_space},
                                     {"general", stats.general},
                                     {"skipped_fraction", to_d(stats.skipped) / blocks},
                                     {"free_space_fraction", to_d(stats.free_space) / blocks},
                                     {"general_fraction", to_d(stats.general) / blocks}};
      }
      if (!cs.compact()) {
        gpu.reset();
        integrator.set_block_culling(false);
        std::vector<double> wall_off, gms_off;
        time_frames(
            tag + " forcefield-gpu, culling off", run.cpu_frames, fuse,
            [&] { return integrator.last_integration_gpu_ms(); }, wall_off, gms_off);
        integrator.set_block_culling(true);
        cull["unculled_frames_timed"] = run.cpu_frames;
        cull["unculled_ms_per_frame_wall"] = summary(wall_off);
        if (!gms_off.empty()) cull["unculled_ms_per_frame_gpu"] = summary(gms_off);
      }
      e["culling"] = cull;
    }
  } else {
    e["status"] = "not timed: verification failed";
  }
  return ok;
}

}  // namespace bench_fusion
