#pragma once
// The one error type of forcefield (as vk::raii has one error channel): every failure that can
// happen at run time is thrown as forcefield::Error carrying a category and, for Vulkan failures,
// the VkResult. Library code never exits or aborts; the program catches once at its boundary.
// Thread safety: an immutable value type; any thread.

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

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

/// What a kDeviceLimit error ran into, as values a program can compare (the message says the same
/// in words): the limit's name (a Vulkan limit such as "maxStorageBufferRange", or one of
/// forcefield's own), its value and the amount asked for, both in `unit` ("bytes", "voxels",
/// "pixels", "slabs"). The Python module raises it as forcefield.DeviceLimitError's attributes.
struct DeviceLimitInfo {
  std::string limit;
  uint64_t limit_value = 0;
  uint64_t requested = 0;
  std::string unit;
};

class Error : public std::runtime_error {
 public:
  Error(ErrorCode code, const std::string& message, int vk_result = 0)
      : std::runtime_error(message), code_(code), vk_result_(vk_result) {}
  /// A kDeviceLimit error with the limit and the size asked for.
  Error(const std::string& message, DeviceLimitInfo limit)
      : std::runtime_error(message), code_(ErrorCode::kDeviceLimit), vk_result_(0), limit_(std::move(limit)) {}
  ErrorCode code() const noexcept { return code_; }
  /// The VkResult of a failed Vulkan call (0 = VK_SUCCESS when not a Vulkan error).
  int vk_result() const noexcept { return vk_result_; }
  /// The limit and the size asked for, where a kDeviceLimit error knows them (empty otherwise).
  const std::optional<DeviceLimitInfo>& device_limit() const noexcept { return limit_; }

 private:
  ErrorCode code_;
  int vk_result_;
  std::optional<DeviceLimitInfo> limit_;
};

}  // namespace forcefield
