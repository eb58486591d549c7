#include "forcefield/camera.h"

#include <cmath>
#include <sstream>

#include "forcefield/error.h"

namespace forcefield {

void validate(const Intrinsics& K) {
  auto fail = [](const std::string& what) { throw Error(ErrorCode::kInvalidIntrinsics, what); };
  if (!std::isfinite(K.fx) || K.fx <= 0) fail("fx must be finite and > 0, got " + std::to_string(K.fx));
  if (!std::isfinite(K.fy) || K.fy <= 0) fail("fy must be finite and > 0, got " + std::to_string(K.fy));
  if (!std::isfinite(K.cx) || !std::isfinite(K.cy)) fail("cx and cy must be finite");
  if (K.width <= 0 || K.height <= 0) {
    fail("image size must be positive, got " + std::to_string(K.width) + "x" + std::to_string(K.height));
  }
}

void validate_pose(const Eigen::Matrix4d& T_W_C) {
  if (!T_W_C.allFinite()) throw Error(ErrorCode::kInvalidPose, "pose T_W_C has non-finite entries");
  const Eigen::RowVector4d last_row = T_W_C.row(3);
  if ((last_row - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > kRotationOrthonormalityTolerance) {
    throw Error(ErrorCode::kInvalidPose, "pose T_W_C: last row must be [0 0 0 1]");
  }
  const Eigen::Matrix3d R = T_W_C.topLeftCorner<3, 3>();
  const double ortho_error = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const double det_error = std::abs(R.determinant() - 1.0);
  if (ortho_error > kRotationOrthonormalityTolerance || det_error > kRotationOrthonormalityTolerance) {
    std::ostringstream os;
    os << "pose T_W_C: rotation is not orthonormal with det +1 (max |RᵀR − I| = " << ortho_error
       << ", |det R − 1| = " << det_error << ", tolerance " << kRotationOrthonormalityTolerance << ")";
    throw Error(ErrorCode::kInvalidPose, os.str());
  }
}

Eigen::Matrix4d pose_from_tum(const Eigen::Vector3d& t_W_C_m, double qx, double qy, double qz, double qw) {
  Eigen::Quaterniond q(qw, qx, qy, qz);
  const double norm = q.norm();
  if (!std::isfinite(norm) || !t_W_C_m.allFinite()) {
    throw Error(ErrorCode::kInvalidPose, "pose: quaternion and translation must be finite");
  }
  if (std::abs(norm - 1.0) > kQuaternionNormTolerance) {
    std::ostringstream os;
    os << "pose: quaternion (qx qy qz qw) = (" << qx << " " << qy << " " << qz << " " << qw << ") has norm " << norm
       << ", not 1 within " << kQuaternionNormTolerance << " (not rounding: a wrong value, which normalising would "
       << "turn into another rotation)";
    throw Error(ErrorCode::kInvalidPose, os.str());
  }
  if (t_W_C_m.norm() > kMaxPoseTranslation_m) {
    std::ostringstream os;
    os << "pose: translation (" << t_W_C_m.x() << " " << t_W_C_m.y() << " " << t_W_C_m.z() << ") m is "
       << t_W_C_m.norm() << " m from the origin, more than kMaxPoseTranslation_m = " << kMaxPoseTranslation_m
       << " m (millimetres written as metres?)";
    throw Error(ErrorCode::kInvalidPose, os.str());
  }
  q.normalize();  // rounding of the printed digits only
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = q.toRotationMatrix();
  T.topRightCorner<3, 1>() = t_W_C_m;
  return T;
}

DepthImage depth_from_u16(std::span<const uint16_t> raw, int width, int height, double depth_scale) {
  if (!std::isfinite(depth_scale) || depth_scale <= 0) {
    throw Error(ErrorCode::kInvalidArgument, "depth_scale must be finite and > 0 (raw units per metre)");
  }
  if (width <= 0 || height <= 0 || raw.size() != static_cast<size_t>(width) * static_cast<size_t>(height)) {
    throw Error(ErrorCode::kImageSizeMismatch, "raw depth buffer size does not match width*height");
  }
  DepthImage image;
  image.width = width;
  image.height = height;
  image.depth_m.resize(raw.size());
  const double inv_scale = 1.0 / depth_scale;
  for (size_t i = 0; i < raw.size(); ++i) image.depth_m[i] = static_cast<float>(raw[i] * inv_scale);
  return image;
}

}  // namespace forcefield
