#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "dataset/tum_dataset.h"
#include "temp_dir.h"

namespace forcefield {
namespace {

using test::error_message;
using test::TempDir;
using test::write_text;

constexpr const char* kCameraJson =
    R"({"width": 4, "height": 3, "fx": 5.0, "fy": 6.0, "cx": 1.5, "cy": 1.0, "depth_scale": 5000})";

/// A 4x3 dataset with one valid depth PNG per listed frame; depth.txt and groundtruth.txt as given.
void make_dataset(const TempDir& dir, const std::string& depth_txt, const std::string& gt_txt,
                  const std::vector<std::string>& pngs) {
  write_text(dir / "camera.json", kCameraJson);
  write_text(dir / "depth.txt", depth_txt);
  write_text(dir / "groundtruth.txt", gt_txt);
  std::filesystem::create_directories(dir / "depth");
  for (const std::string& png : pngs) {
    ASSERT_TRUE(cv::imwrite((dir / png).string(), cv::Mat(3, 4, CV_16UC1, cv::Scalar(5000))));
  }
}

Eigen::Matrix4d make_pose(double angle, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  T.topRightCorner<3, 1>() = t;
  return T;
}

TEST(TumDataset, WriteThenLoadRoundTrips) {
  TempDir dir;
  CameraInfo cam;
  cam.K = Intrinsics{525.0, 524.5, 3.5, 2.25, 8, 6};  // principal point inside the 8x6 image
  cam.depth_scale = 5000;
  cam.min_depth_m = 0.1;
  cam.max_depth_m = 8.0;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<std::pair<double, Eigen::Matrix4d>> poses = {
      {1305031102.160407, make_pose(0.3, {0, 0, 1}, {0.1, -0.2, 1.5})},
      {1305031102.194330, make_pose(2.9, {1, 2, -1}, {-1.25, 0.5, 0.0})},
      {1305031102.226738, make_pose(3.14159, {0, 1, 0}, {2, 3, 4})},  // near π: qw ≈ 0
  };
  std::vector<DepthImage> depths;
  for (int f = 0; f < 3; ++f) {
    DepthImage d{8, 6, {}};
    for (int p = 0; p < 48; ++p) d.depth_m.push_back(0.5f + 0.0371f * static_cast<float>(p + 7 * f));
    d.depth_m[0] = 0.0f;
    d.depth_m[1] = static_cast<float>(nan);
    d.depth_m[2] = -1.0f;
    d.depth_m[3] = 20.0f;  // 100000 raw units > 65535
    d.depth_m[4] = std::numeric_limits<float>::infinity();
    depths.push_back(d);
  }
  write_tum_dataset(dir.path(), cam, poses, depths);

  const TumDataset ds = load_tum_dataset(dir.path());
  EXPECT_EQ(ds.dir, dir.path());
  EXPECT_EQ(ds.camera.K.width, 8);
  EXPECT_EQ(ds.camera.K.height, 6);
  EXPECT_EQ(ds.camera.K.fx, 525.0);
  EXPECT_EQ(ds.camera.K.fy, 524.5);
  EXPECT_EQ(ds.camera.K.cx, 3.5);
  EXPECT_EQ(ds.camera.K.cy, 2.25);
  EXPECT_EQ(ds.camera.depth_scale, 5000);
  EXPECT_EQ(ds.camera.min_depth_m, 0.1);
  EXPECT_EQ(ds.camera.max_depth_m, 8.0);
  EXPECT_EQ(ds.dropped_unassociated, 0u);
  ASSERT_EQ(ds.frames.size(), 3u);
  for (size_t f = 0; f < 3; ++f) {
    const DatasetFrame& frame = ds.frames[f];
    EXPECT_NEAR(frame.timestamp_s, poses[f].first, 1e-6);
    EXPECT_LT((frame.T_W_C - poses[f].second).cwiseAbs().maxCoeff(), 1e-6) << "frame " << f;
    const DepthImage d = load_depth_png(frame.depth_path, ds.camera.depth_scale, &ds.camera.K);
    ASSERT_EQ(d.width, 8);
    ASSERT_EQ(d.height, 6);
    for (size_t p = 0; p < 5; ++p) EXPECT_EQ(d.depth_m[p], 0.0f) << "invalid pixel " << p;
    for (size_t p = 5; p < 48; ++p) {
      EXPECT_NEAR(d.depth_m[p], depths[f].depth_m[p], 1.0 / cam.depth_scale) << "pixel " << p;
    }
  }
}

TEST(TumDataset, AssociatesNearestWithinWindowAndDropsTheRest) {
  TempDir dir;
  // Out of order, with comments, blank lines, CR LF, tabs and commas as TUM files may have.
  const std::string depth_txt =
      "# depth maps\n"
      "# timestamp filename\n"
      "\n"
      "0.0667 depth/c.png\r\n"
      "0.0000\tdepth/a.png\n"
      "   \n"
      "0.0333,depth/b.png\n"
      "0.5000 depth/e.png\n"  // nearest pose 0.3 s away: dropped
      "0.1000 depth/d.png\n";
  const std::string gt_txt =
      "# ground truth trajectory\n"
      "# timestamp tx ty tz qx qy qz qw\n"
      "0.005 1 0 0 0 0 0 1\n"
      "0.031 2 0 0 0 0 0 1\n"
      "# a comment between poses\n"
      "0.070 3 0 0 0 0 0 1\n"
      "0.098 4 0 0 0 0 0 1.0004\n"  // rounding within kQuaternionNormTolerance: normalised
      "0.300 5 0 0 0 0 0 1\n";
  make_dataset(dir, depth_txt, gt_txt, {"depth/a.png", "depth/b.png", "depth/c.png", "depth/d.png", "depth/e.png"});
  const TumDataset ds = load_tum_dataset(dir.path());
  ASSERT_EQ(ds.frames.size(), 4u);
  EXPECT_EQ(ds.dropped_unassociated, 1u);
  const double stamps[] = {0.0, 0.0333, 0.0667, 0.1};
  const char* names[] = {"a.png", "b.png", "c.png", "d.png"};
  for (size_t f = 0; f < 4; ++f) {
    EXPECT_EQ(ds.frames[f].timestamp_s, stamps[f]);
    EXPECT_EQ(ds.frames[f].depth_path, dir.path() / "depth" / names[f]);
    EXPECT_EQ(ds.frames[f].T_W_C(0, 3), static_cast<double>(f + 1));
    EXPECT_TRUE((ds.frames[f].T_W_C.topLeftCorner<3, 3>().isIdentity(1e-12)));
  }
}

TEST(TumDataset, AssociationIsGreedyByTimeDifferenceAndUsesEachStampOnce) {
  // Candidates: (1,0) 0.007, (0,0) 0.008, (1,1) 0.015. Greedy takes (1,0); the others then
  // reuse a stamp. (An optimal matching would take (0,0) and (1,1).)
  const std::vector<double> depth = {0.0, 0.015}, gt = {0.008, 0.03};
  const auto m = associate_timestamps(depth, gt);
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0], (std::pair<size_t, size_t>{1, 0}));

