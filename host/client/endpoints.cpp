#include "client/endpoints.h"

#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "client/client_error.h"

namespace forcefield::client {
namespace {

std::string octal_mode(mode_t mode) {
  char text[8];
  std::snprintf(text, sizeof text, "%04o", static_cast<unsigned>(mode & 07777));
  return text;
}

bool is_name_char(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
}

// The bytes of a Unix socket path (sun_path holds 108 including the NUL).
constexpr size_t kMaxIpcPathBytes = sizeof(sockaddr_un::sun_path) - 1;

bool parse_port(std::string_view text) {
  if (text == "*") return true;
  if (text.empty() || text.size() > 5 || text.front() == '0') return false;
  unsigned value = 0;
  for (const char c : text) {
    if (c < '0' || c > '9') return false;
    value = value * 10 + static_cast<unsigned>(c - '0');
  }
  return value >= 1 && value <= 65535;
}

}  // namespace

void validate_name(std::string_view name, std::string_view what) {
  const std::string accepted = " (accepted: 1 to " + std::to_string(kMaxNameBytes) + " bytes of A-Z a-z 0-9 _ . -)";
  if (name.empty()) throw ClientError(ClientFailure::kInvalidArgument, std::string(what) + " is empty" + accepted);
  if (name.size() > kMaxNameBytes) {
    throw ClientError(ClientFailure::kInvalidArgument, std::string(what) + " '" + std::string(name) + "' has " +
                                                           std::to_string(name.size()) + " bytes" + accepted);
  }
  for (const char c : name) {
    if (!is_name_char(c)) {
      throw ClientError(ClientFailure::kInvalidArgument,
                        std::string(what) + " '" + std::string(name) + "' contains a character other than" + accepted);
    }
  }
}

std::filesystem::path ensure_private_dir(const std::filesystem::path& dir) {
  const std::string shown = dir.string();
  bool created = false;
  if (::mkdir(shown.c_str(), 0700) == 0) {
    created = true;
  } else if (errno != EEXIST) {
    const int e = errno;
    throw ClientError(ClientFailure::kUnsafePath, "cannot create the runtime folder " + shown + ": " +
                                                      std::strerror(e) +
                                                      (e == ENOENT ? " (its parent folder does not exist)" : ""));
  }
  // The umask may have removed owner bits from a folder we created; set exactly 0700.
  if (created && ::chmod(shown.c_str(), 0700) != 0) throw_system_error("chmod 0700 " + shown, errno);
  struct stat st {};
  if (::lstat(shown.c_str(), &st) != 0) throw_system_error("lstat " + shown, errno);
  if (S_ISLNK(st.st_mode)) {
    throw ClientError(ClientFailure::kUnsafePath,
                      "the runtime folder " + shown +
                          " is a symbolic link; refused, since whoever made it chooses where the sockets go "
                          "(remove it and run again)");
  }
  if (!S_ISDIR(st.st_mode)) {
    throw ClientError(ClientFailure::kUnsafePath,
                      "the runtime folder " + shown + " exists and is not a folder (remove it and run again)");
  }
  if (st.st_uid != ::geteuid()) {
    throw ClientError(ClientFailure::kUnsafePath, "the runtime folder " + shown + " is owned by uid " +
                                                      std::to_string(st.st_uid) + ", not by this user (uid " +
                                                      std::to_string(::geteuid()) +
                                                      "); refused, since its owner controls the sockets in it");
  }
  if ((st.st_mode & 077) != 0) {
    throw ClientError(ClientFailure::kUnsafePath,
                      "the runtime folder " + shown + " has mode " + octal_mode(st.st_mode) +
                          ", which lets other users reach the service's sockets; it must be 0700 (chmod 700 " + shown +
                          ")");
  }
  return dir;
}

std::filesystem::path runtime_dir() {
  const char* xdg = std::getenv("XDG_RUNTIME_DIR");
  if (xdg != nullptr && xdg[0] != '\0') {
    const std::filesystem::path base(xdg);
    if (!base.is_absolute()) {
      throw ClientError(ClientFailure::kUnsafePath, "XDG_RUNTIME_DIR='" + std::string(xdg) +
                                                        "' is not an absolute path; set it to one or unset it");
    }
    return ensure_private_dir(base / "forcefield");
  }
  return ensure_private_dir(std::filesystem::path("/tmp") / ("forcefield-" + std::to_string(::geteuid())));
}

std::string default_segment_name(std::string_view service_name) {
  validate_service_name(service_name);
  return "/forcefield-" + std::to_string(::geteuid()) + "-" + std::string(service_name);
}

ServiceEndpoints default_endpoints(std::string_view service_name) {
  validate_service_name(service_name);
  const std::filesystem::path dir = runtime_dir();
  ServiceEndpoints e;
  for (const auto& [target, suffix] : {std::pair{&e.ingest, ".ingest"}, std::pair{&e.control, ".control"}}) {
    const std::string path = (dir / (std::string(service_name) + suffix)).string();
    if (path.size() > kMaxIpcPathBytes) {
      throw ClientError(ClientFailure::kBadAddress,
                        "the socket path " + path + " has " + std::to_string(path.size()) + " bytes, more than the " +
                            std::to_string(kMaxIpcPathBytes) +
                            " a Unix socket path holds; set XDG_RUNTIME_DIR to a shorter folder or pass the endpoint");
    }
    *target = "ipc://" + path;
  }
  e.segment = default_segment_name(service_name);
  return e;
}

std::optional<std::string> check_bind_address(std::string_view endpoint, bool allow_remote) {
  const std::string shown(endpoint);
  const std::string local_forms = "ipc://PATH or tcp://127.0.0.1:PORT";
  if (endpoint.rfind("ipc://", 0) == 0) {
    const std::string_view path = endpoint.substr(6);
    if (path.empty()) throw ClientError(ClientFailure::kBadAddress, "'" + shown + "' has no socket path");
    if (path.front() == '@') {
      if (!allow_remote) {
        throw ClientError(ClientFailure::kBadAddress,
                          "'" + shown +
                              "' is an abstract socket, which has no file permissions: any local user could send "
                              "frames and requests; use " +
                              local_forms + ", or pass --allow-remote");
      }
      return "binding '" + shown + "', an abstract socket without file permissions: any local user can connect";
    }
    if (path.size() > kMaxIpcPathBytes) {
      throw ClientError(ClientFailure::kBadAddress, "'" + shown + "': the socket path has " +
                                                        std::to_string(path.size()) + " bytes, more than the " +
                                                        std::to_string(kMaxIpcPathBytes) + " a Unix socket holds");
    }
    return std::nullopt;
  }
  if (endpoint.rfind("tcp://", 0) != 0) {
    throw ClientError(
        ClientFailure::kBadAddress,
        "'" + shown + "' is not an endpoint the service can bind; use " + local_forms +
            (endpoint.find("://") == std::string_view::npos ? "" : " (only ipc:// and tcp:// are served)"));
  }
  const std::string_view address = endpoint.substr(6);
  const size_t colon = address.rfind(':');
  if (colon == std::string_view::npos || colon == 0 || !parse_port(address.substr(colon + 1))) {
    throw ClientError(ClientFailure::kBadAddress,
                      "'" + shown + "' has no valid port; use tcp://HOST:PORT with PORT in 1 … 65535 (or *)");
  }
  const std::string_view host = address.substr(0, colon);
  if (host == "127.0.0.1" || host == "localhost" || host == "[::1]") return std::nullopt;
  if (!allow_remote) {
    throw ClientError(ClientFailure::kBadAddress,
                      "'" + shown +
                          "' is not a loopback address: other hosts could send frames and requests, which carry no "
                          "authentication; use " +
                          local_forms + ", or pass --allow-remote");
  }
  return "binding '" + shown +
         "', which other hosts may reach: the ingest and control planes have no authentication or encryption";
}

}  // namespace forcefield::client
