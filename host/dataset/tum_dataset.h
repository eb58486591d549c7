#pragma once
// Depth datasets in the TUM RGB-D layout (https://cvg.cit.tum.de/data/datasets/rgbd-dataset):
//
//   <dir>/depth.txt        "timestamp_s path" per line, path relative to <dir> (depth/<t>.png)
//   <dir>/groundtruth.txt  "timestamp_s tx ty tz qx qy qz qw" per line: T_W_C, camera → world,
//                          translation in metres, unit quaternion (Hamilton, x y z w)
//   <dir>/camera.json      {"width", "height", "fx", "fy", "cx", "cy", "depth_scale"} and the
//                          optional "min_depth_m", "max_depth_m" (forcefield's addition: TUM
//                          itself documents the intrinsics on its web page)
//   <dir>/depth/*.png      16-bit single-channel, raw = depth_m · depth_scale, 0 = invalid
//
// In the text files '#' comment lines and blank lines are skipped, a UTF-8 byte-order mark is
// skipped; fields are separated by spaces, tabs or commas. In depth.txt the path is the rest of
// the line after the timestamp (file names may contain spaces; trailing blanks are dropped) and
// must stay inside <dir> (TumReadOptions::allow_outside_paths lifts that).
//
// Errors and warnings (docs/datasets.md says why):
//   errors   — anything missing or malformed; a depth.txt path outside <dir>; a quaternion whose
//              norm is off 1 by more than kQuaternionNormTolerance, a translation beyond
//              kMaxPoseTranslation_m (pose_from_tum); a principal point more than
//              kMaxPrincipalPointOutside image sizes outside the image; fx, fy ≤ 0; depth_scale ≤ 0;
//   warnings — a principal point outside the image but within that bound (cropped images have
//              one), returned in TumDataset::warnings for the caller to print.
// All errors are forcefield::Error: kDataset (file path and, for text files, "line N" in the
// message) for missing or malformed input, kInvalidArgument naming the option (e.g. "--fx") for a
// bad CameraOverrides value, kIo for failed writes.
//
// Threading: free functions without shared state; safe to call from any thread.

#include <cstddef>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "forcefield/camera.h"

