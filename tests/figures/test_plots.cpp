// Bar and line charts.
#include <gtest/gtest.h>

#include <cmath>

#include <opencv2/imgcodecs.hpp>

#include "figures/plots.h"
#include "figures_test_support.h"
#include "forcefield/error.h"

namespace forcefield {
namespace {

BarChart fig3_like() {
  BarChart chart;
  chart.title = "Cosine similarity to the simulated force";
  chart.x_label = "position";
  chart.y_label = "cosine similarity";
  chart.groups = {"1", "2", "3", "4"};
  chart.series = {{"average", {0.99, 0.91, 0.85, 0.70}, {}, {}},
                  {"minimum", {0.93, 0.88, 0.80, -0.35}, {}, {}},
                  {"exp n=1", {0.99, 0.92, 0.86, 0.72}, {}, {}},
                  {"exp n=3", {0.99, 0.95, 0.90, std::nan("")}, {}, {}}};
  chart.width_px = 800;
  chart.height_px = 500;
  return chart;
}

// Pixels of exactly this BGR colour.
int count_colour(const cv::Mat& image, cv::Vec3b bgr) {
  int n = 0;
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x) n += image.at<cv::Vec3b>(y, x) == bgr;
  return n;
}

TEST(Plots, BarChartPngHasRequestedSize) {
  test::ScratchDir dir;
  const auto png = dir / "fig3c.png";
  write_bar_chart_png(png, fig3_like());
  const cv::Mat image = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, 800);
  EXPECT_EQ(image.rows, 500);
  EXPECT_EQ(image.at<cv::Vec3b>(0, 0), cv::Vec3b(255, 255, 255));  // white background
  // Bars of the first two series are drawn in their palette colours (orange, sky blue).
  EXPECT_GT(count_colour(image, {0, 159, 230}), 500);
  EXPECT_GT(count_colour(image, {233, 180, 86}), 500);
}

// Error bars are drawn in black where asked, and only there: the same chart with and without them
// differs by black pixels, more of them the longer the bars.
TEST(Plots, BarChartDrawsErrorBars) {
  const cv::Vec3b black(0, 0, 0);
  BarChart plain = fig3_like();
  plain.y_min = -0.5;  // the same axis for every version
  plain.y_max = 1.0;
  BarChart short_bars = plain, long_bars = plain;
  for (auto& s : short_bars.series) {
    for (double v : s.values) {
      s.low.push_back(v - 0.02);
      s.high.push_back(v + 0.02);
    }
  }
  for (auto& s : long_bars.series) {
    for (double v : s.values) {
      s.low.push_back(v - 0.2);
      s.high.push_back(v + 0.2);
    }
  }
  const int n_plain = count_colour(render_bar_chart(plain), black);
  const int n_short = count_colour(render_bar_chart(short_bars), black);
  const int n_long = count_colour(render_bar_chart(long_bars), black);
  EXPECT_GT(n_short, n_plain);
  EXPECT_GT(n_long, n_short + 100);
  BarChart bad = plain;
  bad.series[0].low = {0.1};
  bad.series[0].high = {0.2};
  EXPECT_THROW(render_bar_chart(bad), Error);
}

TEST(Plots, LineChartWithRightAxis) {
  test::ScratchDir dir;
  LineChart chart;
  chart.title = "Clearance and force magnitude over time";
  chart.x_label = "time [s]";
  chart.y_label = "clearance [m]";
  chart.y2_label = "|F| [1/m]";
  LineSeries clearance{"clearance", {}, {}, false}, force{"|F|", {}, {}, true};
  for (int i = 0; i <= 100; ++i) {
    const double t = 0.05 * i;
    clearance.x.push_back(t);
    clearance.y.push_back(0.3 - 0.05 * t);
    force.x.push_back(t);
    force.y.push_back(i == 50 ? std::nan("") : 1.0 / (0.3 - 0.05 * t));
  }
  chart.series = {clearance, force};
  chart.width_px = 1000;
  chart.height_px = 600;
  const auto png = dir / "clearance.png";
  write_line_chart_png(png, chart);
  const cv::Mat image = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, 1000);
  EXPECT_EQ(image.rows, 600);
  EXPECT_GT(count_colour(image, {0, 159, 230}), 200);
}

TEST(Plots, RejectsBadCharts) {
  BarChart chart = fig3_like();
  chart.width_px = 300;
  EXPECT_THROW(render_bar_chart(chart), Error);
  chart = fig3_like();
  chart.series[1].values.pop_back();
  EXPECT_THROW(render_bar_chart(chart), Error);
  chart = fig3_like();
  chart.y_min = 1;
  chart.y_max = 0;
  EXPECT_THROW(render_bar_chart(chart), Error);
  LineChart lines;
  EXPECT_THROW(render_line_chart(lines), Error);
  lines.series = {{"a", {0, 1}, {0}, false}};
  EXPECT_THROW(render_line_chart(lines), Error);
}

}  // namespace
}  // namespace forcefield
