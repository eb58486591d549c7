#include "figures/draw.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "forcefield/error.h"

namespace forcefield::figures_detail {

namespace {
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
}

cv::Size text_size(const std::string& text, const TextStyle& style) {
  int baseline = 0;
  return cv::getTextSize(text, kFont, style.scale, style.thickness, &baseline);
}

void draw_text(cv::Mat& image, const std::string& text, cv::Point anchor, HAlign h, VAlign v, const TextStyle& style) {
  if (text.empty()) return;
  const cv::Size size = text_size(text, style);
  int x = anchor.x;
  if (h == HAlign::kCenter) x -= size.width / 2;
  if (h == HAlign::kRight) x -= size.width;
  int y = anchor.y;  // baseline
  if (v == VAlign::kTop) y += size.height;
  if (v == VAlign::kCenter) y += size.height / 2;
  cv::putText(image, text, {x, y}, kFont, style.scale, style.colour_bgr, style.thickness, cv::LINE_AA);
}

void draw_text_vertical(cv::Mat& image, const std::string& text, cv::Point centre, const TextStyle& style) {
  if (text.empty()) return;
  const cv::Size size = text_size(text, style);
  const int pad = 4;
  cv::Mat strip(size.height + 2 * pad, size.width + 2 * pad, CV_8UC3, kWhite);
  draw_text(strip, text, {pad, pad}, HAlign::kLeft, VAlign::kTop, style);
  cv::Mat rotated;
  cv::rotate(strip, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  const cv::Rect target(centre.x - rotated.cols / 2, centre.y - rotated.rows / 2, rotated.cols, rotated.rows);
  const cv::Rect clipped = target & cv::Rect(0, 0, image.cols, image.rows);
  if (clipped.empty()) return;
  cv::Mat roi = image(clipped);
  const cv::Mat src = rotated(cv::Rect(clipped.x - target.x, clipped.y - target.y, clipped.width, clipped.height));
  cv::min(roi, src, roi);
}

double nice_step(double range, int target_intervals) {
  if (!(range > 0) || !std::isfinite(range)) return 1.0;
  const double raw = range / std::max(1, target_intervals);
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  const double fraction = raw / magnitude;
  double nice = 10.0;
  if (fraction <= 1.0 + 1e-9) {
    nice = 1.0;
  } else if (fraction <= 2.0 + 1e-9) {
    nice = 2.0;
  } else if (fraction <= 5.0 + 1e-9) {
    nice = 5.0;
  }
  return nice * magnitude;
}

std::vector<double> nice_ticks(double lo, double hi, int target_intervals) {
  std::vector<double> ticks;
  if (!(hi > lo)) {
    ticks.push_back(lo);
    return ticks;
  }
  const double step = nice_step(hi - lo, target_intervals);
  const double slack = 1e-9 * (hi - lo);
  const double first = std::ceil((lo - slack) / step);
  for (double n = first;; n += 1.0) {
    const double t = n * step;
    if (t > hi + slack) break;
    ticks.push_back(std::abs(t) < slack ? 0.0 : t);
    if (ticks.size() > 1000) break;  // cannot happen with a finite range; a guard only
  }
  return ticks;
}

std::string format_tick(double value, double step) {
  int decimals = 0;
  if (step > 0 && std::isfinite(step)) {
    decimals = std::max(0, static_cast<int>(std::ceil(-std::log10(step) - 1e-9)));
    // A step of 0.25 or 2.5 needs one more decimal than its magnitude says.
    const double scaled = step * std::pow(10.0, decimals);
    if (std::abs(scaled - std::round(scaled)) > 1e-6) ++decimals;
  }
  if (std::abs(value) < 0.5 * std::pow(10.0, -decimals)) value = 0.0;
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", std::min(decimals, 9), value);
  return buffer;
}

void write_png(const std::filesystem::path& file, const cv::Mat& image) {
  std::error_code ec;
  if (file.has_parent_path()) std::filesystem::create_directories(file.parent_path(), ec);
  if (ec) {
    throw Error(ErrorCode::kIo, file.parent_path().string() + ": cannot create directory: " + ec.message());
  }
  bool ok = false;
  try {
    ok = cv::imwrite(file.string(), image);
  } catch (const cv::Exception& e) {
    throw Error(ErrorCode::kIo, file.string() + ": cannot write PNG: " + e.what());
  }
  if (!ok) throw Error(ErrorCode::kIo, file.string() + ": cannot write PNG");
}

}  // namespace forcefield::figures_detail
