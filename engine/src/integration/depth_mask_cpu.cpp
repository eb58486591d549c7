// The self-filter's CPU twin and the checks both implementations share (forcefield/depth_mask.h).
#include <algorithm>
#include <cmath>
#include <string>

#include "forcefield/depth_mask.h"
#include "forcefield/error.h"

namespace forcefield {
namespace {

[[noreturn]] void fail(const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, "depth mask: " + message);
}

bool valid_depth(float d) { return std::isfinite(d) && d > 0.0f; }

}  // namespace

MaskCapsule mask_capsule_from_world(const Eigen::Vector3d& p0_W, const Eigen::Vector3d& p1_W, double radius_m,
                                    const Eigen::Matrix4d& T_W_C) {
  validate_pose(T_W_C);
  const Eigen::Matrix3d R_C_W = T_W_C.topLeftCorner<3, 3>().transpose();
  const Eigen::Vector3d t_W_C = T_W_C.topRightCorner<3, 1>();
  return MaskCapsule{R_C_W * (p0_W - t_W_C), R_C_W * (p1_W - t_W_C), radius_m};
}

void validate_depth_mask(const DepthImage& depth, const Intrinsics& K, std::span<const MaskCapsule> capsules_C,
                         double margin_m) {
  validate(K);
  if (depth.width != K.width || depth.height != K.height ||
      depth.depth_m.size() != static_cast<size_t>(K.width) * static_cast<size_t>(K.height)) {
    throw Error(ErrorCode::kImageSizeMismatch,
                "depth mask: image " + std::to_string(depth.width) + "x" + std::to_string(depth.height) + " with " +
                    std::to_string(depth.depth_m.size()) + " depths does not match the intrinsics' " +
                    std::to_string(K.width) + "x" + std::to_string(K.height));
  }
  if (!std::isfinite(margin_m) || margin_m < 0) fail("margin_m must be finite and >= 0");
  if (capsules_C.size() > kMaxMaskCapsules) {
    fail(std::to_string(capsules_C.size()) + " capsules exceed kMaxMaskCapsules = " + std::to_string(kMaxMaskCapsules));
  }
  for (size_t i = 0; i < capsules_C.size(); ++i) {
    const MaskCapsule& c = capsules_C[i];
    const std::string at = "capsules[" + std::to_string(i) + "]: ";
    if (!c.p0_C_m.allFinite() || !c.p1_C_m.allFinite()) fail(at + "ends must be finite");
    if (!std::isfinite(c.radius_m) || c.radius_m <= 0) fail(at + "radius must be finite and > 0");
    if (!std::isfinite(c.radius_m + margin_m)) fail(at + "radius + margin must be finite");
  }
}

double capsule_segment_distance2(const MaskCapsule& c, const Eigen::Vector3d& p_C) {
  const Eigen::Vector3d axis = c.p1_C_m - c.p0_C_m;
  const double length2 = axis.dot(axis);
  const Eigen::Vector3d v = p_C - c.p0_C_m;
  const double t = length2 > 0 ? std::clamp(v.dot(axis) / length2, 0.0, 1.0) : 0.0;
  const Eigen::Vector3d e = v - t * axis;
  return e.dot(e);
}

DepthMaskResult mask_depth_cpu(const DepthImage& depth, const Intrinsics& K, std::span<const MaskCapsule> capsules_C,
                               double margin_m) {
  validate_depth_mask(depth, K, capsules_C, margin_m);
  DepthMaskResult out;
  out.depth = depth;
  if (capsules_C.empty()) return out;
  for (int v = 0; v < K.height; ++v) {
    for (int u = 0; u < K.width; ++u) {
      float& d = out.depth.depth_m[static_cast<size_t>(v) * static_cast<size_t>(K.width) + static_cast<size_t>(u)];
      if (!valid_depth(d)) continue;
      const Eigen::Vector3d p_C = unproject(K, u, v, d);
      for (const MaskCapsule& c : capsules_C) {
        const double threshold_m = c.radius_m + margin_m;
        if (capsule_segment_distance2(c, p_C) <= threshold_m * threshold_m) {
          d = -d;  // masked: not integrated; free up to |d| for forgetting (depth_mask.h)
          ++out.masked_pixels;
          break;
        }
      }
    }
  }
  return out;
}

}  // namespace forcefield