  // |Δt| < max strictly (exact binary fractions, no rounding).
  EXPECT_TRUE(associate_timestamps(std::vector<double>{0.0}, std::vector<double>{0.25}, 0.25).empty());
  EXPECT_EQ(associate_timestamps(std::vector<double>{0.0}, std::vector<double>{0.125}, 0.25).size(), 1u);

  // Output sorted by the first stamps although given unsorted.
  const std::vector<double> a = {3.0, 1.0, 2.0}, b = {1.001, 2.001, 2.999};
  const auto s = associate_timestamps(a, b);
  ASSERT_EQ(s.size(), 3u);
  EXPECT_EQ(s[0], (std::pair<size_t, size_t>{1, 0}));
  EXPECT_EQ(s[1], (std::pair<size_t, size_t>{2, 1}));
  EXPECT_EQ(s[2], (std::pair<size_t, size_t>{0, 2}));
}

TEST(TumDataset, CameraOverridesReplaceFileValuesOrStandInForAMissingFile) {
  TempDir dir;
  make_dataset(dir, "1.0 depth/a.png\n", "1.0 0 0 0 0 0 0 1\n", {"depth/a.png"});
  CameraOverrides o;
  o.fx = 7.0;
  o.max_depth_m = 3.5;
  const TumDataset ds = load_tum_dataset(dir.path(), o);
  EXPECT_EQ(ds.camera.K.fx, 7.0);
  EXPECT_EQ(ds.camera.K.fy, 6.0);
  EXPECT_EQ(ds.camera.max_depth_m, 3.5);
  EXPECT_FALSE(ds.camera.min_depth_m.has_value());

  std::filesystem::remove(dir / "camera.json");
  const std::string msg = error_message([&] { load_tum_dataset(dir.path(), o); }, ErrorCode::kDataset);
  EXPECT_HAS_SUBSTR(msg, "camera.json");
  EXPECT_HAS_SUBSTR(msg, "'width'");
  EXPECT_HAS_SUBSTR(msg, "'depth_scale'");

  CameraOverrides all{640, 480, 500.0, 500.0, 319.5, 239.5, 1000.0, std::nullopt, std::nullopt};
  const TumDataset ds2 = load_tum_dataset(dir.path(), all);
  EXPECT_EQ(ds2.camera.K.width, 640);
  EXPECT_EQ(ds2.camera.depth_scale, 1000.0);
}

