// Slice figures: PNG size and colours, the shared colour bar, slice selection, CSV.
#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <sstream>

#include <opencv2/imgcodecs.hpp>

#include "figures/slices.h"
#include "figures_test_support.h"
#include "forcefield/error.h"

namespace forcefield {
namespace {

VolumeConfig small_config() {
  VolumeConfig c;
  c.dims = {16, 12, 10};
  c.voxel_size_m = 0.01;
  c.min_corner_m = {-0.08, -0.06, 0.0};
  c.truncation_distance_m = 0.03;
  return c;
}

// All observed at tsdf 0 except three known voxels in the plane k = 5.
VolumeData known_data(const VolumeConfig& c) {
  VolumeData d = test::fill_volume(c, [](const Eigen::Vector3d&) { return 0.0; });
  d.tsdf_m[static_cast<size_t>(c.linear_index(3, 4, 5))] = -0.02f;
  d.tsdf_m[static_cast<size_t>(c.linear_index(10, 4, 5))] = 0.02f;
  d.weight[static_cast<size_t>(c.linear_index(6, 7, 5))] = 0.0f;
  return d;
}

cv::Vec3b pixel(const cv::Mat& image, cv::Point p) { return image.at<cv::Vec3b>(p.y, p.x); }

TEST(Slices, PngHasExpectedSizeAndColours) {
  test::ScratchDir dir;
  const VolumeConfig config = small_config();
  const VolumeData data = known_data(config);
  SliceFigureOptions options;
  options.scale_m = config.truncation_distance_m;
  options.write_csv = true;
  const auto png = dir / "slice_z5.png";
  const SliceFigure figure = write_slice_png(png, config, data, {SliceAxis::kZ, 5}, options);

  const cv::Mat image = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, figure.image_bgr.cols);
  EXPECT_EQ(image.rows, figure.image_bgr.rows);
  // Auto upscale: 16 voxels → 25 px per voxel (≥ 400 px along the longer side).
  EXPECT_EQ(figure.pixels_per_voxel, 25);
  ASSERT_EQ(figure.panels_px.size(), 1u);
  const cv::Rect panel = figure.panels_px[0];
  EXPECT_EQ(panel.width, 16 * 25);   // u = x: 16 columns
  EXPECT_EQ(panel.height, 12 * 25);  // v = y: 12 rows
  EXPECT_TRUE(cv::Rect(0, 0, image.cols, image.rows).contains(panel.br() - cv::Point(1, 1)));

  // Cell (c, r) is column c from the left, row r from the BOTTOM.
  const int s = figure.pixels_per_voxel;
  auto centre = [&](int c, int r) { return cv::Point(panel.x + c * s + s / 2, panel.y + (11 - r) * s + s / 2); };
  EXPECT_EQ(centre(3, 4), figure.cell_centre_px(0, 3, 4));
  const cv::Vec3b negative = pixel(image, centre(3, 4));
  const cv::Vec3b positive = pixel(image, centre(10, 4));
  const cv::Vec3b unobserved = pixel(image, centre(6, 7));
  const cv::Vec3b zero = pixel(image, centre(0, 0));
  EXPECT_EQ(negative, slice_colour_bgr(-0.02, 0.03));
  EXPECT_EQ(positive, slice_colour_bgr(0.02, 0.03));
  EXPECT_GT(int(negative[0]), int(negative[2]) + 60) << "negative must be blue (BGR)";
  EXPECT_GT(int(positive[2]), int(positive[0]) + 60) << "positive must be red (BGR)";
  EXPECT_EQ(unobserved, kUnobservedBgr);
  for (int ch = 0; ch < 3; ++ch) EXPECT_GE(int(zero[ch]), 240) << "zero must be (near) white";
  // The whole cell is one colour (pixel upscale, no smoothing).
  EXPECT_EQ(pixel(image, {panel.x + 3 * s, panel.y + 7 * s}), negative);
  EXPECT_EQ(pixel(image, {panel.x + 4 * s - 1, panel.y + 8 * s - 1}), negative);

  // CSV next to the PNG: header + 16·12 rows, the known voxels where they belong.
  std::ifstream csv(dir / "slice_z5.csv");
  ASSERT_TRUE(csv.good());
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "i,j,tsdf_m,weight");
  int rows = 0;
  bool saw_negative = false, saw_unobserved = false;
  while (std::getline(csv, line)) {
    ++rows;
    std::stringstream ss(line);
    std::string f[4];
    for (auto& x : f) std::getline(ss, x, ',');
    const int i = std::stoi(f[0]), j = std::stoi(f[1]);
    if (i == 3 && j == 4) {
      EXPECT_NEAR(std::stod(f[2]), -0.02, 1e-7);
      saw_negative = true;
    }
    if (i == 6 && j == 7) {
      EXPECT_EQ(std::stod(f[3]), 0.0);
      saw_unobserved = true;
    }
  }
  EXPECT_EQ(rows, 16 * 12);
  EXPECT_TRUE(saw_negative);
  EXPECT_TRUE(saw_unobserved);
}

