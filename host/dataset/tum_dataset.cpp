#include "dataset/tum_dataset.h"

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <limits>
#include <new>
#include <numeric>
#include <set>
#include <string>
#include <system_error>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "dataset/io_detail.h"
#include "forcefield/error.h"

namespace forcefield {

namespace fs = std::filesystem;
using io_detail::fail;
using io_detail::fail_line;

namespace {

const std::vector<std::string_view> kCameraKeys = {"width", "height",      "fx",          "fy",         "cx",
                                                   "cy",    "depth_scale", "min_depth_m", "max_depth_m"};

__attribute__((format(printf, 1, 2))) std::string strprintf(const char* format, ...) {
  va_list args, copy;
  va_start(args, format);
  va_copy(copy, args);
  const int n = std::vsnprintf(nullptr, 0, format, copy);
  va_end(copy);
  std::string s(static_cast<size_t>(std::max(n, 0)) + 1, '\0');
  std::vsnprintf(s.data(), s.size(), format, args);
  va_end(args);
  s.resize(s.size() - 1);
  return s;
}

/// Camera values as read from camera.json, before overrides.
CameraOverrides read_camera_json(const fs::path& file) {
  const nlohmann::json j = io_detail::read_json_object(file);
  io_detail::json_reject_unknown_keys(j, kCameraKeys, file);
  CameraOverrides c;
  auto integer = [&](const char* key, std::optional<int>& out) {
    if (!j.contains(key)) return;
    const int64_t v = io_detail::json_integer(j, key, file);
    if (v <= 0 || v > std::numeric_limits<int>::max()) {
      fail(ErrorCode::kDataset, file,
           std::string("key '") + key + "' must be a positive int, got " + std::to_string(v));
    }
    out = static_cast<int>(v);
  };
  auto number = [&](const char* key, std::optional<double>& out) {
    if (j.contains(key)) out = io_detail::json_number(j, key, file);
  };
  integer("width", c.width);
  integer("height", c.height);
  number("fx", c.fx);
  number("fy", c.fy);
  number("cx", c.cx);
  number("cy", c.cy);
  number("depth_scale", c.depth_scale);
  number("min_depth_m", c.min_depth_m);
  number("max_depth_m", c.max_depth_m);
  return c;
}

}  // namespace

std::string camera_override_option(std::string_view key) {
  if (key == "width" || key == "height") return "";  // the image size comes only from camera.json
  std::string option = "--" + std::string(key);
  std::replace(option.begin(), option.end(), '_', '-');
  return option;
}

CameraInfo load_camera_info(const fs::path& camera_json, const CameraOverrides& overrides,
                            std::vector<std::string>* warnings) {
  std::error_code ec;
  const bool have_file = fs::exists(camera_json, ec);  // a directory there fails in read_json_object
  CameraOverrides v = have_file ? read_camera_json(camera_json) : CameraOverrides{};
  std::set<std::string_view> overridden;
  auto apply = [&](auto& value, const auto& override_value, std::string_view key) {
    if (!override_value) return;
    value = override_value;
    overridden.insert(key);
  };
  apply(v.width, overrides.width, "width");
  apply(v.height, overrides.height, "height");
  apply(v.fx, overrides.fx, "fx");
  apply(v.fy, overrides.fy, "fy");
  apply(v.cx, overrides.cx, "cx");
  apply(v.cy, overrides.cy, "cy");
  apply(v.depth_scale, overrides.depth_scale, "depth_scale");
  apply(v.min_depth_m, overrides.min_depth_m, "min_depth_m");
  apply(v.max_depth_m, overrides.max_depth_m, "max_depth_m");

  // Each missing key with what could give it: only camera.json, or also an option of fuse.
  std::string missing;
  auto need = [&](const auto& value, const char* key) {
    if (value) return;
    const std::string option = camera_override_option(key);
    missing += (missing.empty() ? "'" : ", '") + std::string(key) + "'" +
               (option.empty() ? " (only camera.json gives it)" : " (or " + option + ")");
  };
  need(v.width, "width");
  need(v.height, "height");
  need(v.fx, "fx");
  need(v.fy, "fy");
  need(v.cx, "cx");
  need(v.cy, "cy");
  need(v.depth_scale, "depth_scale");
  if (!missing.empty()) {
    fail(ErrorCode::kDataset, camera_json,
         have_file ? "missing key(s) " + missing : "file not found, and nothing else gives " + missing);
  }

  // A bad value is named where it came from: the option that overrode it, or camera.json's key.
  auto bad = [&](std::string_view key, const std::string& what) {
    if (overridden.count(key)) {
      const std::string option = camera_override_option(key);
      throw Error(ErrorCode::kInvalidArgument,
                  (option.empty() ? "camera override '" + std::string(key) + "'" : option) + " " + what);
    }
    fail(ErrorCode::kDataset, camera_json, "'" + std::string(key) + "' " + what);
  };
  CameraInfo info;
  info.K = Intrinsics{*v.fx, *v.fy, *v.cx, *v.cy, *v.width, *v.height};
  info.depth_scale = *v.depth_scale;
  info.min_depth_m = v.min_depth_m;
  info.max_depth_m = v.max_depth_m;
  if (info.K.width <= 0) bad("width", "must be > 0 pixels, got " + std::to_string(info.K.width));
  if (info.K.height <= 0) bad("height", "must be > 0 pixels, got " + std::to_string(info.K.height));
  if (!std::isfinite(info.K.fx) || info.K.fx <= 0)
    bad("fx", strprintf("must be finite and > 0 pixels, got %g", info.K.fx));
  if (!std::isfinite(info.K.fy) || info.K.fy <= 0)
    bad("fy", strprintf("must be finite and > 0 pixels, got %g", info.K.fy));
  auto principal_point = [&](const char* key, double c_px, int size_px, const char* size_key) {
    const double lo = -kMaxPrincipalPointOutside * size_px, hi = (1.0 + kMaxPrincipalPointOutside) * size_px;
    if (!std::isfinite(c_px) || c_px < lo || c_px > hi) {
      bad(key, strprintf("= %g px is far outside the image (%s %d px): it must lie in [%g, %g], at most one "
                         "image size outside (a value in another unit, or for another resolution?)",
                         c_px, size_key, size_px, lo, hi));
    }
    if (warnings && (c_px < -0.5 || c_px > size_px - 0.5)) {
      const std::string where =
          overridden.count(key) ? camera_override_option(key) : camera_json.string() + ": '" + std::string(key) + "'";
      warnings->push_back(
          strprintf("%s = %g px lies outside the image (0 .. %d px): right for a crop of a larger "
                    "sensor, wrong otherwise",
                    where.c_str(), c_px, size_px - 1));
    }
  };
  principal_point("cx", info.K.cx, info.K.width, "width");
  principal_point("cy", info.K.cy, info.K.height, "height");
  validate(info.K);  // the engine's own rule; everything it checks was named above
  if (!std::isfinite(info.depth_scale) || info.depth_scale <= 0) {
    bad("depth_scale", strprintf("must be finite and > 0 (raw units per metre), got %g", info.depth_scale));
  }
  const double lo = info.min_depth_m.value_or(0.0);
  if (!std::isfinite(lo) || lo < 0) bad("min_depth_m", strprintf("must be finite and >= 0 (metres), got %g", lo));
  if (info.max_depth_m && (!std::isfinite(*info.max_depth_m) || *info.max_depth_m <= lo)) {
    // Blame the value the user just gave when only the minimum was overridden.
    if (overridden.count("min_depth_m") && !overridden.count("max_depth_m") && std::isfinite(*info.max_depth_m)) {
      bad("min_depth_m", strprintf("must be < the maximum depth (%g m), got %g", *info.max_depth_m, lo));
    }
    bad("max_depth_m", strprintf("must be finite and > the minimum depth (%g m), got %g", lo, *info.max_depth_m));
  }
  return info;
}

std::vector<std::pair<size_t, size_t>> associate_timestamps(std::span<const double> first_s,
                                                            std::span<const double> second_s, double max_difference_s) {
  std::vector<size_t> second_order(second_s.size());
  std::iota(second_order.begin(), second_order.end(), size_t{0});
  std::sort(second_order.begin(), second_order.end(), [&](size_t a, size_t b) { return second_s[a] < second_s[b]; });

  struct Candidate {
    double diff;
    size_t i, j;
  };
  std::vector<Candidate> candidates;
  for (size_t i = 0; i < first_s.size(); ++i) {
    const double t = first_s[i];
    auto it = std::lower_bound(second_order.begin(), second_order.end(), t - max_difference_s,
                               [&](size_t j, double value) { return second_s[j] < value; });
    for (; it != second_order.end() && second_s[*it] <= t + max_difference_s; ++it) {
      const double diff = std::abs(t - second_s[*it]);
      if (diff < max_difference_s) candidates.push_back({diff, i, *it});
    }
  }
  // associate.py sorts (diff, a, b) tuples; indices break exact ties deterministically.
  std::sort(candidates.begin(), candidates.end(), [&](const Candidate& a, const Candidate& b) {
    if (a.diff != b.diff) return a.diff < b.diff;
    if (first_s[a.i] != first_s[b.i]) return first_s[a.i] < first_s[b.i];
    if (second_s[a.j] != second_s[b.j]) return second_s[a.j] < second_s[b.j];
    return a.i != b.i ? a.i < b.i : a.j < b.j;
  });
  std::vector<bool> used_first(first_s.size()), used_second(second_s.size());
  std::vector<std::pair<size_t, size_t>> matches;
  for (const Candidate& c : candidates) {
    if (used_first[c.i] || used_second[c.j]) continue;
    used_first[c.i] = used_second[c.j] = true;
    matches.emplace_back(c.i, c.j);
  }
  std::sort(matches.begin(), matches.end(), [&](const auto& a, const auto& b) {
    return first_s[a.first] != first_s[b.first] ? first_s[a.first] < first_s[b.first] : a.first < b.first;
  });
  return matches;
}

namespace {

/// Rejects two rows with the same timestamp, naming both lines.
void reject_duplicate_stamps(const fs::path& file, const std::vector<double>& stamps,
                             const std::vector<size_t>& lines) {
  std::vector<size_t> order(stamps.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::sort(order.begin(), order.end(),
            [&](size_t a, size_t b) { return stamps[a] != stamps[b] ? stamps[a] < stamps[b] : a < b; });
  for (size_t k = 1; k < order.size(); ++k) {
    if (stamps[order[k]] == stamps[order[k - 1]]) {
      fail_line(file, lines[order[k]],
                "duplicate timestamp (also on line " + std::to_string(lines[order[k - 1]]) + ")");
    }
  }
}

}  // namespace

namespace {

/// Whether `path` lies inside `root`, both made absolute with weakly_canonical (so ".." and
/// symbolic links are resolved); `root` itself counts as inside.
bool is_inside(const fs::path& root, const fs::path& path) {
  std::error_code ec;
  const fs::path r = fs::weakly_canonical(fs::absolute(root, ec), ec);
  if (ec) return false;
  const fs::path p = fs::weakly_canonical(fs::absolute(path, ec), ec);
  if (ec) return false;
  auto p_it = p.begin();
  for (auto r_it = r.begin(); r_it != r.end(); ++r_it) {
    if (r_it->empty()) continue;  // a trailing separator
    if (p_it == p.end() || *p_it != *r_it) return false;
    ++p_it;
  }
  return true;
}

/// One line of depth.txt: "timestamp path", where the path is the rest of the line after the
/// separators that follow the timestamp (so it may contain spaces), trailing blanks dropped.
struct DepthLine {
  std::string stamp, path;
};
DepthLine split_depth_line(std::string_view text) {
  constexpr std::string_view kSeparators = " \t,";
  const size_t begin = text.find_first_not_of(kSeparators);
  if (begin == std::string_view::npos) return {};
  const size_t stamp_end = std::min(text.find_first_of(kSeparators, begin), text.size());
  DepthLine line{std::string(text.substr(begin, stamp_end - begin)), {}};
  const size_t path_begin = text.find_first_not_of(kSeparators, stamp_end);
  if (path_begin != std::string_view::npos) {
    const size_t path_end = text.find_last_not_of(" \t");
    line.path = std::string(text.substr(path_begin, path_end + 1 - path_begin));
  }
  return line;
}

}  // namespace

TumDataset load_tum_dataset(const fs::path& dir, const CameraOverrides& overrides) {
  TumReadOptions options;
  options.camera = overrides;
  return load_tum_dataset(dir, options);
}

TumDataset load_tum_dataset(const fs::path& dir, const TumReadOptions& options) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    fail(ErrorCode::kDataset, dir,
         fs::exists(dir, ec) ? "is not a directory (a dataset is a directory with camera.json, depth.txt, "
                               "groundtruth.txt and depth/)"
                             : "dataset directory not found (it should hold camera.json, depth.txt, "
                               "groundtruth.txt and depth/)");
  }
  TumDataset ds;
  ds.dir = dir;
  ds.camera = load_camera_info(dir / "camera.json", options.camera, &ds.warnings);

