#include "forcefield/error.h"

namespace forcefield {

const char* to_string(ErrorCode code) noexcept {
  switch (code) {
    case ErrorCode::kInvalidArgument: return "invalid argument";
    case ErrorCode::kInvalidIntrinsics: return "invalid intrinsics";
    case ErrorCode::kInvalidPose: return "invalid pose";
    case ErrorCode::kImageSizeMismatch: return "image size mismatch";
    case ErrorCode::kUnknownMergeScheme: return "unknown merge scheme";
    case ErrorCode::kDeviceLimit: return "device limit";
    case ErrorCode::kNoSuitableDevice: return "no suitable device";
    case ErrorCode::kVulkan: return "vulkan error";
    case ErrorCode::kTimeout: return "timeout";
    case ErrorCode::kDataset: return "dataset error";
    case ErrorCode::kIo: return "i/o error";
  }
  return "unknown error";
}

}  // namespace forcefield
