#include "figures/slices.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>

#include <opencv2/imgproc.hpp>

#include "figures/draw.h"
#include "forcefield/error.h"

namespace forcefield {

using figures_detail::HAlign;
using figures_detail::TextStyle;
using figures_detail::VAlign;

namespace {

[[noreturn]] void fail(const std::string& what) { throw Error(ErrorCode::kInvalidArgument, what); }

constexpr std::array<const char*, 3> kAxisNames{"x", "y", "z"};
constexpr std::array<const char*, 3> kIndexNames{"i", "j", "k"};

std::array<int, 2> in_plane_axes(SliceAxis axis) {
  switch (axis) {
    case SliceAxis::kX: return {1, 2};
    case SliceAxis::kY: return {0, 2};
    case SliceAxis::kZ: return {0, 1};
  }
  fail("slice: unknown axis value " + std::to_string(static_cast<int>(axis)));
}

int axis_number(SliceAxis axis) {
  const int a = static_cast<int>(axis);
  if (a < 0 || a > 2) fail("slice: unknown axis value " + std::to_string(a));
  return a;
}

// Everything of a VolumeSlice but its values.
VolumeSlice slice_geometry(const VolumeConfig& config, const SliceSpec& spec,
                           const std::optional<SliceWindow>& window) {
  validate(config);
  const int a = axis_number(spec.axis);
  const auto [ua, va] = in_plane_axes(spec.axis);
  if (spec.index < 0 || spec.index >= config.dims[static_cast<size_t>(a)]) {
    fail("slice: index " + std::to_string(spec.index) + " along " + kAxisNames[static_cast<size_t>(a)] +
         " is outside 0 … " + std::to_string(config.dims[static_cast<size_t>(a)] - 1));
  }
  VolumeSlice s;
  s.axis = spec.axis;
  s.index = spec.index;
  s.u_axis = ua;
  s.v_axis = va;
  s.voxel_size_m = config.voxel_size_m;
  s.truncation_m = config.truncation_distance_m;
  s.position_m = config.min_corner_m[a] + config.voxel_size_m * (double(spec.index) + 0.5);
  // Column/row range: all of the volume, or the voxels whose centres lie in the window.
  auto range = [&](int axis, double lo_m, double hi_m, int64_t& first, int64_t& count) {
    const int64_t n = config.dims[static_cast<size_t>(axis)];
    int64_t lo = 0, hi = n - 1;
    if (window) {
      if (!(std::isfinite(lo_m) && std::isfinite(hi_m))) fail("slice: window bounds must be finite");
      const double c = config.min_corner_m[axis];
      lo = std::max<int64_t>(0, static_cast<int64_t>(std::ceil((lo_m - c) / config.voxel_size_m - 0.5)));
      hi = std::min<int64_t>(n - 1, static_cast<int64_t>(std::floor((hi_m - c) / config.voxel_size_m - 0.5)));
    }
    if (hi < lo) fail(std::string("slice: the window holds no voxel along ") + kAxisNames[static_cast<size_t>(axis)]);
    first = lo;
    count = hi - lo + 1;
  };
  range(ua, window ? window->u_min_m : 0.0, window ? window->u_max_m : 0.0, s.u0, s.nu);
  range(va, window ? window->v_min_m : 0.0, window ? window->v_max_m : 0.0, s.v0, s.nv);
  s.u_edge_min_m = config.min_corner_m[ua] + config.voxel_size_m * double(s.u0);
  s.v_edge_min_m = config.min_corner_m[va] + config.voxel_size_m * double(s.v0);
  s.tsdf_m.assign(static_cast<size_t>(s.nu * s.nv), 0.0f);
  s.weight.assign(static_cast<size_t>(s.nu * s.nv), 0.0f);
  return s;
}

// Volume index of cell (c, r) of a slice.
std::array<int64_t, 3> voxel_of(const VolumeSlice& s, int64_t c, int64_t r) {
  std::array<int64_t, 3> ijk{};
  ijk[static_cast<size_t>(static_cast<int>(s.axis))] = s.index;
  ijk[static_cast<size_t>(s.u_axis)] = s.u0 + c;
  ijk[static_cast<size_t>(s.v_axis)] = s.v0 + r;
  return ijk;
}

// ColorBrewer RdBu, 11 classes, from −1 (dark blue) to +1 (dark red); RGB.
constexpr std::array<std::array<int, 3>, 11> kRdBuFromNegative{{
    {5, 48, 97},
    {33, 102, 172},
    {67, 147, 195},
    {146, 197, 222},
    {209, 229, 240},
    {247, 247, 247},
    {253, 219, 199},
    {244, 165, 130},
    {214, 96, 77},
    {178, 24, 43},
    {103, 0, 31},
}};

std::string sanitized_number(double v, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, std::abs(v) < 0.5 * std::pow(10.0, -decimals) ? 0.0 : v);
  return buffer;
}

}  // namespace