  const fs::path depth_txt = dir / "depth.txt";
  std::vector<double> depth_stamps;
  std::vector<size_t> depth_lines;
  std::vector<fs::path> depth_paths;
  for (const io_detail::TextLine& row : io_detail::read_lines(depth_txt)) {
    const DepthLine fields = split_depth_line(row.text);
    if (fields.path.empty()) {
      fail_line(
          depth_txt, row.line,
          "expected 'timestamp path', got " +
              (fields.stamp.empty() ? std::string("no fields") : "only '" + io_detail::printable(fields.stamp) + "'"));
    }
    depth_stamps.push_back(io_detail::parse_double(fields.stamp, depth_txt, row.line, "timestamp"));
    depth_lines.push_back(row.line);
    const fs::path rel = fields.path;
    fs::path path = dir / rel;  // an absolute rel replaces dir
    if (!options.allow_outside_paths && (rel.is_absolute() || !is_inside(dir, path))) {
      fail_line(depth_txt, row.line,
                "depth image path '" + fields.path + "' " +
                    (rel.is_absolute() ? "is absolute" : "leads outside the dataset directory " + dir.string()) +
                    ": paths must be relative and stay inside it (forcefield fuse --allow-outside-paths accepts "
                    "it)");
    }
    if (!fs::is_regular_file(path, ec)) {
      const bool has_blank = fields.path.find_first_of(" \t") != std::string::npos;
      fail_line(depth_txt, row.line,
                "depth image '" + path.string() + "' not found" +
                    (has_blank ? " (the file name is the whole rest of the line, blanks included)" : ""));
    }
    depth_paths.push_back(std::move(path));
  }
  if (depth_stamps.empty()) fail(ErrorCode::kDataset, depth_txt, "lists no depth frames");
  reject_duplicate_stamps(depth_txt, depth_stamps, depth_lines);