TEST(Slices, ColourMapIsDivergingAndSaturates) {
  const cv::Vec3b mid = slice_colour_bgr(0.0, 0.1);
  EXPECT_EQ(mid, cv::Vec3b(247, 247, 247));
  EXPECT_EQ(slice_colour_bgr(-0.1, 0.1), slice_colour_bgr(-5.0, 0.1));
  EXPECT_EQ(slice_colour_bgr(0.1, 0.1), slice_colour_bgr(5.0, 0.1));
  EXPECT_EQ(slice_colour_bgr(std::nan(""), 0.1), kUnobservedBgr);
  // No colour of the map is the unobserved grey.
  for (int n = -1000; n <= 1000; ++n) ASSERT_NE(slice_colour_bgr(n * 1e-4, 0.1), kUnobservedBgr);
}

TEST(Slices, SelectionByIndexAndWorldPosition) {
  const VolumeConfig config = small_config();
  EXPECT_EQ(slice_at_position(config, SliceAxis::kZ, 0.055).index, 5);
  EXPECT_EQ(slice_at_position(config, SliceAxis::kX, -0.08).index, 0);
  EXPECT_EQ(slice_at_position(config, SliceAxis::kX, 0.0799).index, 15);
  EXPECT_THROW(slice_at_position(config, SliceAxis::kX, 0.08), Error);
  const auto specs = parse_slice_specs("x:3, z@0.055,Y:11", config);
  ASSERT_EQ(specs.size(), 3u);
  EXPECT_EQ(specs[0].axis, SliceAxis::kX);
  EXPECT_EQ(specs[0].index, 3);
  EXPECT_EQ(specs[1].axis, SliceAxis::kZ);
  EXPECT_EQ(specs[1].index, 5);
  EXPECT_EQ(specs[2].axis, SliceAxis::kY);
  EXPECT_EQ(specs[2].index, 11);
  for (const char* bad : {"x:16", "y:-1", "w:1", "z@1.0", "z:", "z", "x:1.5", "", "x:1,"}) {
    EXPECT_THROW(parse_slice_specs(bad, config), Error) << bad;
  }
  // x slice: columns along y, rows along z; the voxel index of each cell.
  const VolumeData data = known_data(config);
  const VolumeSlice s = extract_slice(config, data, {SliceAxis::kX, 3});
  EXPECT_EQ(s.nu, 12);
  EXPECT_EQ(s.nv, 10);
  EXPECT_EQ(s.u_axis, 1);
  EXPECT_EQ(s.v_axis, 2);
  EXPECT_FLOAT_EQ(s.tsdf_m[s.cell(4, 5)], -0.02f);
  EXPECT_NEAR(s.position_m, -0.045, 1e-12);
  // A window around (x, z) ∈ [−0.02, 0.02] × [0.03, 0.07] of a y slice: 4 × 4 voxel centres.
  const VolumeSlice w = extract_slice(config, data, {SliceAxis::kY, 4}, SliceWindow{-0.02, 0.02, 0.03, 0.07});
  EXPECT_EQ(w.u0, 6);
  EXPECT_EQ(w.nu, 4);
  EXPECT_EQ(w.v0, 3);
  EXPECT_EQ(w.nv, 4);
  EXPECT_NEAR(w.u_edge_min_m, -0.02, 1e-12);
  EXPECT_THROW(extract_slice(config, data, {SliceAxis::kY, 4}, SliceWindow{0.5, 0.6, 0, 1}), Error);
}

// A 64-voxel slice is upscaled to be readable.
TEST(Slices, AutoUpscaleOfSmallSlices) {
  VolumeConfig c;
  c.dims = {64, 64, 64};
  c.voxel_size_m = 0.01;
  c.truncation_distance_m = 0.04;
  const VolumeData d = test::fill_volume(c, [](const Eigen::Vector3d& p) { return p.z() - 0.3; });
  SliceFigureOptions options;
  options.scale_m = c.truncation_distance_m;
  const SliceFigure f = render_slice_figure({{"", extract_slice(c, d, {SliceAxis::kY, 32})}}, options);
  EXPECT_GE(f.pixels_per_voxel, 6);
  EXPECT_GE(f.image_bgr.cols, 64 * 6);
}

