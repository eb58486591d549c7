#include "forcefield/cpu_integrator.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "forcefield/error.h"
#include "forcefield/voxel_codec.h"

namespace forcefield {

void validate_frame(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                    const IntegrationParams& params) {
  validate(K);
  if (depth.width != K.width || depth.height != K.height ||
      depth.depth_m.size() != static_cast<size_t>(depth.width) * static_cast<size_t>(depth.height)) {
    throw Error(ErrorCode::kImageSizeMismatch,
                "depth image is " + std::to_string(depth.width) + "x" + std::to_string(depth.height) +
                    " (" + std::to_string(depth.depth_m.size()) + " pixels) but the intrinsics say " +
                    std::to_string(K.width) + "x" + std::to_string(K.height));
  }
  validate_pose(T_W_C);
  validate(params);
}

void validate_box(const VolumeConfig& config, const std::array<int64_t, 3>& origin,
                  const std::array<int64_t, 3>& dims) {
  for (int a = 0; a < 3; ++a) {
    if (origin[a] < 0 || dims[a] <= 0 || origin[a] + dims[a] > config.dims[a]) {
      throw Error(ErrorCode::kInvalidArgument,
                  "readback box axis " + std::to_string(a) + " [" + std::to_string(origin[a]) + ", " +
                      std::to_string(origin[a] + dims[a]) + ") is outside the volume [0, " +
                      std::to_string(config.dims[a]) + ")");
    }
  }
}

Observation observe_voxel(const Eigen::Vector3d& p_W, const Eigen::Matrix4d& T_C_W,
                          const DepthImage& depth, const Intrinsics& K,
                          const IntegrationParams& params, double truncation_m) {
  Observation obs;
  // 1. world → camera.
  const Eigen::Vector3d p_C = T_C_W.topLeftCorner<3, 3>() * p_W + T_C_W.topRightCorner<3, 1>();
  if (p_C.z() <= 0) return obs;
  // 2. camera → pixel, nearest pixel (centres at integers).
  const double u_px = K.fx * p_C.x() / p_C.z() + K.cx;
  const double v_px = K.fy * p_C.y() / p_C.z() + K.cy;
  if (!(u_px >= -0.5 && u_px < K.width - 0.5 && v_px >= -0.5 && v_px < K.height - 0.5)) return obs;
  const int u = static_cast<int>(std::floor(u_px + 0.5));
  const int v = static_cast<int>(std::floor(v_px + 0.5));
  // 3. measured depth; invalid pixels are skipped, not errors.
  const double d_m = depth.at(u, v);
  if (!std::isfinite(d_m) || d_m <= params.min_depth_m || d_m > params.max_depth_m) return obs;
  // 4. projective signed distance along the ray through the voxel centre.
  const double sdf_m = (d_m - p_C.z()) * (p_C.norm() / p_C.z());
  if (sdf_m < -truncation_m) return obs;  // more than μ behind the surface: unchanged
  obs.valid = true;
  obs.sdf_m = std::min(sdf_m, truncation_m);
  return obs;
}

double observation_weight(MergeScheme scheme, double f_m, double truncation_m, double exp_n) {
  if (scheme != MergeScheme::kExp) return 1.0;
  // eq. 5, w = exp(n·|1 − f̂|)/exp(n) read with f̂ = |f|/μ ∈ [0, 1]: exp(−n·|f|/μ), 1 at the
  // surface, e^−n at ±μ. See docs/merging.md for why the literal reading fails for f < 0.
  return std::exp(-exp_n * std::abs(f_m) / truncation_m);
}

void merge_observation(const VolumeConfig& config, double f_m, double& tsdf_m, double& weight) {
  const double cap = config.max_weight > 0 ? config.max_weight : INFINITY;
  if (config.merge == MergeScheme::kMinimum) {
    // Keep the observation nearest the surface: replace when unobserved or |f| < |stored|.
    // The weight counts observations (capped), so observed voxels have weight ≥ 1.
    if (weight <= 0 || std::abs(f_m) < std::abs(tsdf_m)) tsdf_m = f_m;
    weight = std::min(weight + 1.0, cap);
    return;
  }
  // eq. 1–2: running weighted mean.
  const double w_obs = observation_weight(config.merge, f_m, config.truncation_distance_m, config.exp_n);
  const double w_sum = weight + w_obs;
  tsdf_m = (weight * tsdf_m + w_obs * f_m) / w_sum;
  weight = std::min(w_sum, cap);
}

CpuTsdfVolume::CpuTsdfVolume(const VolumeConfig& config) : config_(config) {
  validate(config_);
  tsdf_.assign(static_cast<size_t>(config_.voxel_count()), config_.truncation_distance_m);
  weight_.assign(static_cast<size_t>(config_.voxel_count()), 0.0);
}

void CpuTsdfVolume::integrate(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                              const IntegrationParams& params) {
  validate_frame(depth, K, T_W_C, params);
  const Eigen::Matrix4d T_C_W = T_W_C.inverse();
  const double mu = config_.truncation_distance_m;
  const bool compact = config_.storage == VoxelStorage::kCompact16;
  const auto mu_f = static_cast<float>(mu);
  for (int64_t i = 0; i < config_.dims[0]; ++i) {
    for (int64_t j = 0; j < config_.dims[1]; ++j) {
      for (int64_t k = 0; k < config_.dims[2]; ++k) {
        const Observation obs = observe_voxel(config_.voxel_center_m(i, j, k), T_C_W, depth, K, params, mu);
        if (!obs.valid) continue;
        const size_t n = idx(i, j, k);
        merge_observation(config_, obs.sdf_m, tsdf_[n], weight_[n]);
        if (compact) {
          // The device stores the merged voxel in 4 bytes (voxel_codec.h): keep exactly what it
          // keeps, so the next merge starts from the same stored values on both sides.
          float t = 0, w = 0;
          codec::decode_voxel16(codec::encode_voxel16(static_cast<float>(tsdf_[n]), static_cast<float>(weight_[n]), mu_f),
                                mu_f, t, w);
          tsdf_[n] = t;
          weight_[n] = w;
        }
      }
    }
  }
  ++frames_;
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