  const fs::path gt_txt = dir / "groundtruth.txt";
  std::vector<double> gt_stamps;
  std::vector<size_t> gt_lines;
  std::vector<Eigen::Matrix4d> gt_poses;
  for (const io_detail::TableRow& row : io_detail::read_table(gt_txt)) {
    if (row.fields.size() != 8) {
      fail_line(gt_txt, row.line,
                "expected 'timestamp tx ty tz qx qy qz qw', got " + std::to_string(row.fields.size()) + " fields");
    }
    static constexpr const char* kNames[8] = {"timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"};
    double v[8];
    for (size_t k = 0; k < 8; ++k) v[k] = io_detail::parse_double(row.fields[k], gt_txt, row.line, kNames[k]);
    try {
      const Eigen::Matrix4d T_W_C = pose_from_tum(Eigen::Vector3d(v[1], v[2], v[3]), v[4], v[5], v[6], v[7]);
      validate_pose(T_W_C);
      gt_poses.push_back(T_W_C);
    } catch (const Error& e) {
      fail_line(gt_txt, row.line, e.what());
    }
    gt_stamps.push_back(v[0]);
    gt_lines.push_back(row.line);
  }
  if (gt_stamps.empty()) fail(ErrorCode::kDataset, gt_txt, "lists no poses");
  reject_duplicate_stamps(gt_txt, gt_stamps, gt_lines);