// Fig. 2 style: several volumes, one colour scale, exactly one colour bar.
TEST(Slices, PanelsShareOneColourBar) {
  test::ScratchDir dir;
  VolumeConfig c;
  c.dims = {32, 32, 32};
  c.voxel_size_m = 0.005;
  c.min_corner_m = {-0.08, -0.08, -0.02};
  c.truncation_distance_m = 0.02;
  const Eigen::Vector3d centre(0, 0, 0.05);
  auto sdf = [&](const Eigen::Vector3d& p) { return (p - centre).norm() - 0.04; };
  const VolumeData exact = test::fill_volume(c, sdf);
  VolumeData holes = exact;
  for (int64_t i = 0; i < 32; ++i)
    for (int64_t j = 0; j < 32; ++j)
      for (int64_t k = 0; k < 12; ++k) holes.weight[static_cast<size_t>(c.linear_index(i, j, k))] = 0;
  const SliceSpec spec = slice_at_position(c, SliceAxis::kY, 0.0);
  std::vector<TitledSlice> panels{{"analytic", analytic_slice(c, spec, sdf)},
                                  {"average", extract_slice(c, exact, spec)},
                                  {"exp n=3", extract_slice(c, holes, spec)}};
  SliceFigureOptions options;
  options.scale_m = c.truncation_distance_m;
  options.write_csv = true;
  const auto png = dir / "fig2.png";
  const SliceFigure figure = write_slice_panels_png(png, panels, options);
  const cv::Mat image = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  ASSERT_EQ(figure.panels_px.size(), 3u);
  for (size_t p = 0; p < 3; ++p) EXPECT_TRUE(std::filesystem::exists(dir / ("fig2_" + std::to_string(p) + ".csv")));
  // Panels side by side, same size, not overlapping.
  EXPECT_EQ(figure.panels_px[0].size(), figure.panels_px[1].size());
  EXPECT_EQ((figure.panels_px[0] & figure.panels_px[1]).area(), 0);
  EXPECT_EQ(figure.panels_px[0].y, figure.panels_px[2].y);
  // Same value → same colour in every panel (one shared scale).
  const cv::Point a0 = figure.cell_centre_px(0, 20, 12), a1 = figure.cell_centre_px(1, 20, 12);
  EXPECT_EQ(pixel(image, a0), pixel(image, a1));
  EXPECT_EQ(pixel(image, figure.cell_centre_px(2, 3, 3)), kUnobservedBgr);

  // Find colour bars: columns (outside the panels) holding a vertical run of ≥ 100 pixels all of
  // colour-map colours that passes from strong red to strong blue.
  std::set<std::array<int, 3>> map_colours;
  for (int n = -20000; n <= 20000; ++n) {
    const cv::Vec3b v = slice_colour_bgr(n / 20000.0, 1.0);
    map_colours.insert({v[0], v[1], v[2]});
  }
  auto in_panel = [&](int x, int y) {
    for (const auto& r : figure.panels_px) {
      if (r.contains({x, y})) return true;
    }
    return false;
  };
  std::vector<int> bar_columns;
  for (int x = 0; x < image.cols; ++x) {
    int run = 0;
    bool red = false, blue = false, found = false;
    for (int y = 0; y < image.rows && !found; ++y) {
      const cv::Vec3b v = image.at<cv::Vec3b>(y, x);
      if (!in_panel(x, y) && map_colours.count({v[0], v[1], v[2]})) {
        ++run;
        red = red || (v[2] > 150 && v[0] < 80);
        blue = blue || (v[0] > 90 && v[2] < 40);
        found = run >= 100 && red && blue;
      } else {
        run = 0;
        red = blue = false;
      }
    }
    if (found) bar_columns.push_back(x);
  }
  ASSERT_FALSE(bar_columns.empty());
  int groups = 1;
  for (size_t q = 1; q < bar_columns.size(); ++q) groups += bar_columns[q] != bar_columns[q - 1] + 1;
  EXPECT_EQ(groups, 1) << "exactly one colour bar";
  EXPECT_EQ(bar_columns.front(), figure.colour_bar_px.x);
  EXPECT_EQ(bar_columns.back(), figure.colour_bar_px.x + figure.colour_bar_px.width - 1);
  // Top of the bar is +scale (red), bottom −scale (blue).
  const cv::Rect bar = figure.colour_bar_px;
  EXPECT_EQ(pixel(image, {bar.x + 2, bar.y}), slice_colour_bgr(c.truncation_distance_m, c.truncation_distance_m));
  EXPECT_EQ(pixel(image, {bar.x + 2, bar.y + bar.height - 1}),
            slice_colour_bgr(-c.truncation_distance_m, c.truncation_distance_m));
}

TEST(Slices, RejectsBadInput) {
  const VolumeConfig config = small_config();
  const VolumeData data = known_data(config);
  EXPECT_THROW(extract_slice(config, data, {SliceAxis::kZ, 10}), Error);
  VolumeData box;  // a box that does not contain the slice
  box.origin = {0, 0, 0};
  box.dims = {4, 4, 4};
  box.tsdf_m.assign(64, 0.0f);
  box.weight.assign(64, 1.0f);
  EXPECT_THROW(extract_slice(config, box, {SliceAxis::kZ, 2}), Error);
  SliceFigureOptions options;  // scale_m 0
  EXPECT_THROW(render_slice_figure({{"", extract_slice(config, data, {SliceAxis::kZ, 1})}}, options), Error);
  options.scale_m = 0.03;
  EXPECT_THROW(render_slice_figure({}, options), Error);
  EXPECT_THROW(parse_slice_axis("xy"), Error);
}

}  // namespace
}  // namespace forcefield
