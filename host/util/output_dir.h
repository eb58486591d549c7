#pragma once
// Output directories written atomically: what `forcefield fuse`, `render`, `demo` and `simulate`
// write, and what a service's save can use. The target is either the previous output or the new
// one, never a mix of the two:
//
//   1. before any work, the target is checked: its parent is (made) a writable directory, and the
//      target is absent, empty, or a previous forcefield output (it holds the marker file
//      `.forcefield-output`, a volume.json of format "forcefield-volume", or the files an older
//      forcefield wrote there) with no read-only file in it — anything else is refused with an
//      Error{kIo} naming the path, so a user's own folder is never replaced;
//   2. everything is written into a fresh staging folder beside the target
//      (`<parent>/.<name>.tmp-<pid>-<random>`, the same filesystem, so the swap is a rename);
//   3. commit() writes the marker, fsyncs every file and folder of the staging folder, then swaps
//      it into place (renameat2 RENAME_EXCHANGE where the filesystem has it, else old aside → new
//      in), fsyncs the parent and removes the old output. On any failure before the swap the
//      staging folder is removed and the target is untouched (byte-identical).
//
// Stale files of an earlier run (an old mesh.ply, slice_*.png) disappear because the new output
// is built from scratch.
//
// Threading: an OutputDir is used by one thread at a time. Different OutputDirs never share a
// staging folder (pid + random suffix), even for the same target in different processes; when two
// commit to the same target, the last commit wins and each leaves a complete output.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>

namespace forcefield {

/// The marker file every committed output holds: {"written_by": "forcefield", "command": …}.
inline constexpr const char* kOutputMarkerFile = ".forcefield-output";

/// What `dir` is, if it is a previous forcefield output ("a fuse output", "a volume", …), or
/// nullopt if it is not one (or not a directory). Recognises the marker, a volume.json of format
/// "forcefield-volume", and the layouts forcefield wrote before the marker existed (a volume:
/// volume.json + tsdf.npy + weight.npy; a dataset: camera.json + depth.txt + groundtruth.txt; a
/// demo: report.md + results.csv; a simulation: summary.csv starting "scenario,forces,").
std::optional<std::string> recognise_forcefield_output(const std::filesystem::path& dir);

/// "1.5 GiB", "12.0 MiB", "512 B".
std::string format_bytes(uint64_t bytes);

class OutputDir {
 public:
  /// Checks `target` (step 1 above) and creates the staging folder. `command` names the writer
  /// in the marker ("fuse", "render", …). `option` names where the path came from in messages
  /// ("--out"). Throws Error{kInvalidArgument} for an empty path, Error{kIo} naming the path for
  /// a target that cannot or must not be replaced.
  OutputDir(const std::filesystem::path& target, std::string command, std::string option = "--out");
  /// Removes the staging folder (and everything in it) unless commit() succeeded.
  ~OutputDir();
  OutputDir(const OutputDir&) = delete;
  OutputDir& operator=(const OutputDir&) = delete;

  /// The folder to write everything into (exists, empty at first).
  const std::filesystem::path& staging() const { return staging_; }
  /// The target as given.
  const std::filesystem::path& target() const { return target_; }

  /// Throws Error{kInvalidArgument} when `input` (an input the command reads, named by `option`,
  /// e.g. "--dataset") is the target or lies inside it: replacing the target would delete it.
  void protect_input(const std::filesystem::path& input, const std::string& option) const;

  /// Throws Error{kIo} when the filesystem that will hold the target has fewer than
  /// `bytes_needed` bytes available, saying how much `what` needs and how much is free.
  void require_free_space(uint64_t bytes_needed, const std::string& what) const;

  /// Re-checks the target, writes the marker, fsyncs and swaps the staging folder into place
  /// (step 3 above). Throws Error{kIo} naming the path on failure; the target is then unchanged.
  void commit();

  /// Runs `writer(staging())`, then commit(). A forcefield::Error thrown by `write` (or commit) is
  /// rethrown with the same code, the staging path in its message replaced by the target's, and
  /// a note that the target was left unchanged; the staging folder is removed.
  void write(const std::function<void(const std::filesystem::path& dir)>& writer);

 private:
  void check_target() const;

  std::filesystem::path target_;    // as given (for messages)
  std::filesystem::path resolved_;  // absolute, symlinks of the target itself resolved
  std::filesystem::path staging_;
  std::string command_, option_;
  bool committed_ = false;
};

/// The one-call form for a save: OutputDir(target, command).write(writer).
void write_output_dir(const std::filesystem::path& target, const std::string& command,
                      const std::function<void(const std::filesystem::path& dir)>& writer);

}  // namespace forcefield
