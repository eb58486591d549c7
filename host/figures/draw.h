#pragma once
// Internal drawing helpers shared by the figure writers (not part of the public API): text with
// alignment (OpenCV Hershey fonts, ASCII only), vertical text, "nice" axis ticks, PNG output.
// Images are 8-bit BGR (OpenCV order), pixel (x, y) = (column, row), y down.

#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace forcefield::figures_detail {

enum class HAlign { kLeft, kCenter, kRight };
enum class VAlign { kTop, kCenter, kBottom };  // of the text's box (ascent above the baseline)

struct TextStyle {
  double scale = 0.5;  // Hershey simplex scale: 0.5 ≈ 11 px capital height
  int thickness = 1;
  cv::Scalar colour_bgr{0, 0, 0};
};

inline const cv::Scalar kBlack{0, 0, 0};
inline const cv::Scalar kWhite{255, 255, 255};
inline const cv::Scalar kGridGrey{225, 225, 225};

/// Width and height (ascent above the baseline, no descent) of `text` in pixels.
cv::Size text_size(const std::string& text, const TextStyle& style);

/// Draws `text` horizontally with its box aligned to `anchor` as asked.
void draw_text(cv::Mat& image, const std::string& text, cv::Point anchor, HAlign h, VAlign v, const TextStyle& style);

/// Draws `text` rotated 90° counter-clockwise (read bottom to top), its box centred on `centre`.
/// Dark text on a light background: the text is combined with the image by a per-channel min.
void draw_text_vertical(cv::Mat& image, const std::string& text, cv::Point centre, const TextStyle& style);

/// A step of 1, 2 or 5 × 10^k giving about `target_intervals` intervals over `range` (> 0).
double nice_step(double range, int target_intervals);

/// Multiples of nice_step(hi − lo, target) within [lo, hi] (with a relative slack of 1e-9).
std::vector<double> nice_ticks(double lo, double hi, int target_intervals);

/// A tick label with just enough decimals for `step` ("-0.15", "0.05", "10"); −0 prints as 0.
std::string format_tick(double value, double step);

/// Writes an 8-bit image as PNG, creating the parent directory. Error{kIo} naming the file.
void write_png(const std::filesystem::path& file, const cv::Mat& image);

}  // namespace forcefield::figures_detail
