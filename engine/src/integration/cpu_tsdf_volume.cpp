#include "forcefield/cpu_tsdf_volume.h"

#include "forcefield/validation.h"

namespace forcefield {

CpuTsdfVolume::CpuTsdfVolume(const VolumeConfig& config) : config_(config) {
  validate(config_);
  reset();
}

void CpuTsdfVolume::reset() {
  tsdf_.assign(static_cast<size_t>(config_.voxel_count()), config_.truncation_distance_m);
  weight_.assign(static_cast<size_t>(config_.voxel_count()), 0.0);
  frames_ = 0;
}

VolumeData CpuTsdfVolume::read(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims) const {
  validate_box(config_, origin, dims);
  VolumeData out = VolumeData::box(origin, dims);
  for (int64_t i = 0; i < dims[0]; ++i) {
    for (int64_t j = 0; j < dims[1]; ++j) {
      for (int64_t k = 0; k < dims[2]; ++k) {
        const size_t src = idx(origin[0] + i, origin[1] + j, origin[2] + k);
        const size_t dst = static_cast<size_t>(out.index(i, j, k));
        const bool observed = weight_[src] > 0;
        out.tsdf_m[dst] = static_cast<float>(observed ? tsdf_[src] : config_.truncation_distance_m);
        out.weight[dst] = static_cast<float>(weight_[src]);
      }
    }
  }
  return out;
}

VolumeData CpuTsdfVolume::read_all() const { return read({0, 0, 0}, config_.dims); }

}  // namespace forcefield
