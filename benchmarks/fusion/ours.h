#pragma once
// Our two engines in one case: the CPU reference (CpuTsdfVolume + CpuProjectiveIntegrator, double precision, single
// threaded: verified against the analytic scene, and the volume everything else is verified
// against) and ours on the GPU (TsdfVolume + ProjectiveIntegrator: verified against the CPU reference voxel by voxel,
// timed, and timed again with block culling off).
#include "cases.h"
#include "common.h"
#include "forcefield/engine.h"
#include "forcefield/volume_config.h"

namespace bench_fusion {

// The CPU reference's verification run: its volume after the V frames, the fraction of voxels
// the last of them touched, and whether it passed the analytic check.
struct CpuReference {
  ff::VolumeData volume;
  double touched = 0;
  bool verified = false;
};

// Verifies the CPU reference on the case's V frames; its verification goes into `e`.
CpuReference verify_cpu_reference(const CaseRun& run, json& e);

// Times the CPU reference (float32 cases only; a fresh volume) or says in `e` why not.
void time_cpu_reference(const CaseRun& run, const CpuReference& ref, json& e);

// Verifies ours against `ref` (the CPU reference's volume after the same V frames) and, when it
// agrees, times it, with culling and (float32 cases) without. Returns whether it was verified.
bool run_ours_gpu(ff::Engine& engine, const CaseRun& run, const ff::VolumeData& ref, json& e);

}  // namespace bench_fusion
