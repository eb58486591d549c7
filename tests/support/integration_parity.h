#pragma once
// GPU integration against the CPU reference, shared by the engine tests (test_integration.cpp,
// test_paper_literal.cpp): the tolerances, the voxel-by-voxel comparison and the three test views.
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "forcefield/cpu_projective_integrator.h"
#include "forcefield/cpu_tsdf_volume.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "test_scenes.h"

namespace forcefield::testing {

// GPU float vs CPU double for one voxel's merged distance: float projection, ray length and
// running mean keep well under a tenth of a millimetre on these 1 cm voxels.
inline constexpr double kGpuVsCpuToleranceM = 1e-4;          // 0.1 mm
inline constexpr double kGpuVsCpuWeightRelTolerance = 1e-4;  // exp weights are float exp() on the GPU
// Voxels whose projection lands within float rounding of a pixel boundary, or whose sdf is
// within rounding of −μ, may pick a different pixel / validity on the two sides.
inline constexpr double kAllowedDisagreementFraction = 2e-3;  // 0.2 % of voxels

struct Comparison {
  int64_t voxels = 0, observed = 0, disagreements = 0;
  double max_diff_m = 0;
};

inline Comparison compare(const VolumeData& gpu, const VolumeData& cpu,
                          double weight_rel_tolerance = kGpuVsCpuWeightRelTolerance) {
  Comparison c;
  c.voxels = static_cast<int64_t>(gpu.tsdf_m.size());
  for (size_t v = 0; v < gpu.tsdf_m.size(); ++v) {
    const bool gpu_obs = gpu.weight[v] > 0, cpu_obs = cpu.weight[v] > 0;
    c.observed += cpu_obs;
    const double diff = std::abs(double(gpu.tsdf_m[v]) - double(cpu.tsdf_m[v]));
    const double wdiff = std::abs(double(gpu.weight[v]) - double(cpu.weight[v]));
    const bool agree = gpu_obs == cpu_obs && diff <= kGpuVsCpuToleranceM &&
                       wdiff <= weight_rel_tolerance * std::max(1.0, double(cpu.weight[v]));
    if (!agree) ++c.disagreements;
    if (gpu_obs && cpu_obs) c.max_diff_m = std::max(c.max_diff_m, diff);
  }
  return c;
}

// Renders the three test views of `scene` (small camera, 0.1–3 m) and fuses each into both volumes.
inline void fuse_three_views(Engine& engine, const Scene& scene, TsdfVolume& gpu, CpuTsdfVolume& cpu) {
  const Intrinsics K = small_camera();
  ProjectiveIntegrator integrator(engine, gpu);
  CpuProjectiveIntegrator cpu_twin;
  for (const auto& T_W_C : three_views()) {
    const DepthImage depth = render_depth(scene, K, T_W_C, 0.1, 3.0);
    integrator.integrate(gpu, depth, K, T_W_C);
    cpu_twin.integrate(cpu, depth, K, T_W_C);
  }
}

}  // namespace forcefield::testing
