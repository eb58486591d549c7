// OutputDir (host/util/output_dir.h): the target is the old output or the new one, never a mix;
// what is not a forcefield output, or is protected, is refused before anything is written.
#include <sys/stat.h>

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <limits>
#include <map>
#include <string>

#include "temp_dir.h"
#include "util/output_dir.h"

namespace forcefield {
namespace {

namespace fs = std::filesystem;
using test::error_message;
using test::read_bytes;
using test::TempDir;
using test::write_text;

/// Every file under `dir` (relative path → bytes), to compare a folder before and after.
std::map<std::string, std::string> snapshot(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = read_bytes(e.path());
  }
  return files;
}

/// Names in `parent` other than `keep` (left-over staging folders would show here).
std::vector<std::string> others(const fs::path& parent, const std::string& keep) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(parent)) {
    if (e.path().filename() != keep) names.push_back(e.path().filename().string());
  }
  return names;
}

void write_two(const fs::path& target, const std::string& a, const std::string& b) {
  write_output_dir(target, "test", [&](const fs::path& dir) {
    write_text(dir / "a.txt", a);
    if (!b.empty()) write_text(dir / "sub" / "b.txt", b);
  });
}

TEST(OutputDir, WritesTheTargetWithItsMarkerAndNothingBeside) {
  TempDir tmp;
  write_two(tmp / "out", "one", "two");
  EXPECT_EQ(read_bytes(tmp / "out" / "a.txt"), "one");
  EXPECT_EQ(read_bytes(tmp / "out" / "sub" / "b.txt"), "two");
  EXPECT_HAS_SUBSTR(read_bytes(tmp / "out" / kOutputMarkerFile), "\"command\":\"test\"");
  EXPECT_TRUE(others(tmp.path(), "out").empty());
  EXPECT_TRUE(recognise_forcefield_output(tmp / "out").has_value());
}

TEST(OutputDir, ReplacesAPreviousOutputWholeSoStaleFilesGo) {
  TempDir tmp;
  write_two(tmp / "out", "one", "two");
  write_two(tmp / "out", "three", "");
  EXPECT_EQ(read_bytes(tmp / "out" / "a.txt"), "three");
  EXPECT_FALSE(fs::exists(tmp / "out" / "sub" / "b.txt"));  // a stale file of the first run
  EXPECT_TRUE(others(tmp.path(), "out").empty());           // the old output was removed
}

TEST(OutputDir, AFailedWriteLeavesThePreviousOutputByteIdentical) {
  TempDir tmp;
  write_two(tmp / "out", "one", "two");
  const auto before = snapshot(tmp / "out");
  const std::string msg = error_message(
      [&] {
        write_output_dir(tmp / "out", "test", [&](const fs::path& dir) {
          write_text(dir / "a.txt", "half of the new output");
          throw Error(ErrorCode::kIo, (dir / "sub" / "b.txt").string() + ": write failed: No space left on device");
        });
      },
      ErrorCode::kIo);
  EXPECT_HAS_SUBSTR(msg, (tmp / "out" / "sub" / "b.txt").string());  // named as in the target, not the staging
  EXPECT_HAS_SUBSTR(msg, "left unchanged");
  EXPECT_EQ(snapshot(tmp / "out"), before);
  EXPECT_TRUE(others(tmp.path(), "out").empty());  // the staging folder is gone
}

TEST(OutputDir, AFailedFirstWriteCreatesNothing) {
  TempDir tmp;
  const std::string msg = error_message(
      [&] { write_output_dir(tmp / "new", "test", [](const fs::path&) { throw Error(ErrorCode::kIo, "boom"); }); },
      ErrorCode::kIo);
  EXPECT_HAS_SUBSTR(msg, "was not created");
  EXPECT_TRUE(fs::is_empty(tmp.path()));
}

TEST(OutputDir, RefusesANonEmptyFolderThatIsNotAForcefieldOutput) {
  TempDir tmp;
  write_text(tmp / "mine" / "notes.txt", "precious");
  const std::string msg = error_message([&] { OutputDir out(tmp / "mine", "test"); }, ErrorCode::kIo);
  EXPECT_HAS_SUBSTR(msg, (tmp / "mine").string());
  EXPECT_HAS_SUBSTR(msg, "not a forcefield output");
  EXPECT_EQ(snapshot(tmp / "mine"), (std::map<std::string, std::string>{{"notes.txt", "precious"}}));
  EXPECT_TRUE(others(tmp.path(), "mine").empty());
}

TEST(OutputDir, AcceptsAnEmptyFolderAndOutputsWrittenBeforeTheMarker) {
  TempDir tmp;
  fs::create_directories(tmp / "empty");
  write_two(tmp / "empty", "x", "");
  EXPECT_EQ(read_bytes(tmp / "empty" / "a.txt"), "x");
  for (const auto& [name, files] :
       std::map<std::string, std::vector<std::string>>{{"volume", {"volume.json", "tsdf.npy", "weight.npy"}},
                                                       {"dataset", {"camera.json", "depth.txt", "groundtruth.txt"}}}) {
    for (const std::string& f : files) write_text(tmp / name / f, "{}");
    EXPECT_TRUE(recognise_forcefield_output(tmp / name).has_value()) << name;
    write_two(tmp / name, "new", "");
    EXPECT_EQ(read_bytes(tmp / name / "a.txt"), "new");
  }
  // One file of a layout is not enough.
  write_text(tmp / "partial" / "volume.json", "{}");
  EXPECT_FALSE(recognise_forcefield_output(tmp / "partial").has_value());
}

