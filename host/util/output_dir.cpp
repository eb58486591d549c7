#include "util/output_dir.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <system_error>

#include <nlohmann/json.hpp>

#include "forcefield/error.h"

namespace forcefield {

namespace fs = std::filesystem;

namespace {

std::string errno_text(int e) { return std::strerror(e); }

[[noreturn]] void fail_io(const std::string& what) { throw Error(ErrorCode::kIo, what); }

bool is_file(const fs::path& p) {
  std::error_code ec;
  return fs::is_regular_file(p, ec);
}

std::string first_line(const fs::path& file) {
  std::ifstream in(file);
  std::string line;
  std::getline(in, line);
  return line;
}

/// A volume.json that says it is one (format "forcefield-volume").
bool is_forcefield_volume_json(const fs::path& file) {
  if (!is_file(file)) return false;
  std::ifstream in(file);
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return false;
  const auto format = j.find("format");
  return format != j.end() && format->is_string() && format->get<std::string>() == "forcefield-volume";
}

/// fsync of one file or folder; Error{kIo} naming it on failure (fsync is where a full disk can
/// first show on filesystems that allocate late, so its result matters).
void fsync_path(const fs::path& p, bool directory) {
  const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC | (directory ? O_DIRECTORY : 0));
  if (fd < 0) fail_io(p.string() + ": cannot open to sync: " + errno_text(errno));
  if (::fsync(fd) != 0) {
    const int e = errno;
    ::close(fd);
    fail_io(p.string() + ": fsync failed: " + errno_text(e));
  }
  ::close(fd);
}

/// fsyncs every regular file and folder under `root` (symbolic links are not followed), then root.
void sync_tree(const fs::path& root) {
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(root, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    const fs::file_status st = it->symlink_status(ec);
    if (ec) break;
    if (fs::is_regular_file(st)) fsync_path(it->path(), false);
    if (fs::is_directory(st)) fsync_path(it->path(), true);
  }
  if (ec) fail_io(root.string() + ": cannot list the folder to sync it: " + ec.message());
  fsync_path(root, true);
}

void write_marker(const fs::path& file, const std::string& command) {
  const nlohmann::json j = {{"written_by", "forcefield"}, {"command", command}, {"format_version", 1}};
  const std::string text = j.dump() + "\n";
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail_io(file.string() + ": cannot create: " + errno_text(errno));
  const ssize_t n = ::write(fd, text.data(), text.size());
  const int e = errno;
  ::close(fd);
  if (n != static_cast<ssize_t>(text.size())) {
    fail_io(file.string() + ": write failed" + (n < 0 ? ": " + errno_text(e) : std::string()));
  }
}

std::string random_suffix() {
  std::random_device rd;
  char text[16];
  std::snprintf(text, sizeof text, "%08x", static_cast<unsigned>(rd()));
  return text;
}

/// Removes `.<name>.tmp-<pid>-*` and `.<name>.old-<pid>-*` folders in `parent` whose process is
/// gone: what an interrupted run (Ctrl-C, kill) leaves behind, up to a whole volume's size.
void remove_stale_siblings(const fs::path& parent, const std::string& name) {
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(parent, ec)) {
    const std::string file = entry.path().filename().string();
    for (const std::string kind : {".tmp-", ".old-"}) {
      const std::string prefix = "." + name + kind;
      if (file.rfind(prefix, 0) != 0) continue;
      const size_t dash = file.find('-', prefix.size());
      if (dash == std::string::npos) continue;
      const std::string pid_text = file.substr(prefix.size(), dash - prefix.size());
      if (pid_text.empty() || pid_text.find_first_not_of("0123456789") != std::string::npos) continue;
      const long pid = std::strtol(pid_text.c_str(), nullptr, 10);
      if (pid <= 0 || pid == ::getpid()) continue;
      if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;  // still running (or not ours)
      std::error_code remove_ec;
      fs::remove_all(entry.path(), remove_ec);
    }
  }
}

std::string replace_all(std::string text, const std::string& from, const std::string& to) {
  if (from.empty()) return text;
  for (size_t pos = text.find(from); pos != std::string::npos; pos = text.find(from, pos + to.size())) {
    text.replace(pos, from.size(), to);
  }
  return text;
}

}  // namespace

std::optional<std::string> recognise_forcefield_output(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return std::nullopt;
  if (is_file(dir / kOutputMarkerFile)) return "a forcefield output";
  if (is_forcefield_volume_json(dir / "volume.json")) return "a forcefield volume";
  // Layouts written before the marker existed.
  auto all = [&](std::initializer_list<const char*> names) {
    for (const char* n : names) {
      if (!is_file(dir / n)) return false;
    }
    return true;
  };
  if (all({"volume.json", "tsdf.npy", "weight.npy"})) return "a forcefield volume (older format)";
  if (all({"camera.json", "depth.txt", "groundtruth.txt"})) return "a dataset written by forcefield render";
  if (all({"report.md", "results.csv"}) && first_line(dir / "results.csv").rfind("scheme,merge,", 0) == 0) {
    return "a forcefield demo output";
  }
  if (all({"summary.csv"}) && first_line(dir / "summary.csv").rfind("scenario,forces,", 0) == 0) {
    return "a forcefield simulate output";
  }
  return std::nullopt;
}