SliceAxis parse_slice_axis(std::string_view name) {
  if (name.size() == 1) {
    const char c = static_cast<char>(std::tolower(static_cast<unsigned char>(name[0])));
    if (c == 'x') return SliceAxis::kX;
    if (c == 'y') return SliceAxis::kY;
    if (c == 'z') return SliceAxis::kZ;
  }
  fail("slice: axis '" + std::string(name) + "' is not x, y or z");
}

const char* to_string(SliceAxis axis) noexcept {
  const int a = static_cast<int>(axis);
  return a >= 0 && a <= 2 ? kAxisNames[static_cast<size_t>(a)] : "?";
}

SliceSpec slice_at_position(const VolumeConfig& config, SliceAxis axis, double position_m) {
  validate(config);
  const int a = axis_number(axis);
  const double lo = config.min_corner_m[a];
  const double hi = lo + config.voxel_size_m * double(config.dims[static_cast<size_t>(a)]);
  if (!std::isfinite(position_m) || position_m < lo || position_m >= hi) {
    fail(std::string("slice: ") + kAxisNames[static_cast<size_t>(a)] + " = " + std::to_string(position_m) +
         " m is outside the volume [" + std::to_string(lo) + ", " + std::to_string(hi) + ") m");
  }
  const int64_t index = std::clamp<int64_t>(static_cast<int64_t>(std::floor((position_m - lo) / config.voxel_size_m)),
                                            0, config.dims[static_cast<size_t>(a)] - 1);
  return {axis, index};
}

std::vector<SliceSpec> parse_slice_specs(std::string_view text, const VolumeConfig& config) {
  std::vector<SliceSpec> specs;
  size_t start = 0;
  while (start <= text.size()) {
    const size_t comma = std::min(text.find(',', start), text.size());
    std::string item(text.substr(start, comma - start));
    item.erase(0, item.find_first_not_of(" \t"));
    item.erase(item.find_last_not_of(" \t") + 1);
    const size_t sep = item.find_first_of(":@");
    if (item.empty() || sep == std::string::npos || sep + 1 >= item.size()) {
      fail("slice: '" + item + "' is not AXIS:INDEX or AXIS@METRES (e.g. z:128, y@0.0)");
    }
    const SliceAxis axis = parse_slice_axis(std::string_view(item).substr(0, sep));
    const std::string value = item.substr(sep + 1);
    if (item[sep] == ':') {
      int64_t index = 0;
      const auto [end, ec] = std::from_chars(value.data(), value.data() + value.size(), index);
      if (ec != std::errc() || end != value.data() + value.size()) {
        fail("slice: '" + item + "': the index must be an integer");
      }
      const int64_t n = config.dims[static_cast<size_t>(axis_number(axis))];
      if (index < 0 || index >= n) {
        fail("slice: '" + item + "': index outside 0 … " + std::to_string(n - 1));
      }
      specs.push_back({axis, index});
    } else {
      // std::from_chars reads the whole value or fails: no hex, no trailing characters; NaN
      // and infinity are refused (they have no voxel).
      double metres = 0;
      const auto [end, ec] =
          std::from_chars(value.data(), value.data() + value.size(), metres, std::chars_format::general);
      if (ec != std::errc() || end != value.data() + value.size() || !std::isfinite(metres)) {
        fail("slice: '" + item + "': the position must be a finite number of metres");
      }
      specs.push_back(slice_at_position(config, axis, metres));
    }
    start = comma + 1;
  }
  return specs;
}