TEST(OutputDir, RefusesATargetWithAReadOnlyFileEvenAsRoot) {
  TempDir tmp;
  write_two(tmp / "out", "one", "two");
  const auto before = snapshot(tmp / "out");
  fs::permissions(tmp / "out" / "sub" / "b.txt", fs::perms::owner_read | fs::perms::group_read);
  const std::string msg = error_message([&] { write_two(tmp / "out", "three", ""); }, ErrorCode::kIo);
  EXPECT_HAS_SUBSTR(msg, (tmp / "out" / "sub" / "b.txt").string());
  EXPECT_HAS_SUBSTR(msg, "read-only");
  EXPECT_EQ(snapshot(tmp / "out"), before);
  EXPECT_TRUE(others(tmp.path(), "out").empty());
}

TEST(OutputDir, RefusesAReadOnlyParentEvenAsRoot) {
  TempDir tmp;
  write_two(tmp / "ro" / "out", "one", "two");
  const auto before = snapshot(tmp / "ro" / "out");
  fs::permissions(tmp / "ro", fs::perms::owner_read | fs::perms::owner_exec);
  const std::string msg = error_message([&] { write_two(tmp / "ro" / "out", "three", ""); }, ErrorCode::kIo);
  fs::permissions(tmp / "ro", fs::perms::owner_all);
  EXPECT_HAS_SUBSTR(msg, (tmp / "ro").string());
  EXPECT_EQ(snapshot(tmp / "ro" / "out"), before);
  EXPECT_TRUE(others(tmp / "ro", "out").empty());
}

TEST(OutputDir, RefusesAFileAsTargetOrParent) {
  TempDir tmp;
  write_text(tmp / "file", "not a folder");
  EXPECT_HAS_SUBSTR(error_message([&] { OutputDir out(tmp / "file", "test"); }, ErrorCode::kIo), "not a directory");
  EXPECT_HAS_SUBSTR(error_message([&] { OutputDir out(tmp / "file" / "out", "test"); }, ErrorCode::kIo),
                    (tmp / "file").string());
  EXPECT_EQ(read_bytes(tmp / "file"), "not a folder");
}

TEST(OutputDir, CreatesMissingParentsAndRemovesItsStagingWhenNotCommitted) {
  TempDir tmp;
  fs::path staging;
  {
    OutputDir out(tmp / "a" / "b" / "out", "test");
    staging = out.staging();
    EXPECT_TRUE(fs::is_directory(staging));
    EXPECT_EQ(staging.parent_path(), tmp / "a" / "b");
    write_text(staging / "x.txt", "x");
  }
  EXPECT_FALSE(fs::exists(staging));
  EXPECT_FALSE(fs::exists(tmp / "a" / "b" / "out"));
}

TEST(OutputDir, RemovesTheStagingFolderOfAProcessThatIsGone) {
  TempDir tmp;
  // pid_max is at most 2^22 on Linux, so no process has this id.
  const fs::path stale = tmp / ".out.tmp-999999999-deadbeef";
  write_text(stale / "tsdf.npy", "left by a run that was killed");
  write_text(tmp / ".other.tmp-999999999-deadbeef" / "x", "not ours");
  OutputDir out(tmp / "out", "test");
  EXPECT_FALSE(fs::exists(stale));
  EXPECT_TRUE(fs::exists(tmp / ".other.tmp-999999999-deadbeef" / "x"));
}

TEST(OutputDir, RefusesToReplaceAFolderHoldingAnInput) {
  TempDir tmp;
  write_two(tmp / "out", "one", "two");
  OutputDir out(tmp / "out", "test");
  EXPECT_HAS_SUBSTR(
      error_message([&] { out.protect_input(tmp / "out" / "sub", "--dataset"); }, ErrorCode::kInvalidArgument),
      "--dataset");
  EXPECT_HAS_SUBSTR(error_message([&] { out.protect_input(tmp / "out", "--dataset"); }, ErrorCode::kInvalidArgument),
                    "would replace it");
  out.protect_input(tmp / "elsewhere", "--dataset");  // beside the target: fine
  out.protect_input(tmp / "out2", "--dataset");       // a name that only starts like it: fine
}

TEST(OutputDir, RefusesWhenTheDiskHasLessFreeSpaceThanNeeded) {
  TempDir tmp;
  OutputDir out(tmp / "out", "test");
  out.require_free_space(1, "one byte");
  const std::string msg = error_message(
      [&] { out.require_free_space(std::numeric_limits<uint64_t>::max() / 2, "the volume"); }, ErrorCode::kIo);
  EXPECT_HAS_SUBSTR(msg, "not enough free space: the volume needs about");
  EXPECT_HAS_SUBSTR(msg, "available");
  EXPECT_HAS_SUBSTR(msg, (tmp / "out").string());
}

TEST(OutputDir, FormatsByteCounts) {
  EXPECT_EQ(format_bytes(512), "512 B");
  EXPECT_EQ(format_bytes(3 << 20), "3.0 MiB");
  EXPECT_EQ(format_bytes(uint64_t{8} << 30), "8.0 GiB");
}

}  // namespace
}  // namespace forcefield