  for (const auto& [i, j] : associate_timestamps(depth_stamps, gt_stamps)) {
    ds.frames.push_back({depth_stamps[i], depth_paths[i], gt_poses[j]});
  }
  ds.dropped_unassociated = depth_stamps.size() - ds.frames.size();
  if (ds.frames.empty()) {
    fail(ErrorCode::kDataset, dir,
         "none of the " + std::to_string(depth_stamps.size()) + " depth frames of depth.txt has a " +
             "groundtruth.txt pose within " + strprintf("%g", kTumMaxTimeDifference_s) + " s");
  }
  return ds;
}

namespace {

/// Width and height from a PNG's IHDR chunk (bytes 16..23, big-endian), or nothing when `file`
/// does not start like a PNG; lets a size mismatch be found before decoding allocates the pixels.
std::optional<std::pair<uint32_t, uint32_t>> png_header_size(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  unsigned char h[24] = {};
  if (!in.read(reinterpret_cast<char*>(h), sizeof h)) return std::nullopt;
  static constexpr unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (!std::equal(std::begin(kSignature), std::end(kSignature), h) ||
      std::string_view(reinterpret_cast<char*>(h + 12), 4) != "IHDR") {
    return std::nullopt;
  }
  auto be32 = [&](int at) {
    return (uint32_t{h[at]} << 24) | (uint32_t{h[at + 1]} << 16) | (uint32_t{h[at + 2]} << 8) | uint32_t{h[at + 3]};
  };
  return std::pair{be32(16), be32(20)};
}

}  // namespace

