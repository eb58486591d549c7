#include "figures/plots.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "figures/draw.h"
#include "forcefield/error.h"

namespace forcefield {

using figures_detail::HAlign;
using figures_detail::TextStyle;
using figures_detail::VAlign;

namespace {

[[noreturn]] void fail(const std::string& what) { throw Error(ErrorCode::kInvalidArgument, what); }

// Okabe & Ito (2008), "Color Universal Design", in BGR order.
const std::array<cv::Scalar, 8> kPalette{
    cv::Scalar(0, 159, 230),    // orange
    cv::Scalar(233, 180, 86),   // sky blue
    cv::Scalar(115, 158, 0),    // bluish green
    cv::Scalar(178, 114, 0),    // blue
    cv::Scalar(0, 94, 213),     // vermillion
    cv::Scalar(167, 121, 204),  // reddish purple
    cv::Scalar(0, 0, 0),        // black
    cv::Scalar(66, 228, 240),   // yellow
};
cv::Scalar series_colour(size_t i) { return kPalette[i % kPalette.size()]; }

const TextStyle kTitleStyle{0.75, 2, figures_detail::kBlack};
const TextStyle kLabelStyle{0.55, 1, figures_detail::kBlack};
const TextStyle kTickStyle{0.48, 1, figures_detail::kBlack};
const TextStyle kLegendStyle{0.5, 1, figures_detail::kBlack};
constexpr int kGap = 6, kTickLen = 5, kMargin = 14;

struct Axis {
  double lo = 0, hi = 1, step = 0.2;
  std::vector<double> ticks;
  bool used = false;
};

// data_lo > data_hi means "no data".
Axis make_axis(double data_lo, double data_hi, std::optional<double> lo, std::optional<double> hi, bool include_zero,
               int target_intervals, const char* name) {
  if (lo && hi && !(*lo < *hi)) fail(std::string("chart: ") + name + "_min must be < " + name + "_max");
  if ((lo && !std::isfinite(*lo)) || (hi && !std::isfinite(*hi)))
    fail(std::string("chart: ") + name + " limits must be finite");
  Axis axis;
  axis.used = data_lo <= data_hi;
  if (!axis.used) {
    data_lo = 0;
    data_hi = 1;
  }
  if (include_zero) {
    data_lo = std::min(data_lo, 0.0);
    data_hi = std::max(data_hi, 0.0);
  }
  double a = lo.value_or(data_lo), b = hi.value_or(data_hi);
  if (lo && !hi && b <= a) b = a + 1;
  if (hi && !lo && a >= b) a = b - 1;
  if (!(a < b)) {
    const double pad = std::max(std::abs(a) * 0.1, 1e-3);
    a -= lo ? 0.0 : pad;
    b += hi ? 0.0 : pad;
  }
  const double step = figures_detail::nice_step(b - a, target_intervals);
  if (!lo) a = std::floor(a / step + 1e-9) * step;
  if (!hi) b = std::ceil(b / step - 1e-9) * step;
  axis.lo = a;
  axis.hi = b;
  axis.ticks = figures_detail::nice_ticks(a, b, target_intervals);
  axis.step = figures_detail::nice_step(b - a, target_intervals);
  return axis;
}

int max_tick_width(const Axis& axis) {
  int w = 0;
  for (double t : axis.ticks)
    w = std::max(w, figures_detail::text_size(figures_detail::format_tick(t, axis.step), kTickStyle).width);
  return w;
}

void check_size(int width, int height) {
  if (width < 400 || height < 300 || width > 8192 || height > 8192) {
    fail("chart: size " + std::to_string(width) + "x" + std::to_string(height) + " outside 400x300 … 8192x8192");
  }
}

// The frame shared by both charts: title, plot area, grid, y axes, legend. Returns the plot area.
struct Frame {
  cv::Mat image;
  cv::Rect plot;
};

Frame draw_frame(int width, int height, const std::string& title, const std::string& y_label, const Axis& y,
                 const std::string& y2_label, const Axis* y2, const std::vector<std::string>& legend,
                 int bottom_reserved) {
  Frame f;
  f.image = cv::Mat(height, width, CV_8UC3, figures_detail::kWhite);
  const int label_h = figures_detail::text_size("Xy", kLabelStyle).height;
  const int title_h = title.empty() ? kMargin : figures_detail::text_size(title, kTitleStyle).height + 2 * kMargin;
  const int left = kMargin + label_h + 2 * kGap + max_tick_width(y) + kGap + kTickLen;
  int right = kMargin;
  int legend_w = 0;
  for (const auto& name : legend) legend_w = std::max(legend_w, figures_detail::text_size(name, kLegendStyle).width);
  if (!legend.empty()) legend_w += 22 + 3 * kGap;
  right += legend_w + (legend.empty() ? 0 : kGap);
  if (y2) right += kTickLen + kGap + max_tick_width(*y2) + 2 * kGap + label_h + kGap;
  const int top = title_h;
  const int bottom = bottom_reserved;
  f.plot = cv::Rect(left, top, std::max(100, width - left - right), std::max(80, height - top - bottom));
  cv::Mat& image = f.image;
  figures_detail::draw_text(image, title, {width / 2, kMargin}, HAlign::kCenter, VAlign::kTop, kTitleStyle);
  const cv::Rect& p = f.plot;
  auto y_px = [&](const Axis& a, double v) {
    return p.y + p.height - static_cast<int>(std::lround((v - a.lo) / (a.hi - a.lo) * double(p.height)));
  };
  // Grid at the left axis' ticks, then the zero line.
  for (double t : y.ticks)
    cv::line(image, {p.x, y_px(y, t)}, {p.x + p.width, y_px(y, t)}, figures_detail::kGridGrey, 1);
  if (y.lo < 0 && y.hi > 0)
    cv::line(image, {p.x, y_px(y, 0)}, {p.x + p.width, y_px(y, 0)}, cv::Scalar(120, 120, 120), 1);
  for (double t : y.ticks) {
    const int yy = y_px(y, t);
    cv::line(image, {p.x - kTickLen, yy}, {p.x, yy}, figures_detail::kBlack, 1);
    figures_detail::draw_text(image, figures_detail::format_tick(t, y.step), {p.x - kTickLen - kGap, yy},
                              HAlign::kRight, VAlign::kCenter, kTickStyle);
  }
  figures_detail::draw_text_vertical(image, y_label, {kMargin + label_h / 2, p.y + p.height / 2}, kLabelStyle);
  int x_after_axes = p.x + p.width + kGap;
  if (y2) {
    for (double t : y2->ticks) {
      const int yy = y_px(*y2, t);
      cv::line(image, {p.x + p.width, yy}, {p.x + p.width + kTickLen, yy}, figures_detail::kBlack, 1);
      figures_detail::draw_text(image, figures_detail::format_tick(t, y2->step), {p.x + p.width + kTickLen + kGap, yy},
                                HAlign::kLeft, VAlign::kCenter, kTickStyle);
    }
    const int label_x = p.x + p.width + kTickLen + kGap + max_tick_width(*y2) + 2 * kGap + label_h / 2;
    figures_detail::draw_text_vertical(image, y2_label, {label_x, p.y + p.height / 2}, kLabelStyle);
    x_after_axes = label_x + label_h / 2 + 2 * kGap;
  }
  // Legend, top-aligned right of the plot (and of the right axis).
  if (!legend.empty()) {
    const int row_h = figures_detail::text_size("Xy", kLegendStyle).height + 10;
    const cv::Rect box(x_after_axes, p.y, legend_w, static_cast<int>(legend.size()) * row_h + kGap);
    cv::rectangle(image, box, cv::Scalar(160, 160, 160), 1);
    for (size_t i = 0; i < legend.size(); ++i) {
      const int cy = box.y + kGap / 2 + static_cast<int>(i) * row_h + row_h / 2;
      cv::rectangle(image, cv::Rect(box.x + kGap, cy - 5, 22, 10), series_colour(i), cv::FILLED);
      figures_detail::draw_text(image, legend[i], {box.x + kGap + 22 + kGap, cy}, HAlign::kLeft, VAlign::kCenter,
                                kLegendStyle);
    }
  }
  return f;
}

void finish_frame(Frame& f, const std::string& x_label, int x_tick_h) {
  const cv::Rect& p = f.plot;
  cv::rectangle(f.image, {p.x, p.y}, {p.x + p.width, p.y + p.height}, figures_detail::kBlack, 1);
  figures_detail::draw_text(f.image, x_label,
                            {p.x + p.width / 2, p.y + p.height + kTickLen + kGap + x_tick_h + 2 * kGap},
                            HAlign::kCenter, VAlign::kTop, kLabelStyle);
}

int bottom_reserved() {
  return kTickLen + kGap + figures_detail::text_size("0.5", kTickStyle).height + 2 * kGap +
         figures_detail::text_size("Xy", kLabelStyle).height + kMargin + 6;
}

}  // namespace

cv::Mat render_bar_chart(const BarChart& chart) {
  check_size(chart.width_px, chart.height_px);
  if (chart.series.empty()) fail("bar chart: no series");
  if (chart.groups.empty()) fail("bar chart: no groups");
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  std::vector<std::string> legend;
  for (const auto& s : chart.series) {
    if (s.values.size() != chart.groups.size()) {
      fail("bar chart: series '" + s.name + "' has " + std::to_string(s.values.size()) + " values for " +
           std::to_string(chart.groups.size()) + " groups");
    }
    if ((!s.low.empty() || !s.high.empty()) &&
        (s.low.size() != chart.groups.size() || s.high.size() != chart.groups.size())) {
      fail("bar chart: series '" + s.name + "' has error bars for other than its " +
           std::to_string(chart.groups.size()) + " groups");
    }
    for (double v : s.values) {
      if (!std::isfinite(v)) continue;
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
    for (const auto* bounds : {&s.low, &s.high}) {
      for (double v : *bounds) {
        if (!std::isfinite(v)) continue;
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
    }
    legend.push_back(s.name);
  }
  const Axis y = make_axis(lo, hi, chart.y_min, chart.y_max, true, 6, "y");
  Frame f = draw_frame(chart.width_px, chart.height_px, chart.title, chart.y_label, y, "", nullptr, legend,
                       bottom_reserved());
  const cv::Rect& p = f.plot;
  const double group_w = double(p.width) / double(chart.groups.size());
  const double bar_w = 0.8 * group_w / double(chart.series.size());
  auto y_px = [&](double v) {
    const double clamped = std::clamp(v, y.lo, y.hi);
    return p.y + p.height - static_cast<int>(std::lround((clamped - y.lo) / (y.hi - y.lo) * double(p.height)));
  };
  const int base = y_px(std::clamp(0.0, y.lo, y.hi));
  for (size_t g = 0; g < chart.groups.size(); ++g) {
    const double gx = p.x + group_w * double(g);
    for (size_t s = 0; s < chart.series.size(); ++s) {
      const double v = chart.series[s].values[g];
      if (!std::isfinite(v)) continue;
      const int x0 = static_cast<int>(std::lround(gx + 0.1 * group_w + bar_w * double(s)));
      const int x1 = static_cast<int>(std::lround(gx + 0.1 * group_w + bar_w * double(s + 1))) - 1;
      const int yv = y_px(v);
      const cv::Rect bar(cv::Point(x0, std::min(yv, base)), cv::Point(std::max(x1, x0 + 1), std::max(yv, base) + 1));
      cv::rectangle(f.image, bar, series_colour(s), cv::FILLED);
      cv::rectangle(f.image, bar, cv::Scalar(60, 60, 60), 1);
      const BarSeries& series = chart.series[s];
      if (!series.low.empty() && std::isfinite(series.low[g]) && std::isfinite(series.high[g])) {
        const int xm = (x0 + std::max(x1, x0 + 1)) / 2, cap = std::max(2, (x1 - x0) / 4);
        const int ylo = y_px(series.low[g]), yhi = y_px(series.high[g]);
        cv::line(f.image, {xm, ylo}, {xm, yhi}, figures_detail::kBlack, 1);
        cv::line(f.image, {xm - cap, ylo}, {xm + cap, ylo}, figures_detail::kBlack, 1);
        cv::line(f.image, {xm - cap, yhi}, {xm + cap, yhi}, figures_detail::kBlack, 1);
      }
    }
    const int cx = static_cast<int>(std::lround(gx + 0.5 * group_w));
    cv::line(f.image, {cx, p.y + p.height}, {cx, p.y + p.height + kTickLen}, figures_detail::kBlack, 1);
    figures_detail::draw_text(f.image, chart.groups[g], {cx, p.y + p.height + kTickLen + kGap}, HAlign::kCenter,
                              VAlign::kTop, kTickStyle);
  }
  finish_frame(f, chart.x_label, figures_detail::text_size("Xy", kTickStyle).height);
  return f.image;
}

cv::Mat render_line_chart(const LineChart& chart) {
  check_size(chart.width_px, chart.height_px);
  if (chart.series.empty()) fail("line chart: no series");
  const double inf = std::numeric_limits<double>::infinity();
  double xlo = inf, xhi = -inf, ylo = inf, yhi = -inf, y2lo = inf, y2hi = -inf;
  const bool any_right =
      std::any_of(chart.series.begin(), chart.series.end(), [](const LineSeries& s) { return s.right_axis; });
  std::vector<std::string> legend;
  for (const auto& s : chart.series) {
    if (s.x.size() != s.y.size()) fail("line chart: series '" + s.name + "' has x and y of different lengths");
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      xlo = std::min(xlo, s.x[i]);
      xhi = std::max(xhi, s.x[i]);
      (s.right_axis ? y2lo : ylo) = std::min(s.right_axis ? y2lo : ylo, s.y[i]);
      (s.right_axis ? y2hi : yhi) = std::max(s.right_axis ? y2hi : yhi, s.y[i]);
    }
    legend.push_back(s.name + (any_right && s.right_axis ? " (right)" : ""));
  }
  const Axis x = make_axis(xlo, xhi, chart.x_min, chart.x_max, false, 8, "x");
  const Axis y = make_axis(ylo, yhi, chart.y_min, chart.y_max, false, 6, "y");
  const Axis y2 = make_axis(y2lo, y2hi, chart.y2_min, chart.y2_max, false, 6, "y2");
  Frame f = draw_frame(chart.width_px, chart.height_px, chart.title, chart.y_label, y, chart.y2_label,
                       any_right ? &y2 : nullptr, legend, bottom_reserved());
  const cv::Rect& p = f.plot;
  auto px = [&](double vx, double vy, const Axis& ya) {
    const double fx = (vx - x.lo) / (x.hi - x.lo), fy = (vy - ya.lo) / (ya.hi - ya.lo);
    // Clamp far-off values so integer conversion cannot overflow; clipLine cuts at the frame.
    return cv::Point(static_cast<int>(std::lround(p.x + std::clamp(fx, -4.0, 5.0) * p.width)),
                     static_cast<int>(std::lround(p.y + p.height - std::clamp(fy, -4.0, 5.0) * p.height)));
  };
  for (double t : x.ticks) {
    const int xx = px(t, y.lo, y).x;
    cv::line(f.image, {xx, p.y}, {xx, p.y + p.height}, figures_detail::kGridGrey, 1);
    cv::line(f.image, {xx, p.y + p.height}, {xx, p.y + p.height + kTickLen}, figures_detail::kBlack, 1);
    figures_detail::draw_text(f.image, figures_detail::format_tick(t, x.step), {xx, p.y + p.height + kTickLen + kGap},
                              HAlign::kCenter, VAlign::kTop, kTickStyle);
  }
  const cv::Rect clip(p.x, p.y, p.width + 1, p.height + 1);
  for (size_t si = 0; si < chart.series.size(); ++si) {
    const LineSeries& s = chart.series[si];
    const Axis& ya = s.right_axis ? y2 : y;
    const cv::Scalar colour = series_colour(si);
    bool have_prev = false;
    cv::Point prev;
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        have_prev = false;
        continue;
      }
      const cv::Point cur = px(s.x[i], s.y[i], ya);
      if (have_prev) {
        cv::Point a = prev, b = cur;
        if (cv::clipLine(clip, a, b)) cv::line(f.image, a, b, colour, 2, cv::LINE_AA);
      }
      if (chart.markers && clip.contains(cur)) cv::circle(f.image, cur, 3, colour, cv::FILLED, cv::LINE_AA);
      prev = cur;
      have_prev = true;
    }
  }
  finish_frame(f, chart.x_label, figures_detail::text_size("Xy", kTickStyle).height);
  return f.image;
}

void write_bar_chart_png(const std::filesystem::path& png_file, const BarChart& chart) {
  figures_detail::write_png(png_file, render_bar_chart(chart));
}

void write_line_chart_png(const std::filesystem::path& png_file, const LineChart& chart) {
  figures_detail::write_png(png_file, render_line_chart(chart));
}

}  // namespace forcefield