namespace forcefield {

/// Largest |Δt| for a depth frame and a groundtruth pose to be associated (TUM associate.py's
/// default --max_difference). Pairs must satisfy |Δt| < this, strictly, as associate.py does.
inline constexpr double kTumMaxTimeDifference_s = 0.02;

/// How far the principal point may lie outside the image, in image sizes: cx in [−k·w, (1 + k)·w]
/// and cy in [−k·h, (1 + k)·h] with k = 1, i.e. [−w, 2w]. A principal point outside the image is
/// real for crops of a larger sensor (a warning); one more than an image size outside is a value in
/// the wrong unit or of another resolution, which fuses nothing (an error).
inline constexpr double kMaxPrincipalPointOutside = 1.0;

/// The depth camera of a dataset.
struct CameraInfo {
  Intrinsics K;
  double depth_scale = 0;             // raw depth units per metre (1000 = mm, 5000 = TUM)
  std::optional<double> min_depth_m;  // optional valid range of the sensor, metres
  std::optional<double> max_depth_m;
};

/// Values that replace those of camera.json (e.g. from command-line flags). Without a
/// camera.json, width, height, fx, fy, cx, cy and depth_scale must all be given here. Messages
/// about an overridden value name its option, camera_override_option(key).
struct CameraOverrides {
  std::optional<int> width, height;
  std::optional<double> fx, fy, cx, cy;
  std::optional<double> depth_scale;
  std::optional<double> min_depth_m, max_depth_m;
};

/// The `forcefield fuse` option that overrides a camera.json key: "fx" → "--fx", "depth_scale" →
/// "--depth-scale", "min_depth_m" → "--min-depth-m" (likewise fy, cx, cy, max_depth_m), or "" for
/// "width" and "height", which no option sets. The fuse command must declare exactly these.
std::string camera_override_option(std::string_view key);

/// How load_tum_dataset reads a dataset.
struct TumReadOptions {
  CameraOverrides camera;  // replace camera.json's values
  /// Accept depth.txt paths that are absolute or lead outside the dataset directory (after
  /// resolving "..", and symbolic links with std::filesystem::weakly_canonical). Without it such a
  /// path is Error{kDataset} naming the file and line (`forcefield fuse --allow-outside-paths`).
  bool allow_outside_paths = false;
};

/// One depth frame with its associated groundtruth pose.
struct DatasetFrame {
  double timestamp_s = 0;                               // the depth frame's timestamp
  std::filesystem::path depth_path;                     // dataset dir / the path of depth.txt
  Eigen::Matrix4d T_W_C = Eigen::Matrix4d::Identity();  // pose at the associated groundtruth stamp
};

struct TumDataset {
  std::filesystem::path dir;
  CameraInfo camera;
  std::vector<DatasetFrame> frames;   // sorted by timestamp_s
  size_t dropped_unassociated = 0;    // depth frames with no pose within kTumMaxTimeDifference_s
  std::vector<std::string> warnings;  // what is suspicious but usable (see the top), for the user
};

/// Reads camera.json (if it exists) and applies `overrides`. Validates the intrinsics (the
/// principal point against kMaxPrincipalPointOutside), depth_scale > 0 and
/// 0 ≤ min_depth_m < max_depth_m. Error{kDataset} names the file and the offending key (unknown,
/// missing, wrong type, bad value) or, without the file, the missing values and the options that
/// could give them; Error{kInvalidArgument} names the option of a bad overridden value. Warnings
/// (see the top) are appended to `warnings` when given.
CameraInfo load_camera_info(const std::filesystem::path& camera_json, const CameraOverrides& overrides = {},
                            std::vector<std::string>* warnings = nullptr);

/// Loads camera.json, depth.txt and groundtruth.txt of `dir` and associates each depth frame with
/// a pose (see associate_timestamps). Checks that every listed depth image exists, but does not
/// read the images. Error{kDataset} for anything missing or malformed, also when no frame at all
/// can be associated, and for a depth.txt path outside `dir` (see TumReadOptions).
TumDataset load_tum_dataset(const std::filesystem::path& dir, const TumReadOptions& options);
/// load_tum_dataset with only camera overrides (paths confined to `dir`).
TumDataset load_tum_dataset(const std::filesystem::path& dir, const CameraOverrides& overrides = {});

/// TUM associate.py: all pairs (i, j) with |first_s[i] − second_s[j]| < max_difference_s, taken
/// greedily by increasing |Δt| (ties by first_s, then second_s), each index used at most once.
/// Returns index pairs sorted by first_s[i].
std::vector<std::pair<size_t, size_t>> associate_timestamps(std::span<const double> first_s,
                                                            std::span<const double> second_s,
                                                            double max_difference_s = kTumMaxTimeDifference_s);

/// Reads a depth image: a single-channel 16-bit PNG (depth_m = raw / depth_scale, raw 0 → 0) or a
/// single-channel 32-bit float TIFF already in metres (depth_scale unused). Error{kDataset}
/// naming the file if it is missing, undecodable or of another type; Error{kImageSizeMismatch}
/// naming the file and both sizes if `expect` is given and its width × height differ (for a PNG
/// checked from its header, before any pixel memory is allocated). An image too large to hold in
/// memory is Error{kDataset} saying how many bytes its size asks for.
DepthImage load_depth_png(const std::filesystem::path& file, double depth_scale, const Intrinsics* expect = nullptr);

/// Writes a dataset that load_tum_dataset (and the TUM tools) read back: depth/<t>.png (16-bit,
/// raw = round(depth_m · depth_scale); NaN, ±inf, ≤ 0 or beyond 65535 raw → 0), depth.txt and
/// groundtruth.txt (timestamps %.6f, both files use the same stamps) and camera.json.
/// poses[i] = (timestamp_s, T_W_C) belongs to depth_m[i]. Error{kInvalidArgument} for a count
/// mismatch, a bad depth_scale or range, a negative/non-finite or duplicate (at %.6f) timestamp;
/// kInvalidIntrinsics / kInvalidPose / kImageSizeMismatch for bad camera, pose or image; kIo if
/// a file cannot be written.
void write_tum_dataset(const std::filesystem::path& dir, const CameraInfo& camera,
                       const std::vector<std::pair<double, Eigen::Matrix4d>>& poses,
                       const std::vector<DepthImage>& depth_m);

}  // namespace forcefield
