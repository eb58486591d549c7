#pragma once
// The one error type of forcefield (as vk::raii has one error channel): every failure that can
// happen at run time is thrown as forcefield::Error carrying a category and, for Vulkan failures,
// the VkResult. Library code never exits or aborts; the program catches once at its boundary.
// Thread safety: an immutable value type; any thread.

#include <stdexcept>
#include <string>

namespace forcefield {

enum class ErrorCode {
  kInvalidArgument,     // a parameter out of its domain (dims, voxel size, μ, merge parameter …)
  kInvalidIntrinsics,   // pinhole intrinsics that cannot describe a camera
  kInvalidPose,         // a pose with non-finite entries or a non-orthonormal rotation
  kImageSizeMismatch,   // a depth image whose size disagrees with the intrinsics
  kUnknownMergeScheme,  // a merge scheme name that is not average|minimum|exp
  kDeviceLimit,         // a resource larger than the device allows (checked before allocating)
  kNoSuitableDevice,    // no Vulkan device passes the requirements
  kVulkan,              // a Vulkan call failed (vk_result holds the VkResult)
  kTimeout,             // a fence wait ran past its timeout
  kDataset,             // a dataset file is missing or malformed (message names file and line)
  kIo,                  // a file could not be read or written
};

const char* to_string(ErrorCode code) noexcept;

class Error : public std::runtime_error {
 public:
  Error(ErrorCode code, const std::string& message, int vk_result = 0)
      : std::runtime_error(message), code_(code), vk_result_(vk_result) {}
  ErrorCode code() const noexcept { return code_; }
  /// The VkResult of a failed Vulkan call (0 = VK_SUCCESS when not a Vulkan error).
  int vk_result() const noexcept { return vk_result_; }

 private:
  ErrorCode code_;
  int vk_result_;
};

}  // namespace forcefield