/// Expects load_tum_dataset to fail with kDataset and a message naming `file` and `line N`.
void expect_line_error(const TempDir& dir, const std::string& file, int line, const std::string& also = "") {
  const std::string msg = error_message([&] { load_tum_dataset(dir.path()); }, ErrorCode::kDataset);
  EXPECT_HAS_SUBSTR(msg, (dir / file).string());
  EXPECT_HAS_SUBSTR(msg, "line " + std::to_string(line) + ":");
  EXPECT_HAS_SUBSTR(msg, also);
}

TEST(TumDatasetErrors, MalformedLinesNameFileAndLine) {
  TempDir dir;
  const std::string good_gt = "1.0 0 0 0 0 0 0 1\n";
  make_dataset(dir, "# c\n1.0 depth/a.png\n2.0\n", good_gt, {"depth/a.png"});
  expect_line_error(dir, "depth.txt", 3, "expected 'timestamp path'");

  write_text(dir / "depth.txt", "1.0 depth/a.png extra\n");
  expect_line_error(dir, "depth.txt", 1);

  write_text(dir / "depth.txt", "\n\n1.x depth/a.png\n");
  expect_line_error(dir, "depth.txt", 3, "'1.x'");

  write_text(dir / "depth.txt", "1.0 depth/a.png\n2.0 depth/missing.png\n");
  expect_line_error(dir, "depth.txt", 2, "missing.png");

  write_text(dir / "depth.txt", "1.0 depth/a.png\n1.0 depth/a.png\n");
  expect_line_error(dir, "depth.txt", 2, "duplicate timestamp");

  write_text(dir / "depth.txt", "1.0 depth/a.png\n");
  write_text(dir / "groundtruth.txt", "# h\n1.0 0 0 0 0 0 0 1\n1.1 0 0 0 0 0 1\n");
  expect_line_error(dir, "groundtruth.txt", 3, "got 7 fields");

  write_text(dir / "groundtruth.txt", "1.0 0 0 nan 0 0 0 1\n");
  expect_line_error(dir, "groundtruth.txt", 1, "tz");

  write_text(dir / "groundtruth.txt", "1.0 0 0 0 0 0 0 1\n\n2.0 0 0 0 0 0 0 0\n");  // zero quaternion
  expect_line_error(dir, "groundtruth.txt", 3, "quaternion");
}

TEST(TumDatasetErrors, MissingFilesAreNamed) {
  TempDir dir;
  make_dataset(dir, "1.0 depth/a.png\n", "1.0 0 0 0 0 0 0 1\n", {"depth/a.png"});
  for (const char* name : {"depth.txt", "groundtruth.txt", "camera.json"}) {
    const std::string saved = test::read_bytes(dir / name);
    std::filesystem::remove(dir / name);
    const std::string msg = error_message([&] { load_tum_dataset(dir.path()); }, ErrorCode::kDataset);
    EXPECT_HAS_SUBSTR(msg, (dir / name).string());
    write_text(dir / name, saved);
  }
  EXPECT_NO_THROW(load_tum_dataset(dir.path()));
  EXPECT_HAS_SUBSTR(error_message([&] { load_tum_dataset(dir / "nope"); }, ErrorCode::kDataset), "nope");
}