VolumeSlice extract_slice(const VolumeConfig& config, const VolumeData& data, const SliceSpec& spec,
                          const std::optional<SliceWindow>& window) {
  VolumeSlice s = slice_geometry(config, spec, window);
  const size_t n = static_cast<size_t>(data.dims[0] * data.dims[1] * data.dims[2]);
  if (data.dims[0] <= 0 || data.dims[1] <= 0 || data.dims[2] <= 0 || data.tsdf_m.size() != n ||
      data.weight.size() != n) {
    fail("slice: the volume data is inconsistent (dims vs tsdf/weight sizes)");
  }
  const std::array<int64_t, 3> lo = voxel_of(s, 0, 0), hi = voxel_of(s, s.nu - 1, s.nv - 1);
  for (size_t a = 0; a < 3; ++a) {
    if (lo[a] < data.origin[a] || hi[a] >= data.origin[a] + data.dims[a]) {
      fail(std::string("slice: the volume data box does not contain the slice along ") + kAxisNames[a]);
    }
  }
  for (int64_t r = 0; r < s.nv; ++r) {
    for (int64_t c = 0; c < s.nu; ++c) {
      const auto ijk = voxel_of(s, c, r);
      const auto v =
          static_cast<size_t>(data.index(ijk[0] - data.origin[0], ijk[1] - data.origin[1], ijk[2] - data.origin[2]));
      s.tsdf_m[s.cell(c, r)] = data.tsdf_m[v];
      s.weight[s.cell(c, r)] = data.weight[v];
    }
  }
  return s;
}

VolumeSlice analytic_slice(const VolumeConfig& config, const SliceSpec& spec,
                           const std::function<double(const Eigen::Vector3d&)>& sdf_W,
                           const std::optional<SliceWindow>& window) {
  VolumeSlice s = slice_geometry(config, spec, window);
  const double mu = config.truncation_distance_m;
  for (int64_t r = 0; r < s.nv; ++r) {
    for (int64_t c = 0; c < s.nu; ++c) {
      const auto ijk = voxel_of(s, c, r);
      const double d = sdf_W(config.voxel_center_m(ijk[0], ijk[1], ijk[2]));
      s.tsdf_m[s.cell(c, r)] = static_cast<float>(std::isnan(d) ? mu : std::clamp(d, -mu, mu));
      s.weight[s.cell(c, r)] = 1.0f;
    }
  }
  return s;
}

cv::Vec3b slice_colour_bgr(double tsdf_m, double scale_m) {
  if (std::isnan(tsdf_m) || !(scale_m > 0)) return kUnobservedBgr;
  const double t = std::clamp(tsdf_m / scale_m, -1.0, 1.0);  // −1 … 1
  const double x = (t + 1.0) * 0.5 * double(kRdBuFromNegative.size() - 1);
  const size_t i = std::min(static_cast<size_t>(x), kRdBuFromNegative.size() - 2);
  const double f = x - double(i);
  cv::Vec3b bgr;
  for (size_t ch = 0; ch < 3; ++ch) {
    const double value = (1.0 - f) * kRdBuFromNegative[i][ch] + f * kRdBuFromNegative[i + 1][ch];
    bgr[static_cast<int>(2 - ch)] = static_cast<uchar>(std::lround(value));
  }
  return bgr;
}

cv::Point SliceFigure::cell_centre_px(size_t panel, int64_t c, int64_t r) const {
  const cv::Rect& p = panels_px.at(panel);
  const int64_t s = pixels_per_voxel;
  const int64_t rows = p.height / s;
  return {static_cast<int>(p.x + c * s + s / 2), static_cast<int>(p.y + (rows - 1 - r) * s + s / 2)};
}

