#pragma once
// Small charts written as PNG: a grouped bar chart (e.g. the paper's Fig. 3: cosine similarity
// and norm difference per position and merge scheme) and a line chart with an optional second
// y axis on the right (e.g. clearance in metres and force magnitude in 1/m over time).
//
// White background, axes with tick labels at "nice" values, axis labels, a legend right of the
// plot area and a title; series colours from the Okabe–Ito colour-blind-safe palette (orange,
// sky blue, bluish green, blue, vermillion, reddish purple, black, yellow, then repeating).
// Text is ASCII (OpenCV Hershey fonts). Non-finite values are skipped: no bar, a gap in a line.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace forcefield {

struct BarSeries {
  std::string name;            // legend entry, e.g. "exp n=3"
  std::vector<double> values;  // one per group (BarChart::groups), in the chart's y units
  // Optional error bars: empty, or one (low, high) per group; a NaN pair draws none.
  std::vector<double> low, high;
};

struct BarChart {
  std::string title, x_label, y_label;  // y_label should name the unit, e.g. "norm difference [1/m]"
  std::vector<std::string> groups;      // category labels along x, e.g. "position 1" …
  std::vector<BarSeries> series;        // one bar per series in every group
  std::optional<double> y_min, y_max;   // default: the data's range, always including 0, padded to ticks
  int width_px = 960, height_px = 540;  // image size (at least 400 × 300)
};

struct LineSeries {
  std::string name;          // legend entry
  std::vector<double> x, y;  // same length; x in the chart's x units
  bool right_axis = false;   // plot against the right y axis (LineChart::y2_label)
};

struct LineChart {
  std::string title, x_label, y_label;
  std::string y2_label;  // right axis label; used when a series has right_axis
  std::vector<LineSeries> series;
  std::optional<double> x_min, x_max, y_min, y_max, y2_min, y2_max;  // default: from the data
  bool markers = true;                                               // a dot at every point
  int width_px = 960, height_px = 540;
};

/// Renders the chart (CV_8UC3, BGR, width_px × height_px). Error{kInvalidArgument} for a size
/// below 400 × 300 or above 8192 × 8192, no series, a series whose values do not match the
/// groups (bars) or whose x and y differ in length (lines), or y_min ≥ y_max when both are given.
cv::Mat render_bar_chart(const BarChart& chart);
cv::Mat render_line_chart(const LineChart& chart);

/// Renders and writes a PNG (parent directories created); Error{kIo} naming the file.
void write_bar_chart_png(const std::filesystem::path& png_file, const BarChart& chart);
void write_line_chart_png(const std::filesystem::path& png_file, const LineChart& chart);

}  // namespace forcefield