TEST(TumDatasetErrors, EmptyListsAndNoAssociationAreErrors) {
  TempDir dir;
  make_dataset(dir, "# only a comment\n", "1.0 0 0 0 0 0 0 1\n", {"depth/a.png"});
  EXPECT_HAS_SUBSTR(error_message([&] { load_tum_dataset(dir.path()); }, ErrorCode::kDataset), "no depth frames");
  write_text(dir / "depth.txt", "1.0 depth/a.png\n");
  write_text(dir / "groundtruth.txt", "\n");
  EXPECT_HAS_SUBSTR(error_message([&] { load_tum_dataset(dir.path()); }, ErrorCode::kDataset), "no poses");
  write_text(dir / "groundtruth.txt", "1.5 0 0 0 0 0 0 1\n");
  EXPECT_HAS_SUBSTR(error_message([&] { load_tum_dataset(dir.path()); }, ErrorCode::kDataset),
                    "none of the 1 depth frames");
}

TEST(TumDatasetErrors, CameraJsonProblemsNameTheKey) {
  TempDir dir;
  make_dataset(dir, "1.0 depth/a.png\n", "1.0 0 0 0 0 0 0 1\n", {"depth/a.png"});
  const auto camera_error = [&](const std::string& json) {
    write_text(dir / "camera.json", json);
    const std::string msg = error_message([&] { load_tum_dataset(dir.path()); }, ErrorCode::kDataset);
    EXPECT_HAS_SUBSTR(msg, (dir / "camera.json").string());
    return msg;
  };
  EXPECT_HAS_SUBSTR(camera_error(R"({"width": 4, "height": 3, "fx": 5, "fy": 6, "cx": 1, "cy": 1,
                               "depth_scale": 5000, "focal": 5})"),
                    "unknown key 'focal'");
  EXPECT_HAS_SUBSTR(camera_error(R"({"width": "4", "height": 3, "fx": 5, "fy": 6, "cx": 1, "cy": 1,
                               "depth_scale": 5000})"),
                    "'width' must be an integer");
  EXPECT_HAS_SUBSTR(camera_error(R"({"width": 4, "height": 3, "fx": 5, "fy": 6, "cx": 1, "cy": 1})"), "'depth_scale'");
  EXPECT_HAS_SUBSTR(camera_error(R"({"width": 4, "height": 3, "fx": -5, "fy": 6, "cx": 1, "cy": 1,
                               "depth_scale": 5000})"),
                    "fx");
  EXPECT_HAS_SUBSTR(camera_error(R"({"width": 4, "height": 3, "fx": 5, "fy": 6, "cx": 1, "cy": 1,
                               "depth_scale": 0})"),
                    "depth_scale");
  EXPECT_HAS_SUBSTR(camera_error(R"({"width": 4, "height": 3, "fx": 5, "fy": 6, "cx": 1, "cy": 1,
                               "depth_scale": 5000, "min_depth_m": 2, "max_depth_m": 1})"),
                    "max_depth_m");
  EXPECT_HAS_SUBSTR(camera_error(R"({"width": 4, "height": 3,)"), "invalid JSON");
  EXPECT_HAS_SUBSTR(camera_error("[1, 2]"), "object");
}

