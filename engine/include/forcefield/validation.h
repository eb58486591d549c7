#pragma once
// Input checks shared by the GPU passes and their CPU twins (no Vulkan): each throws the typed
// error for its inputs and changes nothing.
// Thread safety: pure functions; any thread.

#include <array>
#include <cstdint>

#include <Eigen/Core>

#include "forcefield/camera.h"
#include "forcefield/volume_config.h"

namespace forcefield {

/// Throws the typed error for bad frame inputs: Error{kImageSizeMismatch} when the image size
/// disagrees with the intrinsics (pixels), Error{kInvalidIntrinsics}, Error{kInvalidPose} for
/// T_W_C (camera → world, metres), Error{kInvalidArgument} for the depth range (metres).
void validate_frame(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                    const IntegrationParams& params);

/// Validates a box [origin, origin + dims) of voxel indices against the volume dims
/// (Error{kInvalidArgument}).
void validate_box(const VolumeConfig& config, const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims);

}  // namespace forcefield
