#pragma once
// The one error type of the client library: a forcefield::Error (so the program's single catch
// reports it) that also says which kind of failure it was, for callers that react to it (retry
// when no service answers, re-register when the service refused a stale set, ...).
// Thread safety: an immutable value; safe to copy and read from any thread.
#include <string>

#include "forcefield/error.h"

namespace forcefield::client {

enum class ClientFailure {
  kInvalidArgument,  // a name, point set, pose or frame the protocol does not allow (nothing was sent)
  kNoReply,          // no reply on the control plane within the timeout (no service, or it hangs)
  kRefused,          // the service answered "ok": false; service_sentence() is its reason
  kBadReply,         // a reply that is not the protocol's (not JSON, wrong version, missing field)
  kSegmentInUse,     // a real-time segment of that name belongs to a live service
  kSegmentMismatch,  // a segment whose magic, version or layout differs from docs/protocol.md
  kUnsafePath,       // a runtime folder or segment another user could read, write or replace
  kBadAddress,       // an endpoint that is not local (and not allowed) or not an endpoint at all
  kSystem,           // a system call failed (the message names it and errno's text)
};
const char* to_string(ClientFailure failure) noexcept;

/// The ErrorCode each failure is reported as: kNoReply → kTimeout; kInvalidArgument, kRefused and
/// kBadAddress → kInvalidArgument; the others → kIo.
ErrorCode error_code_of(ClientFailure failure) noexcept;

class ClientError : public Error {
 public:
  ClientError(ClientFailure failure, const std::string& message, std::string service_sentence = {})
      : Error(error_code_of(failure), message), failure_(failure), service_sentence_(std::move(service_sentence)) {}
  ClientFailure failure() const noexcept { return failure_; }
  /// kRefused: the service's "error" sentence exactly as it sent it (empty otherwise).
  const std::string& service_sentence() const noexcept { return service_sentence_; }

 private:
  ClientFailure failure_;
  std::string service_sentence_;
};

/// Throws ClientError{kSystem} "<what>: <strerror(errno_value)>".
[[noreturn]] void throw_system_error(const std::string& what, int errno_value);

}  // namespace forcefield::client
