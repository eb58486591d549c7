#include "forcefield/validation.h"

#include <string>

#include "forcefield/error.h"

namespace forcefield {

void validate_frame(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                    const IntegrationParams& params) {
  validate(K);
  if (depth.width != K.width || depth.height != K.height ||
      depth.depth_m.size() != static_cast<size_t>(depth.width) * static_cast<size_t>(depth.height)) {
    throw Error(ErrorCode::kImageSizeMismatch,
                "depth image is " + std::to_string(depth.width) + "x" + std::to_string(depth.height) + " (" +
                    std::to_string(depth.depth_m.size()) + " pixels) but the intrinsics say " +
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

}  // namespace forcefield
