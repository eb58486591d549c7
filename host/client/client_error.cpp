#include "client/client_error.h"

#include <cstring>

namespace forcefield::client {

const char* to_string(ClientFailure failure) noexcept {
  switch (failure) {
    case ClientFailure::kInvalidArgument: return "invalid argument";
    case ClientFailure::kNoReply: return "no reply";
    case ClientFailure::kRefused: return "refused";
    case ClientFailure::kBadReply: return "bad reply";
    case ClientFailure::kSegmentInUse: return "segment in use";
    case ClientFailure::kSegmentMismatch: return "segment mismatch";
    case ClientFailure::kUnsafePath: return "unsafe path";
    case ClientFailure::kBadAddress: return "bad address";
    case ClientFailure::kSystem: return "system call failed";
  }
  return "unknown failure";
}

ErrorCode error_code_of(ClientFailure failure) noexcept {
  switch (failure) {
    case ClientFailure::kNoReply: return ErrorCode::kTimeout;
    case ClientFailure::kInvalidArgument:
    case ClientFailure::kRefused:
    case ClientFailure::kBadAddress: return ErrorCode::kInvalidArgument;
    default: return ErrorCode::kIo;
  }
}

void throw_system_error(const std::string& what, int errno_value) {
  throw ClientError(ClientFailure::kSystem, what + ": " + std::strerror(errno_value));
}

}  // namespace forcefield::client
