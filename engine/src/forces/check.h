#pragma once
// Private: the error helpers of the force computation (every invalid input is an
// Error{kInvalidArgument} whose message names the offending field or index).
#include <sstream>
#include <string>

#include <span>

#include <Eigen/Core>

#include "forcefield/error.h"
#include "forcefield/volume_config.h"

namespace forcefield::forces_detail {

[[noreturn]] inline void invalid(const std::string& message) { throw Error(ErrorCode::kInvalidArgument, message); }

template <typename T>
std::string str(const T& value) {
  std::ostringstream os;
  os << value;
  return os.str();
}

/// validate(config), and data covering the whole volume (origin 0, dims = config.dims, one tsdf
/// and one weight per voxel).
void validate_volume(const VolumeConfig& config, const VolumeData& data);

/// At most kMaxControlPoints points, each finite (the message names the first bad index).
void check_points(std::span<const Eigen::Vector3d> p_cp_W);

}  // namespace forcefield::forces_detail