SliceFigure render_slice_figure(const std::vector<TitledSlice>& panels, const SliceFigureOptions& options) {
  if (panels.empty()) fail("slice figure: no panels");
  if (!(options.scale_m > 0) || !std::isfinite(options.scale_m)) fail("slice figure: scale_m must be finite and > 0");
  if (options.pixels_per_voxel < 0) fail("slice figure: pixels_per_voxel must be >= 0");
  if (options.columns < 0) fail("slice figure: columns must be >= 0");
  int64_t longest = 0;
  for (const auto& p : panels) {
    const VolumeSlice& s = p.slice;
    if (s.nu <= 0 || s.nv <= 0 || s.tsdf_m.size() != size_t(s.nu * s.nv) || s.weight.size() != s.tsdf_m.size()) {
      fail("slice figure: panel '" + p.title + "' is empty or inconsistent");
    }
    longest = std::max({longest, s.nu, s.nv});
  }
  int scale_px = options.pixels_per_voxel;
  if (scale_px == 0) scale_px = static_cast<int>(std::clamp<int64_t>((400 + longest - 1) / longest, 1, 32));
  if (longest * scale_px > 16384) fail("slice figure: panels would exceed 16384 pixels; lower pixels_per_voxel");

  const TextStyle title_style{0.75, 2, figures_detail::kBlack};
  const TextStyle panel_title_style{0.6, 1, figures_detail::kBlack};
  const TextStyle tick_style{0.45, 1, figures_detail::kBlack};
  const TextStyle label_style{0.5, 1, figures_detail::kBlack};
  const int tick_len = 5, gap = 4, margin = 16, column_gap = 28, row_gap = 18;

  // The figure title.
  std::string title = options.title;
  if (title.empty()) {
    const VolumeSlice& s = panels.front().slice;
    const size_t a = static_cast<size_t>(static_cast<int>(s.axis));
    title = std::string("TSDF slice ") + kAxisNames[a] + " = " + sanitized_number(s.position_m, 4) + " m (" +
            kIndexNames[a] + " = " + std::to_string(s.index) + "), colour scale +/-" +
            sanitized_number(options.scale_m, 3) + " m";
  }

  // Tick values of each panel along u (bottom) and v (left).
  struct PanelTicks {
    std::vector<double> u, v;
    double u_step = 1, v_step = 1;
  };
  std::vector<PanelTicks> ticks(panels.size());
  int left_w = 0, panel_w = 0, panel_h = 0, panel_title_w = 0;
  const int label_h = figures_detail::text_size("Xy", label_style).height;
  const int tick_h = figures_detail::text_size("0.0", tick_style).height;
  for (size_t p = 0; p < panels.size(); ++p) {
    const VolumeSlice& s = panels[p].slice;
    const double u_len = double(s.nu) * s.voxel_size_m, v_len = double(s.nv) * s.voxel_size_m;
    const int u_px = static_cast<int>(s.nu) * scale_px, v_px = static_cast<int>(s.nv) * scale_px;
    ticks[p].u_step = figures_detail::nice_step(u_len, std::clamp(u_px / 90, 1, 6));
    ticks[p].v_step = figures_detail::nice_step(v_len, std::clamp(v_px / 60, 1, 8));
    ticks[p].u = figures_detail::nice_ticks(s.u_edge_min_m, s.u_edge_min_m + u_len, std::clamp(u_px / 90, 1, 6));
    ticks[p].v = figures_detail::nice_ticks(s.v_edge_min_m, s.v_edge_min_m + v_len, std::clamp(v_px / 60, 1, 8));
    for (double t : ticks[p].v) {
      left_w = std::max(left_w,
                        figures_detail::text_size(figures_detail::format_tick(t, ticks[p].v_step), tick_style).width);
    }
    panel_w = std::max(panel_w, u_px);
    panel_h = std::max(panel_h, v_px);
    panel_title_w = std::max(panel_title_w, figures_detail::text_size(panels[p].title, panel_title_style).width);
  }
  left_w += tick_len + gap + label_h + 4 * gap;  // tick labels, then the vertical axis label (and its descent)
  const int panel_title_h =
      panel_title_style.scale > 0 ? figures_detail::text_size("Xy", panel_title_style).height + 12 : 0;
  const int bottom_h = tick_len + gap + tick_h + 2 * gap + label_h + gap;
  const int cell_w = left_w + std::max(panel_w, panel_title_w);
  const int cell_h = panel_title_h + panel_h + bottom_h;
  const int columns = options.columns == 0 ? static_cast<int>(panels.size())
                                           : std::min(options.columns, static_cast<int>(panels.size()));
  const int rows = (static_cast<int>(panels.size()) + columns - 1) / columns;
  const int title_h = figures_detail::text_size(title, title_style).height + 2 * 12;

  // The colour bar column: bar, ticks and labels, the vertical "tsdf [m]" label, the key.
  const int bar_w = 22;
  const int bar_h = std::max(panel_h, 160);
  const double bar_step = figures_detail::nice_step(2 * options.scale_m, 6);
  const std::vector<double> bar_ticks = figures_detail::nice_ticks(-options.scale_m, options.scale_m, 6);
  int bar_label_w = 0;
  for (double t : bar_ticks) {
    bar_label_w =
        std::max(bar_label_w, figures_detail::text_size(figures_detail::format_tick(t, bar_step), tick_style).width);
  }
  const std::string key_text = "unobserved";
  const int key_h = 14;
  const int key_text_w = figures_detail::text_size(key_text, tick_style).width;
  const int bar_column_w =
      std::max(bar_w + tick_len + gap + bar_label_w + 2 * gap + label_h + gap, bar_w + gap + key_text_w);

  const int grid_w = columns * cell_w + (columns - 1) * column_gap;
  const int grid_h = rows * cell_h + (rows - 1) * row_gap;
  const int width = std::max(margin + grid_w + column_gap + bar_column_w + margin,
                             figures_detail::text_size(title, title_style).width + 2 * margin);
  const int bar_needs_h = panel_title_h + bar_h + gap * 3 + key_h + 2 * gap;
  const int height = title_h + std::max(grid_h, bar_needs_h) + margin;

  SliceFigure figure;
  figure.pixels_per_voxel = scale_px;
  figure.image_bgr = cv::Mat(height, width, CV_8UC3, figures_detail::kWhite);
  cv::Mat& image = figure.image_bgr;
  figures_detail::draw_text(image, title, {width / 2, 12}, HAlign::kCenter, VAlign::kTop, title_style);

  for (size_t p = 0; p < panels.size(); ++p) {
    const VolumeSlice& s = panels[p].slice;
    const int col = static_cast<int>(p) % columns, row = static_cast<int>(p) / columns;
    const int cell_x = margin + col * (cell_w + column_gap);
    const int cell_y = title_h + row * (cell_h + row_gap);
    const int u_px = static_cast<int>(s.nu) * scale_px, v_px = static_cast<int>(s.nv) * scale_px;
    const cv::Rect rect(cell_x + left_w, cell_y + panel_title_h, u_px, v_px);
    figure.panels_px.push_back(rect);
    // Voxels: row r = 0 at the bottom.
    for (int64_t r = 0; r < s.nv; ++r) {
      for (int64_t c = 0; c < s.nu; ++c) {
        const size_t idx = s.cell(c, r);
        const cv::Vec3b colour = s.weight[idx] > 0 ? slice_colour_bgr(s.tsdf_m[idx], options.scale_m) : kUnobservedBgr;
        const cv::Rect cell(rect.x + static_cast<int>(c) * scale_px, rect.y + static_cast<int>(s.nv - 1 - r) * scale_px,
                            scale_px, scale_px);
        image(cell).setTo(cv::Scalar(colour[0], colour[1], colour[2]));
      }
    }
    cv::rectangle(image, {rect.x - 1, rect.y - 1}, {rect.x + rect.width, rect.y + rect.height}, figures_detail::kBlack,
                  1);
    figures_detail::draw_text(image, panels[p].title, {rect.x + rect.width / 2, cell_y + 4}, HAlign::kCenter,
                              VAlign::kTop, panel_title_style);
    // Ticks along u (bottom) and v (left), world metres.
    const int bottom = rect.y + rect.height;
    for (double t : ticks[p].u) {
      const int x = rect.x + static_cast<int>(std::lround((t - s.u_edge_min_m) / s.voxel_size_m * scale_px));
      cv::line(image, {x, bottom}, {x, bottom + tick_len}, figures_detail::kBlack, 1);
      figures_detail::draw_text(image, figures_detail::format_tick(t, ticks[p].u_step), {x, bottom + tick_len + gap},
                                HAlign::kCenter, VAlign::kTop, tick_style);
    }
    figures_detail::draw_text(image, std::string(kAxisNames[static_cast<size_t>(s.u_axis)]) + " [m]",
                              {rect.x + rect.width / 2, bottom + tick_len + gap + tick_h + 2 * gap}, HAlign::kCenter,
                              VAlign::kTop, label_style);
    for (double t : ticks[p].v) {
      const int y = bottom - static_cast<int>(std::lround((t - s.v_edge_min_m) / s.voxel_size_m * scale_px));
      cv::line(image, {rect.x - 1 - tick_len, y}, {rect.x - 1, y}, figures_detail::kBlack, 1);
      figures_detail::draw_text(image, figures_detail::format_tick(t, ticks[p].v_step),
                                {rect.x - 1 - tick_len - gap, y}, HAlign::kRight, VAlign::kCenter, tick_style);
    }
    figures_detail::draw_text_vertical(image, std::string(kAxisNames[static_cast<size_t>(s.v_axis)]) + " [m]",
                                       {cell_x + label_h / 2 + gap, rect.y + rect.height / 2}, label_style);
  }

  // The one colour bar, right of the grid, level with the first row of panels.
  const int bar_x = margin + grid_w + column_gap;
  const int bar_y = title_h + panel_title_h;
  figure.colour_bar_px = cv::Rect(bar_x, bar_y, bar_w, bar_h);
  for (int y = 0; y < bar_h; ++y) {
    const double value = options.scale_m * (1.0 - 2.0 * double(y) / double(bar_h - 1));  // top +, bottom −
    const cv::Vec3b colour = slice_colour_bgr(value, options.scale_m);
    image(cv::Rect(bar_x, bar_y + y, bar_w, 1)).setTo(cv::Scalar(colour[0], colour[1], colour[2]));
  }
  cv::rectangle(image, {bar_x - 1, bar_y - 1}, {bar_x + bar_w, bar_y + bar_h}, figures_detail::kBlack, 1);
  for (double t : bar_ticks) {
    const int y = bar_y + static_cast<int>(std::lround((options.scale_m - t) / (2 * options.scale_m) * (bar_h - 1)));
    cv::line(image, {bar_x + bar_w, y}, {bar_x + bar_w + tick_len, y}, figures_detail::kBlack, 1);
    figures_detail::draw_text(image, figures_detail::format_tick(t, bar_step), {bar_x + bar_w + tick_len + gap, y},
                              HAlign::kLeft, VAlign::kCenter, tick_style);
  }
  figures_detail::draw_text_vertical(
      image, "signed distance [m]",
      {bar_x + bar_w + tick_len + gap + bar_label_w + 2 * gap + label_h / 2, bar_y + bar_h / 2}, label_style);
  figure.unobserved_key_px = cv::Rect(bar_x, bar_y + bar_h + 3 * gap, bar_w, key_h);
  image(figure.unobserved_key_px).setTo(cv::Scalar(kUnobservedBgr[0], kUnobservedBgr[1], kUnobservedBgr[2]));
  cv::rectangle(image, {bar_x - 1, figure.unobserved_key_px.y - 1}, {bar_x + bar_w, figure.unobserved_key_px.y + key_h},
                figures_detail::kBlack, 1);
  figures_detail::draw_text(image, key_text, {bar_x + bar_w + gap, figure.unobserved_key_px.y + key_h / 2},
                            HAlign::kLeft, VAlign::kCenter, tick_style);
  return figure;
}

