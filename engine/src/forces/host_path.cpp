// Entry points of the optimised evaluator (evaluator.h): compute_forces_cpu over a VolumeData, and
// compute_forces_from_slabs over the slabs of a volume in host memory — ForceQuery's host path.
// Both instantiate the same evaluator over a voxel source, so they agree bit for bit; CpuForceQuery
// (cpu_force_query.cpp) is the literal reference both are tested against.

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "check.h"
#include "evaluator.h"
#include "forcefield/force.h"
#include "voxel_sources.h"
#include "workspace.h"

namespace forcefield {

using forces_detail::Compact16Voxels;
using forces_detail::evaluate_all;
using forces_detail::Float32Voxels;
using forces_detail::invalid;
using forces_detail::SlabSource;
using forces_detail::str;
using forces_detail::VolumeDataSource;

ForceResult compute_force_cpu(const VolumeConfig& config, const VolumeData& data, const Eigen::Vector3d& p_cp_W,
                              const ForceParams& params) {
  return compute_forces_cpu(config, data, std::span<const Eigen::Vector3d>(&p_cp_W, 1), params)[0];
}

std::vector<ForceResult> compute_forces_cpu(const VolumeConfig& config, const VolumeData& data,
                                            std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params) {
  validate(params);
  forces_detail::validate_volume(config, data);
  forces_detail::check_points(p_cp_W);
  const VolumeDataSource source{data.tsdf_m.data(), data.weight.data(), config.dims[1] * config.dims[2]};
  ForceWorkspace workspace;
  std::vector<ForceResult> results(p_cp_W.size());
  evaluate_all(config, source, p_cp_W, params, results, workspace.impl());
  return results;
}

namespace {

// The slabs cover the volume, none is null, each is aligned to its voxel word.
void check_slabs(const char* who, const VolumeConfig& config, std::span<const void* const> slabs,
                 int64_t planes_per_slab) {
  validate(config);
  if (planes_per_slab <= 0 || static_cast<int64_t>(slabs.size()) * planes_per_slab < config.dims[0]) {
    invalid(std::string(who) + ": the slabs do not cover the volume");
  }
  for (int64_t s = 0; s * planes_per_slab < config.dims[0]; ++s) {
    if (slabs[size_t(s)] == nullptr) invalid(std::string(who) + ": slab " + str(s) + " is null");
    // Each voxel is read with one atomic load of its word (voxel_sources.h): it must be aligned.
    const uintptr_t word_bytes = config.storage == VoxelStorage::kCompact16 ? 4 : 8;
    if (reinterpret_cast<uintptr_t>(slabs[size_t(s)]) % word_bytes != 0) {
      invalid(std::string(who) + ": slab " + str(s) + " is not aligned to its " + str(uint64_t{word_bytes}) +
              "-byte voxels");
    }
  }
}

}  // namespace

void compute_forces_from_slabs(const VolumeConfig& config, std::span<const void* const> slabs, int64_t planes_per_slab,
                               std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params,
                               std::span<ForceResult> out, ForceWorkspace& workspace) {
  validate(params);
  check_slabs("compute_forces_from_slabs", config, slabs, planes_per_slab);
  forces_detail::check_points(p_cp_W);
  if (out.size() != p_cp_W.size()) {
    invalid("compute_forces_from_slabs: " + str(out.size()) + " results for " + str(p_cp_W.size()) + " points");
  }
  const int64_t plane_voxels = config.dims[1] * config.dims[2];
  switch (config.storage) {
    case VoxelStorage::kFloat32:
      evaluate_all(config, SlabSource<Float32Voxels>{slabs, planes_per_slab, plane_voxels, {}}, p_cp_W, params, out,
                   workspace.impl());
      return;
    case VoxelStorage::kCompact16:
      evaluate_all(config,
                   SlabSource<Compact16Voxels>{slabs, planes_per_slab, plane_voxels,
                                               Compact16Voxels(static_cast<float>(config.truncation_distance_m))},
                   p_cp_W, params, out, workspace.impl());
      return;
  }
  invalid("compute_forces_from_slabs: unknown voxel storage " + str(static_cast<uint32_t>(config.storage)));
}

void read_voxels_from_slabs(const VolumeConfig& config, std::span<const void* const> slabs, int64_t planes_per_slab,
                            std::span<const std::array<int64_t, 3>> ijk, std::span<VoxelSample> out) {
  check_slabs("read_voxels_from_slabs", config, slabs, planes_per_slab);
  if (out.size() != ijk.size()) {
    invalid("read_voxels_from_slabs: " + str(out.size()) + " samples for " + str(ijk.size()) + " voxels");
  }
  for (size_t v = 0; v < ijk.size(); ++v) {
    for (int a = 0; a < 3; ++a) {
      if (ijk[v][size_t(a)] < 0 || ijk[v][size_t(a)] >= config.dims[size_t(a)]) {
        invalid("read_voxels_from_slabs: voxel " + str(v) + " lies outside the volume on axis " + str(a));
      }
    }
  }
  const int64_t plane_voxels = config.dims[1] * config.dims[2];
  const auto read_all = [&](const auto& source) {
    for (size_t v = 0; v < ijk.size(); ++v) {
      const auto plane = source.plane(ijk[v][0]);
      source.read(plane, ijk[v][1] * config.dims[2] + ijk[v][2], out[v].tsdf_m, out[v].weight);
    }
  };
  switch (config.storage) {
    case VoxelStorage::kFloat32: read_all(SlabSource<Float32Voxels>{slabs, planes_per_slab, plane_voxels, {}}); return;
    case VoxelStorage::kCompact16:
      read_all(SlabSource<Compact16Voxels>{slabs, planes_per_slab, plane_voxels,
                                           Compact16Voxels(static_cast<float>(config.truncation_distance_m))});
      return;
  }
  invalid("read_voxels_from_slabs: unknown voxel storage " + str(static_cast<uint32_t>(config.storage)));
}

std::vector<ForceResult> compute_forces_from_slabs(const VolumeConfig& config, std::span<const void* const> slabs,
                                                   int64_t planes_per_slab, std::span<const Eigen::Vector3d> p_cp_W,
                                                   const ForceParams& params) {
  ForceWorkspace workspace;
  std::vector<ForceResult> results(p_cp_W.size());
  compute_forces_from_slabs(config, slabs, planes_per_slab, p_cp_W, params, results, workspace);
  return results;
}

}  // namespace forcefield