DepthImage load_depth_png(const fs::path& file, double depth_scale, const Intrinsics* expect) {
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) {
    fail(ErrorCode::kDataset, file,
         fs::is_directory(file, ec) ? "depth image is a directory" : "depth image not found");
  }
  const auto header = png_header_size(file);
  if (header && expect &&
      (header->first != static_cast<uint32_t>(expect->width) ||
       header->second != static_cast<uint32_t>(expect->height))) {
    throw Error(ErrorCode::kImageSizeMismatch,
                file.string() + ": image is " + std::to_string(header->first) + "x" + std::to_string(header->second) +
                    " (PNG header), the camera (camera.json) is " + std::to_string(expect->width) + "x" +
                    std::to_string(expect->height));
  }
  cv::Mat image;
  try {
    image = cv::imread(file.string(), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    fail(ErrorCode::kDataset, file,
         (header ? strprintf("cannot decode image (its PNG header says %ux%u pixels)", header->first, header->second)
                 : std::string("cannot decode image")) +
             ": OpenCV: " + e.err);
  } catch (const std::bad_alloc&) {
    if (!header) fail(ErrorCode::kDataset, file, "out of memory decoding the image");
    fail(ErrorCode::kDataset, file,
         strprintf("out of memory decoding the image: its PNG header says %ux%u pixels (%.0f MiB at 2 bytes per pixel)",
                   header->first, header->second, double(header->first) * double(header->second) * 2 / (1 << 20)));
  }
  if (image.empty()) {
    fail(ErrorCode::kDataset, file,
         header ? strprintf("cannot decode image (its PNG header says %ux%u pixels)", header->first, header->second)
                : std::string("cannot decode image"));
  }
  if (image.type() != CV_16UC1 && image.type() != CV_32FC1) {
    fail(ErrorCode::kDataset, file,
         "expected a single-channel 16-bit PNG (or 32-bit float TIFF in metres), got " +
             std::to_string(image.channels()) + " channel(s) of type " + cv::typeToString(image.type()));
  }
  if (expect && (image.cols != expect->width || image.rows != expect->height)) {
    throw Error(ErrorCode::kImageSizeMismatch,
                file.string() + ": image is " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                    ", the camera is " + std::to_string(expect->width) + "x" + std::to_string(expect->height));
  }
  const size_t n = image.total();
  try {
    if (!image.isContinuous()) image = image.clone();
    if (image.type() == CV_16UC1) {
      return depth_from_u16(std::span<const uint16_t>(image.ptr<uint16_t>(), n), image.cols, image.rows, depth_scale);
    }
    DepthImage out;
    out.width = image.cols;
    out.height = image.rows;
    out.depth_m.assign(image.ptr<float>(), image.ptr<float>() + n);
    return out;
  } catch (const std::bad_alloc&) {
    fail(ErrorCode::kDataset, file,
         strprintf("out of memory: a %dx%d depth image in metres needs %.0f MiB (4 bytes per pixel)", image.cols,
                   image.rows, double(n) * 4 / (1 << 20)));
  }
}