TEST(DepthPng, RejectsWrongBitDepthAndSize) {
  TempDir dir;
  const auto png8 = dir / "eight.png";
  ASSERT_TRUE(cv::imwrite(png8.string(), cv::Mat(3, 4, CV_8UC1, cv::Scalar(7))));
  std::string msg = error_message([&] { load_depth_png(png8, 1000); }, ErrorCode::kDataset);
  EXPECT_HAS_SUBSTR(msg, png8.string());
  EXPECT_HAS_SUBSTR(msg, "16-bit");

  const auto rgb16 = dir / "rgb16.png";
  ASSERT_TRUE(cv::imwrite(rgb16.string(), cv::Mat(3, 4, CV_16UC3, cv::Scalar(7, 8, 9))));
  EXPECT_HAS_SUBSTR(error_message([&] { load_depth_png(rgb16, 1000); }, ErrorCode::kDataset), "3 channel");

  const auto png16 = dir / "sixteen.png";
  cv::Mat raw(3, 4, CV_16UC1, cv::Scalar(0));
  raw.at<uint16_t>(1, 2) = 1234;
  ASSERT_TRUE(cv::imwrite(png16.string(), raw));
  const Intrinsics wrong{5, 5, 2, 2, 5, 3};
  msg = error_message([&] { load_depth_png(png16, 1000, &wrong); }, ErrorCode::kImageSizeMismatch);
  EXPECT_HAS_SUBSTR(msg, png16.string());
  EXPECT_HAS_SUBSTR(msg, "4x3");
  EXPECT_HAS_SUBSTR(msg, "5x3");

  const Intrinsics right{5, 5, 2, 2, 4, 3};
  const DepthImage d = load_depth_png(png16, 1000, &right);
  EXPECT_FLOAT_EQ(d.at(2, 1), 1.234f);
  EXPECT_EQ(d.at(0, 0), 0.0f);

  EXPECT_HAS_SUBSTR(error_message([&] { load_depth_png(dir / "absent.png", 1000); }, ErrorCode::kDataset),
                    "absent.png");
  const auto junk = dir / "junk.png";
  write_text(junk, "not a png");
  EXPECT_HAS_SUBSTR(error_message([&] { load_depth_png(junk, 1000); }, ErrorCode::kDataset), "junk.png");
}

TEST(DepthPng, ReadsFloatTiffInMetres) {
  TempDir dir;
  const auto tiff = dir / "depth.tiff";
  cv::Mat m(2, 3, CV_32FC1, cv::Scalar(1.25f));
  m.at<float>(1, 0) = 0.0f;
  ASSERT_TRUE(cv::imwrite(tiff.string(), m));
  const DepthImage d = load_depth_png(tiff, 5000);
  ASSERT_EQ(d.width, 3);
  ASSERT_EQ(d.height, 2);
  EXPECT_EQ(d.at(2, 0), 1.25f);
  EXPECT_EQ(d.at(0, 1), 0.0f);
}

TEST(TumDatasetWrite, RejectsBadInputAndReportsIoFailures) {
  TempDir dir;
  CameraInfo cam{Intrinsics{5, 5, 2, 1, 4, 3}, 1000, std::nullopt, std::nullopt};
  const DepthImage ok{4, 3, std::vector<float>(12, 1.0f)};
  const DepthImage small{3, 3, std::vector<float>(9, 1.0f)};
  const Eigen::Matrix4d I = Eigen::Matrix4d::Identity();
  error_message([&] { write_tum_dataset(dir / "a", cam, {{1.0, I}}, {ok, ok}); }, ErrorCode::kInvalidArgument);
  error_message([&] { write_tum_dataset(dir / "a", cam, {{1.0, I}}, {small}); }, ErrorCode::kImageSizeMismatch);
  error_message(
      [&] {
        write_tum_dataset(dir / "a", cam, {{1.0, I}, {1.0000001, I}}, {ok, ok});
      },
      ErrorCode::kInvalidArgument);
  Eigen::Matrix4d sheared = I;
  sheared(0, 1) = 0.5;
  error_message([&] { write_tum_dataset(dir / "a", cam, {{1.0, sheared}}, {ok}); }, ErrorCode::kInvalidPose);
  CameraInfo bad_scale = cam;
  bad_scale.depth_scale = 0;
  error_message([&] { write_tum_dataset(dir / "a", bad_scale, {{1.0, I}}, {ok}); }, ErrorCode::kInvalidArgument);

  write_text(dir / "file", "x");  // a regular file where the dataset directory should go
  const std::string msg = error_message(
      [&] {
        write_tum_dataset(dir / "file", cam, {{1.0, I}}, {ok});
      },
      ErrorCode::kIo);
  EXPECT_HAS_SUBSTR(msg, (dir / "file").string());
}

}  // namespace
}  // namespace forcefield
