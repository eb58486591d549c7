#pragma once
// Where a forcefield service and its clients meet (docs/protocol.md, "Endpoints and names"): the
// private runtime folder, the default ingest and control endpoints and the real-time segment's
// name of a service name, and the check of an address the service is asked to bind.
// Thread safety: free functions; runtime_dir() reads the environment (do not setenv concurrently),
// the others are pure and safe from any thread.
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

namespace forcefield::client {

inline constexpr std::string_view kDefaultServiceName = "default";
/// Longest service or set name, bytes ([A-Za-z0-9_.-], 1 … 31).
inline constexpr size_t kMaxNameBytes = 31;

/// What a service named `name` listens on by default. Thread safety: a plain value.
struct ServiceEndpoints {
  std::string ingest;   // ipc://<runtime folder>/<name>.ingest (ZeroMQ PULL at the service)
  std::string control;  // ipc://<runtime folder>/<name>.control (ZeroMQ REP at the service)
  std::string segment;  // /forcefield-<uid>-<name> (POSIX shared memory, for shm_open)
};

/// Throws ClientError{kInvalidArgument} naming `what` ("service name", "set name") unless `name` is
/// 1 … 31 bytes of [A-Za-z0-9_.-].
void validate_name(std::string_view name, std::string_view what);
inline void validate_service_name(std::string_view name) { validate_name(name, "service name"); }

/// The runtime folder: $XDG_RUNTIME_DIR/forcefield when XDG_RUNTIME_DIR is set (and not empty),
/// else /tmp/forcefield-<uid>; created by ensure_private_dir().
std::filesystem::path runtime_dir();

/// Creates `dir` (its parent must exist) with mode 0700 if it does not exist, then refuses it
/// (ClientError{kUnsafePath}, a sentence saying what is wrong and what to do) unless it is a real
/// directory — not a symbolic link — owned by this user with no group or other permission bits.
/// Returns `dir`.
std::filesystem::path ensure_private_dir(const std::filesystem::path& dir);

/// "/forcefield-<uid>-<name>" (validates the name).
std::string default_segment_name(std::string_view service_name);

/// The endpoints of docs/protocol.md for `service_name` (validates it; creates and checks the
/// runtime folder). Throws ClientError{kBadAddress} if an ipc path would exceed the 107 bytes a
/// Unix socket path can hold.
ServiceEndpoints default_endpoints(std::string_view service_name = kDefaultServiceName);

/// Checks an address a service is asked to bind (--ingest, --control). Accepted as local:
/// ipc://PATH (a file-system socket) and tcp://127.0.0.1:PORT, tcp://localhost:PORT,
/// tcp://[::1]:PORT (PORT 1 … 65535, or * for one the system picks); returns std::nullopt.
/// Anything else that is a tcp:// address, or an abstract ipc://@NAME socket (no file
/// permissions: every local user can connect), is refused with ClientError{kBadAddress} unless
/// allow_remote, and then returns the warning to print. Other transports (inproc, pgm, …) and
/// text that is not an endpoint are always refused.
std::optional<std::string> check_bind_address(std::string_view endpoint, bool allow_remote);

}  // namespace forcefield::client