std::string format_bytes(uint64_t bytes) {
  char text[64];
  const double b = static_cast<double>(bytes);
  if (bytes >= (uint64_t{1} << 30)) {
    std::snprintf(text, sizeof text, "%.1f GiB", b / double(uint64_t{1} << 30));
  } else if (bytes >= (uint64_t{1} << 20)) {
    std::snprintf(text, sizeof text, "%.1f MiB", b / double(uint64_t{1} << 20));
  } else if (bytes >= 1024) {
    std::snprintf(text, sizeof text, "%.1f KiB", b / 1024.0);
  } else {
    std::snprintf(text, sizeof text, "%llu B", static_cast<unsigned long long>(bytes));
  }
  return text;
}

OutputDir::OutputDir(const fs::path& target, std::string command, std::string option)
    : target_(target), command_(std::move(command)), option_(std::move(option)) {
  if (target_.empty()) throw Error(ErrorCode::kInvalidArgument, option_ + ": the output directory path is empty");
  while (!target_.has_filename() && target_.has_parent_path() && target_ != target_.root_path()) {
    target_ = target_.parent_path();  // "out/vol/" → "out/vol"
  }
  const std::string where = option_ + " " + target_.string();
  std::error_code ec;
  resolved_ = fs::absolute(target_, ec).lexically_normal();
  if (ec) fail_io(where + ": cannot make the path absolute: " + ec.message());
  while (!resolved_.has_filename() && resolved_ != resolved_.root_path()) resolved_ = resolved_.parent_path();
  if (fs::is_symlink(resolved_, ec)) {
    // Replace what the link points to, not the link.
    resolved_ = fs::canonical(resolved_, ec);
    if (ec) fail_io(where + ": is a symbolic link that does not resolve: " + ec.message());
  }
  if (resolved_ == resolved_.root_path() || resolved_.filename() == "." || resolved_.filename() == "..") {
    fail_io(where + ": cannot replace the root or a '.'/'..' path; name a subdirectory");
  }

  const fs::path parent = resolved_.parent_path();
  if (!fs::exists(parent, ec)) {
    fs::create_directories(parent, ec);
    if (ec) fail_io(where + ": cannot create its parent directory " + parent.string() + ": " + ec.message());
  }
  if (!fs::is_directory(parent, ec)) {
    fail_io(where + ": " + parent.string() + " is not a directory, so it cannot hold the output");
  }
  if (::access(parent.c_str(), W_OK | X_OK) != 0) {
    fail_io(where + ": the parent directory " + parent.string() + " is not writable (" + errno_text(errno) + ")");
  }
  // A directory nobody may write to is refused even where the permission check passes (as root):
  // someone made it read-only on purpose.
  struct stat st {};
  if (::stat(parent.c_str(), &st) == 0 && (st.st_mode & 0222) == 0) {
    char mode[16];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    fail_io(where + ": the parent directory " + parent.string() + " is read-only (mode " + mode + ")");
  }
  check_target();

  const std::string name = resolved_.filename().string();
  remove_stale_siblings(parent, name);
  staging_ = parent / ("." + name + ".tmp-" + std::to_string(::getpid()) + "-" + random_suffix());
  if (::mkdir(staging_.c_str(), 0777) != 0) {
    fail_io(where + ": cannot create a folder in " + parent.string() + " (" + errno_text(errno) + ")");
  }
}

OutputDir::~OutputDir() {
  if (!staging_.empty()) {
    std::error_code ec;
    fs::remove_all(staging_, ec);
  }
}

void OutputDir::check_target() const {
  const std::string where = option_ + " " + target_.string();
  std::error_code ec;
  const fs::file_status st = fs::status(resolved_, ec);
  if (!fs::exists(st)) return;
  if (!fs::is_directory(st)) fail_io(where + ": exists and is not a directory");
  if (fs::is_empty(resolved_, ec)) return;
  if (!recognise_forcefield_output(resolved_)) {
    fail_io(where + ": is not empty and is not a forcefield output (no " + kOutputMarkerFile +
            " marker, volume.json or other file forcefield writes), so it is not replaced; choose a new or "
            "empty directory");
  }
  // The old output is removed after the swap: a read-only file or folder in it means someone
  // protected it (a permission check alone would not stop root), so it is left alone.
  auto check_writable = [&](const fs::path& p, const fs::file_status& s) {
    if (fs::is_symlink(s)) return;
    if ((s.permissions() & fs::perms::owner_write) == fs::perms::none) {
      fail_io(where + ": " + p.string() +
              " is read-only, so the previous output is not replaced (make it writable "
              "or choose another directory)");
    }
    if (fs::is_directory(s) && ::access(p.c_str(), W_OK | X_OK) != 0) {
      fail_io(where + ": " + p.string() + " is not writable (" + errno_text(errno) +
              "), so the previous output is not replaced");
    }
  };
  check_writable(resolved_, st);
  for (auto it = fs::recursive_directory_iterator(resolved_, ec); !ec && it != fs::recursive_directory_iterator();
       it.increment(ec)) {
    const fs::file_status s = it->symlink_status(ec);
    if (ec) break;
    check_writable(it->path(), s);
  }
  if (ec) fail_io(where + ": cannot list it: " + ec.message());
}