void write_tum_dataset(const fs::path& dir, const CameraInfo& camera,
                       const std::vector<std::pair<double, Eigen::Matrix4d>>& poses,
                       const std::vector<DepthImage>& depth_m) {
  auto invalid = [](const std::string& what) { throw Error(ErrorCode::kInvalidArgument, what); };
  validate(camera.K);
  const double scale = camera.depth_scale;
  if (!std::isfinite(scale) || scale <= 0) invalid("write_tum_dataset: depth_scale must be finite and > 0");
  const double lo = camera.min_depth_m.value_or(0.0);
  if (!std::isfinite(lo) || lo < 0 ||
      (camera.max_depth_m && (!std::isfinite(*camera.max_depth_m) || *camera.max_depth_m <= lo))) {
    invalid("write_tum_dataset: need 0 <= min_depth_m < max_depth_m, both finite");
  }
  if (poses.size() != depth_m.size()) {
    invalid("write_tum_dataset: " + std::to_string(poses.size()) + " poses but " + std::to_string(depth_m.size()) +
            " depth images");
  }
  const size_t pixels = static_cast<size_t>(camera.K.width) * static_cast<size_t>(camera.K.height);
  std::vector<std::string> stamps;
  std::set<std::string> seen;
  for (size_t f = 0; f < poses.size(); ++f) {
    const double t = poses[f].first;
    if (!std::isfinite(t) || t < 0) {
      invalid("write_tum_dataset: timestamp of frame " + std::to_string(f) + " must be finite and >= 0");
    }
    validate_pose(poses[f].second);
    const DepthImage& d = depth_m[f];
    if (d.width != camera.K.width || d.height != camera.K.height || d.depth_m.size() != pixels) {
      throw Error(ErrorCode::kImageSizeMismatch, "write_tum_dataset: depth image " + std::to_string(f) + " is " +
                                                     std::to_string(d.width) + "x" + std::to_string(d.height) +
                                                     " with " + std::to_string(d.depth_m.size()) +
                                                     " values, the camera is " + std::to_string(camera.K.width) + "x" +
                                                     std::to_string(camera.K.height));
    }
    stamps.push_back(strprintf("%.6f", t));
    if (!seen.insert(stamps.back()).second) invalid("write_tum_dataset: duplicate timestamp " + stamps.back());
  }

  io_detail::create_directories(dir / "depth");
  std::string depth_txt = "# depth maps\n# written by forcefield\n# timestamp filename\n";
  std::string gt_txt = "# ground truth trajectory (T_W_C)\n# timestamp tx ty tz qx qy qz qw\n";
  cv::Mat raw(camera.K.height, camera.K.width, CV_16UC1);
  for (size_t f = 0; f < poses.size(); ++f) {
    const std::vector<float>& d = depth_m[f].depth_m;
    uint16_t* out = raw.ptr<uint16_t>();
    for (size_t p = 0; p < pixels; ++p) {
      const double r = std::round(static_cast<double>(d[p]) * scale);
      out[p] = (d[p] > 0 && r >= 1 && r <= 65535) ? static_cast<uint16_t>(r) : uint16_t{0};  // NaN fails d > 0
    }
    const std::string rel = "depth/" + stamps[f] + ".png";
    const fs::path png = dir / rel;
    bool ok = false;
    try {
      ok = cv::imwrite(png.string(), raw);
    } catch (const cv::Exception& e) {
      fail(ErrorCode::kIo, png, std::string("cannot write PNG: ") + e.what());
    }
    if (!ok) fail(ErrorCode::kIo, png, "cannot write PNG");
    depth_txt += stamps[f] + " " + rel + "\n";

    const Eigen::Matrix4d& T = poses[f].second;
    Eigen::Quaterniond q(Eigen::Matrix3d(T.topLeftCorner<3, 3>()));
    q.normalize();
    if (q.w() < 0) q.coeffs() *= -1.0;
    gt_txt += stamps[f] +
              strprintf(" %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n", T(0, 3), T(1, 3), T(2, 3), q.x(), q.y(), q.z(), q.w());
  }
  io_detail::write_file(dir / "depth.txt", {depth_txt});
  io_detail::write_file(dir / "groundtruth.txt", {gt_txt});

  nlohmann::json j = {{"width", camera.K.width}, {"height", camera.K.height}, {"fx", camera.K.fx},
                      {"fy", camera.K.fy},       {"cx", camera.K.cx},         {"cy", camera.K.cy},
                      {"depth_scale", scale}};
  if (camera.min_depth_m) j["min_depth_m"] = *camera.min_depth_m;
  if (camera.max_depth_m) j["max_depth_m"] = *camera.max_depth_m;
  io_detail::write_file(dir / "camera.json", {j.dump(2), "\n"});
}

}  // namespace forcefield
