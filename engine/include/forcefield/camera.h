#pragma once
// Camera model, poses and depth images. Frames: C = camera (x right, y down, z forward, OpenCV
// convention), W = world. T_W_C maps points from the camera frame into the world frame. Pixel
// (u, v) = (column, row); pixel centres sit at integer coordinates, as in OpenCV.
// Thread safety: value types and pure functions; any thread.

#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace forcefield {

/// Pinhole intrinsics in pixels. width/height in pixels of the depth image.
struct Intrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;
};

/// Throws Error{kInvalidIntrinsics} unless fx, fy > 0 and finite, cx, cy finite, width, height > 0.
void validate(const Intrinsics& K);

/// The one way to make intrinsics: focal lengths and principal point in pixels, image size in
/// pixels. Does not validate (validate() does; a frame is validated where it is integrated).
constexpr Intrinsics pinhole(double fx_px, double fy_px, double cx_px, double cy_px, int width_px, int height_px) {
  return Intrinsics{fx_px, fy_px, cx_px, cy_px, width_px, height_px};
}

/// The pinhole projection of a point in the camera frame (z > 0, metres) to continuous pixel
/// coordinates (u, v), pixel centres at integers: u = fx·x/z + cx, v = fy·y/z + cy. This exact
/// operation order is the one shaders/camera.glsl uses (in float) and the CPU twins use (in
/// double); keep them together.
inline Eigen::Vector2d project(const Intrinsics& K, const Eigen::Vector3d& p_C_m) {
  return {K.fx * p_C_m.x() / p_C_m.z() + K.cx, K.fy * p_C_m.y() / p_C_m.z() + K.cy};
}

/// The inverse of project() at a depth z (metres along the optical axis): the camera-frame point
/// ((u − cx)/fx·z, (v − cy)/fy·z, z). With z = 1 it is the ray direction through pixel (u, v).
inline Eigen::Vector3d unproject(const Intrinsics& K, double u_px, double v_px, double z_m) {
  return {(u_px - K.cx) / K.fx * z_m, (v_px - K.cy) / K.fy * z_m, z_m};
}

/// Nearest pixel of a continuous pixel coordinate (pixel centres at integers), or false when it
/// falls outside the image: the rule the integration uses (−0.5 ≤ u < width − 0.5, likewise v).
inline bool nearest_pixel(const Intrinsics& K, const Eigen::Vector2d& uv_px, int& u, int& v) {
  if (!(uv_px.x() >= -0.5 && uv_px.x() < K.width - 0.5 && uv_px.y() >= -0.5 && uv_px.y() < K.height - 0.5)) {
    return false;
  }
  u = static_cast<int>(std::floor(uv_px.x() + 0.5));
  v = static_cast<int>(std::floor(uv_px.y() + 0.5));
  return true;
}

/// Largest deviation allowed of RᵀR from the identity (max-abs entry) and of det R from 1 for a
/// pose to count as a rigid transform. Poses read from text files carry ~1e-7 of rounding;
/// anything above 1e-4 is a wrong matrix, not rounding.
inline constexpr double kRotationOrthonormalityTolerance = 1e-4;

/// Throws Error{kInvalidPose} unless every entry is finite, the last row is [0 0 0 1] and the
/// rotation is orthonormal with det +1 within kRotationOrthonormalityTolerance.
void validate_pose(const Eigen::Matrix4d& T_W_C);

/// Largest | |q| − 1 | pose_from_tum accepts. Quaternions in text files carry rounding (TUM's
/// groundtruth files print 4 decimals: |q| is off by at most 1e-4); a norm off by more is a wrong
/// value (a mistyped digit, a shifted column), which normalising would silently turn into some
/// other rotation, so it is an error rather than a warning.
inline constexpr double kQuaternionNormTolerance = 1e-3;

/// Largest |t| pose_from_tum accepts, metres (1 km). forcefield fuses what a robot's camera sees
/// within metres; a translation beyond 1 km is a unit mistake (millimetres read as metres) or a
/// shifted column, and would put the camera nowhere near any volume, fusing nothing.
inline constexpr double kMaxPoseTranslation_m = 1000.0;

/// Builds T_W_C from a translation (metres) and a unit quaternion (TUM order qx qy qz qw).
/// Throws Error{kInvalidPose} for a non-finite entry, a quaternion whose norm differs from 1 by
/// more than kQuaternionNormTolerance (within it, the quaternion is normalised: that is rounding)
/// or a translation longer than kMaxPoseTranslation_m; the message gives the values.
Eigen::Matrix4d pose_from_tum(const Eigen::Vector3d& t_W_C_m, double qx, double qy, double qz, double qw);

/// A depth image in metres, row-major, width × height. Invalid pixels (0, NaN, ±inf, negative,
/// beyond the range limit) are allowed and are skipped by integration.
struct DepthImage {
  int width = 0, height = 0;
  std::vector<float> depth_m;  // size width*height, row-major

  float at(int u, int v) const { return depth_m[static_cast<size_t>(v) * width + u]; }
};

/// Converts raw uint16 depth (e.g. TUM PNG, Kinect/RealSense) to metres: depth_m = raw / depth_scale.
/// depth_scale is raw units per metre (1000 for mm, 5000 for TUM). raw = 0 becomes 0 (invalid).
/// Throws Error{kInvalidArgument} for depth_scale ≤ 0 / non-finite, Error{kImageSizeMismatch}
/// when raw.size() != width·height.
DepthImage depth_from_u16(std::span<const uint16_t> raw, int width, int height, double depth_scale);

}  // namespace forcefield