void write_slice_csv(const std::filesystem::path& csv_file, const VolumeSlice& slice) {
  std::error_code ec;
  if (csv_file.has_parent_path()) std::filesystem::create_directories(csv_file.parent_path(), ec);
  std::ofstream out(csv_file, std::ios::binary | std::ios::trunc);
  if (!out) throw Error(ErrorCode::kIo, csv_file.string() + ": cannot open for writing");
  out << "i,j,tsdf_m,weight\n";
  char line[128];
  for (int64_t r = 0; r < slice.nv; ++r) {
    for (int64_t c = 0; c < slice.nu; ++c) {
      const size_t idx = slice.cell(c, r);
      std::snprintf(line, sizeof line, "%lld,%lld,%.9g,%.9g\n", static_cast<long long>(slice.u0 + c),
                    static_cast<long long>(slice.v0 + r), double(slice.tsdf_m[idx]), double(slice.weight[idx]));
      out << line;
    }
  }
  out.close();
  if (!out) throw Error(ErrorCode::kIo, csv_file.string() + ": write failed");
}

SliceFigure write_slice_png(const std::filesystem::path& png_file, const VolumeConfig& config, const VolumeData& data,
                            const SliceSpec& spec, const SliceFigureOptions& options,
                            const std::optional<SliceWindow>& window) {
  std::vector<TitledSlice> panels{{"", extract_slice(config, data, spec, window)}};
  SliceFigure figure = render_slice_figure(panels, options);
  figures_detail::write_png(png_file, figure.image_bgr);
  if (options.write_csv) {
    std::filesystem::path csv = png_file;
    csv.replace_extension(".csv");
    write_slice_csv(csv, panels.front().slice);
  }
  return figure;
}

SliceFigure write_slice_panels_png(const std::filesystem::path& png_file, const std::vector<TitledSlice>& panels,
                                   const SliceFigureOptions& options) {
  SliceFigure figure = render_slice_figure(panels, options);
  figures_detail::write_png(png_file, figure.image_bgr);
  if (options.write_csv) {
    for (size_t p = 0; p < panels.size(); ++p) {
      const std::filesystem::path csv =
          png_file.parent_path() / (png_file.stem().string() + "_" + std::to_string(p) + ".csv");
      write_slice_csv(csv, panels[p].slice);
    }
  }
  return figure;
}

}  // namespace forcefield