void OutputDir::protect_input(const fs::path& input, const std::string& option) const {
  std::error_code ec;
  const fs::path in = fs::weakly_canonical(fs::absolute(input, ec), ec);
  if (ec) return;  // an input that cannot be resolved is reported by its reader
  const fs::path out = fs::weakly_canonical(resolved_, ec);
  if (ec) return;
  auto o = out.begin();
  auto i = in.begin();
  for (; o != out.end() && i != in.end() && *o == *i; ++o, ++i) {
  }
  if (o == out.end()) {
    throw Error(ErrorCode::kInvalidArgument, option_ + " " + target_.string() + " holds " + option + " " +
                                                 input.string() + ": writing the output would replace it");
  }
}

void OutputDir::require_free_space(uint64_t bytes_needed, const std::string& what) const {
  const std::string where = option_ + " " + target_.string();
  std::error_code ec;
  const fs::space_info space = fs::space(staging_.empty() ? resolved_.parent_path() : staging_, ec);
  if (ec) fail_io(where + ": cannot determine the free space: " + ec.message());
  if (space.available < bytes_needed) {
    fail_io(where + ": not enough free space: " + what + " needs about " + format_bytes(bytes_needed) +
            ", the filesystem holding " + resolved_.parent_path().string() + " has " + format_bytes(space.available) +
            " available");
  }
}

void OutputDir::commit() {
  const std::string where = option_ + " " + target_.string();
  if (committed_ || staging_.empty()) throw Error(ErrorCode::kInvalidArgument, where + ": already committed");
  check_target();  // again: the target may have changed while the output was made
  write_marker(staging_ / kOutputMarkerFile, command_);
  sync_tree(staging_);

  const fs::path parent = resolved_.parent_path();
  std::error_code ec;
  fs::path old;  // where the previous output is after the swap
  if (!fs::exists(fs::symlink_status(resolved_, ec))) {
    if (::rename(staging_.c_str(), resolved_.c_str()) != 0) {
      fail_io(where + ": cannot move the new output into place: " + errno_text(errno));
    }
  } else if (::renameat2(AT_FDCWD, staging_.c_str(), AT_FDCWD, resolved_.c_str(), RENAME_EXCHANGE) == 0) {
    old = staging_;  // one atomic step: the target is the old output, then the new one
  } else if (errno == EINVAL || errno == ENOSYS || errno == ENOTSUP) {
    // A filesystem without RENAME_EXCHANGE: old aside, new in; the old comes back on failure.
    old = parent / ("." + resolved_.filename().string() + ".old-" + std::to_string(::getpid()) + "-" + random_suffix());
    if (::rename(resolved_.c_str(), old.c_str()) != 0) {
      fail_io(where + ": cannot move the previous output aside: " + errno_text(errno));
    }
    if (::rename(staging_.c_str(), resolved_.c_str()) != 0) {
      const int e = errno;
      ::rename(old.c_str(), resolved_.c_str());
      fail_io(where + ": cannot move the new output into place: " + errno_text(e));
    }
  } else {
    fail_io(where + ": cannot swap the new output into place: " + errno_text(errno));
  }
  committed_ = true;
  staging_.clear();
  try {
    fsync_path(parent, true);
  } catch (const Error& e) {
    std::fprintf(stderr, "forcefield: warning: %s (the new output is in place)\n", e.what());
  }
  if (!old.empty()) {
    fs::remove_all(old, ec);
    if (ec) {
      std::fprintf(stderr, "forcefield: warning: could not remove the previous output, moved to %s: %s\n",
                   old.string().c_str(), ec.message().c_str());
    }
  }
}

void OutputDir::write(const std::function<void(const fs::path& dir)>& writer) {
  const bool existed = fs::exists(resolved_);
  const std::string staging_text = staging_.string();
  const std::string note =
      " (" + option_ + " " + target_.string() + (existed ? " was left unchanged)" : " was not created)");
  try {
    writer(staging_);
    commit();
  } catch (const Error& e) {
    throw Error(e.code(), replace_all(e.what(), staging_text, target_.string()) + note, e.vk_result());
  } catch (const fs::filesystem_error& e) {
    throw Error(ErrorCode::kIo, replace_all(e.what(), staging_text, target_.string()) + note);
  }
}

void write_output_dir(const fs::path& target, const std::string& command,
                      const std::function<void(const fs::path& dir)>& writer) {
  OutputDir(target, command).write(writer);
}

}  // namespace forcefield
