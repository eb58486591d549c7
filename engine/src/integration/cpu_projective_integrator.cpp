#include "forcefield/cpu_projective_integrator.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "forcefield/depth_pyramid.h"
#include "forcefield/error.h"
#include "forcefield/validation.h"
#include "forcefield/voxel_codec.h"

namespace forcefield {

Observation observe_voxel(const Eigen::Vector3d& p_W, const Eigen::Matrix4d& T_C_W, const DepthImage& depth,
                          const Intrinsics& K, const IntegrationParams& params, double truncation_m) {
  Observation obs;
  // 1. world → camera.
  const Eigen::Vector3d p_C = T_C_W.topLeftCorner<3, 3>() * p_W + T_C_W.topRightCorner<3, 1>();
  if (p_C.z() <= 0) return obs;
  // 2. camera → pixel, nearest pixel (centres at integers).
  int u = 0, v = 0;
  if (!nearest_pixel(K, project(K, p_C), u, v)) return obs;
  // 3. measured depth; invalid pixels are skipped, not errors.
  const double d_m = depth.at(u, v);
  if (!std::isfinite(d_m) || d_m <= params.min_depth_m || d_m > params.max_depth_m) {
    // The hidden decay: round(λ_h·4096) ≥ 1 (forget_fixed_point) ⇔ λ_h·4096 ≥ 0.5.
    obs.hidden = params.robot_hidden_decay_rate * 4096.0 >= 0.5 &&
                 is_robot_pixel(depth.at(u, v), static_cast<float>(params.min_depth_m)) && p_C.z() > -d_m;
    return obs;
  }
  // 4. projective signed distance along the ray through the voxel centre.
  const double sdf_m = (d_m - p_C.z()) * (p_C.norm() / p_C.z());
  if (sdf_m < -truncation_m) return obs;  // more than μ behind the surface: unchanged
  obs.valid = true;
  obs.sdf_m = std::min(sdf_m, truncation_m);
  return obs;
}

double observation_weight(MergeScheme scheme, double f_m, double truncation_m, double exp_n, ExpWeightReading reading) {
  if (scheme != MergeScheme::kExp) return 1.0;
  // eq. 5, w = exp(n·|1 − f̂|)/exp(n) read with f̂ = |f|/μ ∈ [0, 1]: exp(−n·|f|/μ), 1 at the
  // surface, e^−n at ±μ. See docs/merging.md for why the literal reading fails for f < 0.
  // As printed (f̂ = f/μ ∈ [−1, 1]): exp(n·(1 − f/μ))/exp(n) = exp(−n·f/μ), up to eⁿ at f = −μ.
  const double f_read = reading == ExpWeightReading::kAsPrinted ? f_m : std::abs(f_m);
  return std::exp(-exp_n * f_read / truncation_m);
}

void hidden_decay(const VolumeConfig& config, double& tsdf_m, double& weight, const ForgetFixedPoint& forget) {
  const double mu = config.truncation_distance_m;
  if (!(weight > 0) || tsdf_m >= mu - mu * kForgetFreeFraction) return;  // unobserved, or free space only
  const double decayed = weight * forget.hidden_keep();
  if (decayed >= kForgetClearWeight) {
    weight = decayed;
  } else {
    tsdf_m = 0;
    weight = 0;
  }
}

void merge_observation(const VolumeConfig& config, double f_m, double& tsdf_m, double& weight,
                       const ForgetFixedPoint& forget, bool free_around, bool came) {
  const double cap = config.max_weight > 0 ? config.max_weight : INFINITY;
  // Forgetting (docs/merging.md, "Forgetting"; twin of shaders/merge.glsl).
  if (forget.rate_q != 0 && weight > 0) {
    const double mu = config.truncation_distance_m;
    const double free_m = mu - mu * kForgetFreeFraction;  // at or above: free space only
    if (f_m >= mu && tsdf_m < free_m && free_around) {
      // Gone: free space all around a voxel, within r = max(δ, its tsdf), where it holds a
      // surface at its tsdf (free_around is computed with that r). The evidence decays the
      // weight and is not merged until the weight falls below one observation's.
      const double decayed = weight * forget.keep();
      if (decayed >= kForgetClearWeight) {
        weight = decayed;
        return;
      }
      tsdf_m = 0;
      weight = 0;
    } else if (came && f_m < free_m && tsdf_m >= free_m) {
      // Came: a surface seen in a voxel that has seen only free space: its first observation
      // (with kSeenThrough, where the camera's previous frame saw through where it is now).
      tsdf_m = 0;
      weight = 0;
    }
  }
  if (config.merge == MergeScheme::kMinimum) {
    // Keep the observation nearest the surface: replace when unobserved or |f| < |stored|.
    // The weight counts observations (capped), so observed voxels have weight ≥ 1.
    if (weight <= 0 || std::abs(f_m) < std::abs(tsdf_m)) tsdf_m = f_m;
    weight = std::min(weight + 1.0, cap);
    return;
  }
  // eq. 1–2: running weighted mean.
  double w_obs = observation_weight(config.merge, f_m, config.truncation_distance_m, config.exp_n, config.exp_weight);
  if (config.first_weight_one && weight <= 0) w_obs = 1.0;  // eq. 3 literally: w₀ = 1
  const double w_sum = weight + w_obs;
  tsdf_m = (weight * tsdf_m + w_obs * f_m) / w_sum;
  weight = std::min(w_sum, cap);
}

void CpuProjectiveIntegrator::integrate(CpuTsdfVolume& volume, const DepthImage& depth, const Intrinsics& K,
                                        const Eigen::Matrix4d& T_W_C, const IntegrationParams& params,
                                        int64_t camera_id) {
  validate_frame(depth, K, T_W_C, params);
  if (camera_id < -1) {
    throw Error(ErrorCode::kInvalidArgument, "integrate: camera_id " + std::to_string(camera_id) +
                                                 " out of range: must be >= 0, or -1 for not given");
  }
  const VolumeConfig& config = volume.config();
  const Eigen::Matrix4d T_C_W = T_W_C.inverse();
  const double mu = config.truncation_distance_m;
  const bool compact = config.storage == VoxelStorage::kCompact16;
  const auto mu_f = static_cast<float>(mu);
  const ForgetFixedPoint forget = forget_fixed_point(params);
  const double delta = forget.threshold_m(mu);
  // Forgetting reads the frame's depth pyramid (confidently_free), as the shader does.
  const DepthPyramid pyramid = forget.rate_q != 0 ? DepthPyramid::build(depth, params) : DepthPyramid{};
  // The "came" rule's reference: this camera's previous frame, if it had this image size.
  const auto found = references_.find(camera_id);
  const CameReference* reference = forget.rate_q != 0 && params.forget_came == ForgetCame::kSeenThrough &&
                                           found != references_.end() && found->second.width_px == pyramid.width_px &&
                                           found->second.height_px == pyramid.height_px
                                       ? &found->second
                                       : nullptr;
  const Eigen::Matrix4d T_R_C = reference ? Eigen::Matrix4d(reference->T_C_W * T_W_C) : Eigen::Matrix4d::Identity();
  const double free_m = mu - mu * kForgetFreeFraction;
  // In float, as the device's header carries it.
  const double came_margin_m = static_cast<float>(kCameMarginVoxels * config.voxel_size_m);
  const int came_window_px = reference && came_camera_still(T_R_C) ? 0 : kCameWindowPx;
  for (int64_t i = 0; i < config.dims[0]; ++i) {
    for (int64_t j = 0; j < config.dims[1]; ++j) {
      for (int64_t k = 0; k < config.dims[2]; ++k) {
        const Eigen::Vector3d p_W = config.voxel_center_m(i, j, k);
        const Observation obs = observe_voxel(p_W, T_C_W, depth, K, params, mu);
        if (!obs.valid && !obs.hidden) continue;
        double& tsdf = volume.tsdf_m(i, j, k);
        double& weight = volume.weight(i, j, k);
        if (obs.hidden) {
          hidden_decay(config, tsdf, weight, forget);
        } else {
          bool free_around = false;
          if (forget.rate_q != 0 && obs.sdf_m >= mu && weight > 0 && tsdf < mu - mu * kForgetFreeFraction) {
            const Eigen::Vector3d p_C = T_C_W.topLeftCorner<3, 3>() * p_W + T_C_W.topRightCorner<3, 1>();
            const Eigen::Vector2d uv = project(K, p_C);
            free_around =
                confidently_free(pyramid.free_tiles.data(), pyramid.width_px, pyramid.height_px, pyramid.levels, K.fx,
                                 K.fy, uv.x(), uv.y(), p_C.x(), p_C.y(), p_C.z(), std::max(delta, tsdf));
          }
          bool came = false;
          if (forget.rate_q != 0 && obs.sdf_m < free_m && weight > 0 && tsdf >= free_m) {
            if (params.forget_came == ForgetCame::kAlways) {
              came = true;
            } else if (reference) {
              const Eigen::Vector3d p_C = T_C_W.topLeftCorner<3, 3>() * p_W + T_C_W.topRightCorner<3, 1>();
              came = seen_through(*reference, T_R_C, p_C, obs.sdf_m, came_margin_m, came_window_px);
            }
          }
          merge_observation(config, obs.sdf_m, tsdf, weight, forget, free_around, came);
        }
        if (compact) {
          // The device stores the merged voxel in 4 bytes (voxel_codec.h): keep exactly what it
          // keeps, so the next merge starts from the same stored values on both sides.
          float t = 0, w = 0;
          codec::decode_voxel16(codec::encode_voxel16(static_cast<float>(tsdf), static_cast<float>(weight), mu_f), mu_f,
                                t, w);
          tsdf = t;
          weight = w;
        }
      }
    }
  }
  if (forget.rate_q != 0) {
    CameReference& next = references_[camera_id];
    next.width_px = pyramid.width_px;
    next.height_px = pyramid.height_px;
    next.K = K;
    next.T_C_W = T_C_W;
    next.free_to_m = pyramid.free_to_m;
  }
  volume.count_integrated_frame();
}

}  // namespace forcefield
