// The TUM reader refuses what it cannot read exactly as written (docs/datasets.md): paths outside
// the dataset, non-unit quaternions, far translations, far principal points; messages name the
// file and line, or the option of an overridden value.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <tuple>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "dataset/tum_dataset.h"
#include "temp_dir.h"

namespace forcefield {
namespace {

namespace fs = std::filesystem;
using test::error_message;
using test::TempDir;
using test::write_text;

/// Expects `haystack` not to contain `needle`.
#define EXPECT_LACKS_SUBSTR(haystack, needle) \
  EXPECT_EQ(std::string(haystack).find(needle), std::string::npos) << "'" << (needle) << "' in: " << (haystack)

constexpr int kWidth = 4, kHeight = 3;

std::string camera_json(double cx = 1.5, double cy = 1.0) {
  return R"({"width": 4, "height": 3, "fx": 5.0, "fy": 6.0, "cx": )" + std::to_string(cx) + R"(, "cy": )" +
         std::to_string(cy) + R"(, "depth_scale": 5000})";
}

void write_png(const fs::path& file) {
  fs::create_directories(file.parent_path());
  ASSERT_TRUE(cv::imwrite(file.string(), cv::Mat(kHeight, kWidth, CV_16UC1, cv::Scalar(5000))));
}

/// A one-frame dataset in dir/"data" (so that dir itself is "outside" it).
fs::path make_dataset(const TempDir& dir, const std::string& depth_txt = "1.0 depth/a.png\n",
                      const std::string& gt_txt = "1.0 0 0 0 0 0 0 1\n") {
  const fs::path data = dir / "data";
  write_text(data / "camera.json", camera_json());
  write_text(data / "depth.txt", depth_txt);
  write_text(data / "groundtruth.txt", gt_txt);
  write_png(data / "depth" / "a.png");
  return data;
}

/// load_tum_dataset's kDataset message, expected to name `file` and "line N".
std::string line_error(const fs::path& data, const std::string& file, int line, const TumReadOptions& o = {}) {
  const std::string msg = error_message([&] { load_tum_dataset(data, o); }, ErrorCode::kDataset);
  EXPECT_HAS_SUBSTR(msg, (data / file).string() + ", line " + std::to_string(line) + ":");
  return msg;
}

TEST(TumStrictPaths, AbsolutePathsAreRefusedUnlessAllowed) {
  TempDir dir;
  const fs::path data = make_dataset(dir);
  write_png(dir / "elsewhere" / "b.png");
  const fs::path outside = dir / "elsewhere" / "b.png";
  write_text(data / "depth.txt", "1.0 depth/a.png\n2.0 " + outside.string() + "\n");
  write_text(data / "groundtruth.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n");
  const std::string msg = line_error(data, "depth.txt", 2);
  EXPECT_HAS_SUBSTR(msg, "is absolute");
  EXPECT_HAS_SUBSTR(msg, "--allow-outside-paths");

  TumReadOptions allow;
  allow.allow_outside_paths = true;
  const TumDataset ds = load_tum_dataset(data, allow);
  ASSERT_EQ(ds.frames.size(), 2u);
  EXPECT_EQ(ds.frames[1].depth_path, outside);
}

TEST(TumStrictPaths, DotDotMayNotLeaveTheDatasetButMayStayInside) {
  TempDir dir;
  const fs::path data = make_dataset(dir);
  write_png(dir / "elsewhere" / "b.png");
  write_text(data / "depth.txt", "1.0 ../elsewhere/b.png\n");
  EXPECT_HAS_SUBSTR(line_error(data, "depth.txt", 1), "leads outside the dataset directory");
  // Through a folder inside and back out: still outside.
  write_text(data / "depth.txt", "# c\n1.0 depth/../../elsewhere/b.png\n");
  line_error(data, "depth.txt", 2);

  write_text(data / "depth.txt", "1.0 depth/../depth/./a.png\n");
  EXPECT_EQ(load_tum_dataset(data).frames.size(), 1u);
  TumReadOptions allow;
  allow.allow_outside_paths = true;
  write_text(data / "depth.txt", "1.0 ../elsewhere/b.png\n");
  EXPECT_EQ(load_tum_dataset(data, allow).frames[0].depth_path, data / "../elsewhere/b.png");
}

TEST(TumStrictPaths, SymbolicLinksAreResolved) {
  TempDir dir;
  const fs::path data = make_dataset(dir);
  write_png(dir / "elsewhere" / "b.png");
  fs::create_symlink(dir / "elsewhere", data / "linked");  // a folder inside that points outside
  write_text(data / "depth.txt", "1.0 linked/b.png\n");
  EXPECT_HAS_SUBSTR(line_error(data, "depth.txt", 1), "outside");
  TumReadOptions allow;
  allow.allow_outside_paths = true;
  EXPECT_EQ(load_tum_dataset(data, allow).frames.size(), 1u);

  // A link inside that stays inside is fine, and so is a dataset folder reached through a link.
  fs::create_symlink(data / "depth", data / "alias");
  write_text(data / "depth.txt", "1.0 alias/a.png\n");
  EXPECT_EQ(load_tum_dataset(data).frames.size(), 1u);
  fs::create_directory_symlink(data, dir / "data_link");
  EXPECT_EQ(load_tum_dataset(dir / "data_link").frames.size(), 1u);
}

TEST(TumStrictPaths, FileNamesWithSpacesAreTheRestOfTheLine) {
  TempDir dir;
  const fs::path data = make_dataset(dir);
  write_png(data / "depth" / "frame one.png");
  write_png(data / "depth" / " two  spaces.png");
  // Trailing blanks and CR are not part of the name; the separators after the timestamp are skipped.
  write_text(data / "depth.txt", "1.0 depth/frame one.png  \r\n2.0\tdepth/ two  spaces.png\n");
  write_text(data / "groundtruth.txt", "1.0 0 0 0 0 0 0 1\n2.0 0 0 0 0 0 0 1\n");
  const TumDataset ds = load_tum_dataset(data);
  ASSERT_EQ(ds.frames.size(), 2u);
  EXPECT_EQ(ds.frames[0].depth_path, data / "depth" / "frame one.png");
  EXPECT_EQ(ds.frames[1].depth_path, data / "depth" / " two  spaces.png");

  // A name that does not exist says the whole rest of the line is the name.
  write_text(data / "depth.txt", "1.0 depth/a.png 1.0 rgb/a.png\n");
  EXPECT_HAS_SUBSTR(line_error(data, "depth.txt", 1), "the file name is the whole rest of the line");
  write_text(data / "depth.txt", "1.0\n");
  EXPECT_HAS_SUBSTR(line_error(data, "depth.txt", 1), "expected 'timestamp path'");
}

TEST(TumStrictFiles, ByteOrderMarkDirectoriesAndMissingDatasetsAreHandled) {
  TempDir dir;
  const fs::path data = make_dataset(dir,
                                     "\xEF\xBB\xBF"
                                     "1.0 depth/a.png\n",
                                     "\xEF\xBB\xBF# gt\n1.0 0 0 0 0 0 0 1\n");
  EXPECT_EQ(load_tum_dataset(data).frames.size(), 1u);

  fs::remove(data / "groundtruth.txt");
  fs::create_directory(data / "groundtruth.txt");
  EXPECT_HAS_SUBSTR(error_message([&] { load_tum_dataset(data); }, ErrorCode::kDataset),
                    (data / "groundtruth.txt").string() + ": is a directory");

  EXPECT_HAS_SUBSTR(error_message([&] { load_tum_dataset(dir / "absent"); }, ErrorCode::kDataset),
                    (dir / "absent").string() + ": dataset directory not found");
  write_text(dir / "a_file", "x");
  EXPECT_HAS_SUBSTR(error_message([&] { load_tum_dataset(dir / "a_file"); }, ErrorCode::kDataset),
                    (dir / "a_file").string() + ": is not a directory");
}

TEST(TumStrictPoses, NonUnitQuaternionsBeyondTheToleranceAreErrors) {
  TempDir dir;
  const fs::path data = make_dataset(dir);
  // Within the tolerance: rounding, normalised to the identity.
  const double inside = 1.0 + 0.5 * kQuaternionNormTolerance, outside = 1.0 + 2.0 * kQuaternionNormTolerance;
  write_text(data / "groundtruth.txt", "1.0 0 0 0 0 0 0 " + std::to_string(inside) + "\n");
  const TumDataset ds = load_tum_dataset(data);
  EXPECT_TRUE((ds.frames[0].T_W_C.topLeftCorner<3, 3>().isIdentity(1e-12)));

  write_text(data / "groundtruth.txt", "# h\n1.0 0 0 0 0 0 0 " + std::to_string(outside) + "\n");
  std::string msg = line_error(data, "groundtruth.txt", 2);
  EXPECT_HAS_SUBSTR(msg, "quaternion");
  EXPECT_HAS_SUBSTR(msg, "not 1 within");
  write_text(data / "groundtruth.txt", "1.0 0 0 0 0 0 0 2\n");  // once normalised silently
  EXPECT_HAS_SUBSTR(line_error(data, "groundtruth.txt", 1), "has norm 2");
  write_text(data / "groundtruth.txt", "1.0 0 0 0 0.6 0 0 0.6\n");  // norm 0.85
  line_error(data, "groundtruth.txt", 1);
}

TEST(TumStrictPoses, TranslationsBeyondTheBoundAreErrors) {
  TempDir dir;
  const fs::path data = make_dataset(dir);
  const double near_m = 0.9 * kMaxPoseTranslation_m, far_m = 1.5 * kMaxPoseTranslation_m;
  write_text(data / "groundtruth.txt", "1.0 0 " + std::to_string(near_m) + " 0 0 0 0 1\n");
  EXPECT_EQ(load_tum_dataset(data).frames[0].T_W_C(1, 3), near_m);
  write_text(data / "groundtruth.txt", "1.0 0 " + std::to_string(far_m) + " 0 0 0 0 1\n");
  const std::string msg = line_error(data, "groundtruth.txt", 1);
  EXPECT_HAS_SUBSTR(msg, "translation");
  EXPECT_HAS_SUBSTR(msg, "kMaxPoseTranslation_m");
}

TEST(TumStrictCamera, PrincipalPointFarOutsideIsAnErrorJustOutsideAWarning) {
  TempDir dir;
  const fs::path data = make_dataset(dir);
  EXPECT_TRUE(load_tum_dataset(data).warnings.empty());
  // Bounds for a 4x3 image: cx in [-4, 8], cy in [-3, 6].
  write_text(data / "camera.json", camera_json(7.5, 1.0));  // outside the image, within the bound
  const TumDataset ds = load_tum_dataset(data);
  ASSERT_EQ(ds.warnings.size(), 1u);
  EXPECT_HAS_SUBSTR(ds.warnings[0], "'cx'");
  EXPECT_HAS_SUBSTR(ds.warnings[0], "outside the image");

  const std::vector<std::tuple<double, double, const char*>> far = {
      {-4.5, 1.0, "'cx'"}, {8.5, 1.0, "'cx'"}, {1.5, -3.5, "'cy'"}, {1.5, 6.5, "'cy'"}};
  for (const auto& [cx, cy, key] : far) {
    write_text(data / "camera.json", camera_json(cx, cy));
    const std::string msg = error_message([&] { load_tum_dataset(data); }, ErrorCode::kDataset);
    EXPECT_HAS_SUBSTR(msg, (data / "camera.json").string());
    EXPECT_HAS_SUBSTR(msg, key);
    EXPECT_HAS_SUBSTR(msg, "far outside the image");
  }
  write_text(data / "camera.json", camera_json());
  TumReadOptions o;
  o.camera.cy = 100.0;
  const std::string msg = error_message([&] { load_tum_dataset(data, o); }, ErrorCode::kInvalidArgument);
  EXPECT_HAS_SUBSTR(msg, "--cy");
  EXPECT_LACKS_SUBSTR(msg, "camera.json");
  o.camera.cy = -1.0;  // a warning naming the option
  const TumDataset warned = load_tum_dataset(data, o);
  ASSERT_EQ(warned.warnings.size(), 1u);
  EXPECT_HAS_SUBSTR(warned.warnings[0], "--cy");
}

TEST(TumStrictCamera, BadOverridesNameTheOptionNotCameraJson) {
  TempDir dir;
  const fs::path data = make_dataset(dir);
  struct Case {
    CameraOverrides o;
    const char* option;
  };
  std::vector<Case> cases(6);
  cases[0].o.fx = -1.0;
  cases[0].option = "--fx";
  cases[1].o.fy = 0.0;
  cases[1].option = "--fy";
  cases[2].o.depth_scale = 0.0;
  cases[2].option = "--depth-scale";
  cases[3].o.min_depth_m = -0.5;
  cases[3].option = "--min-depth-m";
  cases[4].o.min_depth_m = 2.0;  // with max 1 from the same command line: the maximum is blamed
  cases[4].o.max_depth_m = 1.0;
  cases[4].option = "--max-depth-m";
  cases[5].o.cx = -100.0;
  cases[5].option = "--cx";
  for (const Case& c : cases) {
    const std::string msg = error_message([&] { load_tum_dataset(data, c.o); }, ErrorCode::kInvalidArgument);
    EXPECT_HAS_SUBSTR(msg, std::string(c.option) + " ");
    EXPECT_LACKS_SUBSTR(msg, "camera.json");
  }
  // The same values in camera.json name the file and key instead.
  write_text(data / "camera.json",
             R"({"width": 4, "height": 3, "fx": -1, "fy": 6, "cx": 1, "cy": 1, "depth_scale": 5000})");
  const std::string msg = error_message([&] { load_tum_dataset(data); }, ErrorCode::kDataset);
  EXPECT_HAS_SUBSTR(msg, (data / "camera.json").string() + ": 'fx'");
  EXPECT_LACKS_SUBSTR(msg, "--fx");
  // A minimum given on the command line above camera.json's maximum blames the option.
  write_text(data / "camera.json",
             R"({"width": 4, "height": 3, "fx": 5, "fy": 6, "cx": 1, "cy": 1, "depth_scale": 5000, "max_depth_m": 1})");
  CameraOverrides min_only;
  min_only.min_depth_m = 2.0;
  EXPECT_HAS_SUBSTR(error_message([&] { load_tum_dataset(data, min_only); }, ErrorCode::kInvalidArgument),
                    "--min-depth-m must be < the maximum depth");
}

TEST(TumStrictCamera, MissingCameraJsonSuggestsOnlyOptionsThatExist) {
  TempDir dir;
  const fs::path data = make_dataset(dir);
  fs::remove(data / "camera.json");
  CameraOverrides o;
  o.fx = 5.0;
  const std::string msg = error_message([&] { load_tum_dataset(data, o); }, ErrorCode::kDataset);
  EXPECT_HAS_SUBSTR(msg, (data / "camera.json").string() + ": file not found");
  EXPECT_HAS_SUBSTR(msg, "'width' (only camera.json gives it)");
  EXPECT_HAS_SUBSTR(msg, "'height' (only camera.json gives it)");
  EXPECT_LACKS_SUBSTR(msg, "--width");
  EXPECT_LACKS_SUBSTR(msg, "--height");
  EXPECT_LACKS_SUBSTR(msg, "'fx'");  // given
  for (const char* key : {"fy", "cx", "cy", "depth_scale"}) {
    const std::string expected = std::string(key) + "' (or " + camera_override_option(key) + ")";
    EXPECT_HAS_SUBSTR(msg, std::string(1, '\'').append(expected));
  }
  EXPECT_EQ(camera_override_option("depth_scale"), "--depth-scale");
  EXPECT_EQ(camera_override_option("max_depth_m"), "--max-depth-m");
  EXPECT_EQ(camera_override_option("width"), "");
}

/// A PNG signature and IHDR chunk claiming `width` x `height`, then nothing decodable.
std::string png_header_only(uint32_t width, uint32_t height) {
  std::string s = "\x89PNG\r\n\x1a\n";
  s += std::string("\0\0\0\x0d", 4) + "IHDR";
  for (const uint32_t v : {width, height}) {
    for (int shift = 24; shift >= 0; shift -= 8) s += static_cast<char>((v >> shift) & 0xff);
  }
  s += std::string("\x10\0\0\0", 4) + std::string(4, '\0');  // 16-bit grey, a wrong CRC
  return s;
}

TEST(TumStrictImages, AHugePngHeaderIsRefusedBeforeDecoding) {
  TempDir dir;
  const fs::path png = dir / "huge.png";
  write_text(png, png_header_only(100000, 100000));
  const Intrinsics K{5, 5, 2, 1, kWidth, kHeight};
  const std::string msg = error_message([&] { load_depth_png(png, 1000, &K); }, ErrorCode::kImageSizeMismatch);
  EXPECT_HAS_SUBSTR(msg, png.string());
  EXPECT_HAS_SUBSTR(msg, "100000x100000 (PNG header)");
  EXPECT_HAS_SUBSTR(msg, "4x3");
  // Without a camera to compare with, decoding fails and the message still gives the size.
  EXPECT_HAS_SUBSTR(error_message([&] { load_depth_png(png, 1000); }, ErrorCode::kDataset), "100000x100000");
  fs::create_directories(dir / "dir.png");
  EXPECT_HAS_SUBSTR(error_message([&] { load_depth_png(dir / "dir.png", 1000); }, ErrorCode::kDataset),
                    "is a directory");
}

}  // namespace
}  // namespace forcefield
