#pragma once
// Colour-mapped PNG figures of 2-D slices through a TSDF volume (the paper's Fig. 2), and the
// slice as CSV.
//
// A slice is the plane of voxels with a fixed index along one world axis (x, y or z). Its
// in-plane axes (u, v) are, for a slice normal to
//   x: (u, v) = (y, z)     y: (u, v) = (x, z)     z: (u, v) = (x, y)
// u runs left → right and v bottom → top in the image: an x slice is seen from +x (looking
// along −x), a y slice from −y (looking along +y), a z slice from above (looking along −z), none
// mirrored, with z up in x and y slices.
// Positions are world metres; a voxel [i, j, k] has its centre at
// min_corner_m + voxel_size_m · (i + ½, j + ½, k + ½) (forcefield/volume_config.h), and covers
// ±½ voxel around it: tick labels on a panel's edges are world coordinates of those cells.
//
// Colours: the signed distance maps onto a FIXED scale [−scale_m, +scale_m] chosen by the caller
// (normally μ, so that several volumes are comparable) with a diverging map: dark blue at −scale
// (inside / behind the surface), white at 0 (the surface), dark red at +scale (free space).
// The stops are ColorBrewer's 11-class "RdBu" (Cynthia Brewer, colorbrewer2.org), designed for
// perceptually even steps, interpolated linearly in RGB between stops. Values beyond the scale
// saturate. Unobserved voxels (weight ≤ 0) are drawn in a neutral mid grey (128, 128, 128),
// which no colour of the map matches. Text is ASCII (OpenCV Hershey fonts): "mu" for μ.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "forcefield/volume_config.h"

namespace forcefield {

/// The world axis a slice is normal to: x = 0, y = 1, z = 2.
enum class SliceAxis : int { kX = 0, kY = 1, kZ = 2 };

/// "x" | "y" | "z" (case-insensitive); Error{kInvalidArgument} otherwise.
SliceAxis parse_slice_axis(std::string_view name);
const char* to_string(SliceAxis axis) noexcept;

/// A slice: the plane of voxels with index `index` (a volume index, 0 … dims[axis] − 1, not
/// relative to a VolumeData box) along `axis`.
struct SliceSpec {
  SliceAxis axis = SliceAxis::kZ;
  int64_t index = 0;
};

/// The slice whose voxels contain the world coordinate `position_m` (metres along `axis`):
/// index = floor((position_m − min_corner_m[axis]) / voxel_size_m). Error{kInvalidArgument}
/// when the position is not finite or lies outside [min corner, max corner) along that axis.
SliceSpec slice_at_position(const VolumeConfig& config, SliceAxis axis, double position_m);

/// Parses a comma-separated list of slices: "AXIS:INDEX" (a voxel index, e.g. "z:128") or
/// "AXIS@METRES" (a world coordinate converted by slice_at_position, e.g. "y@0.0"), for example
/// "x:256,z@0.05". Error{kInvalidArgument} naming the item for bad syntax or an index outside
/// 0 … dims[axis] − 1.
std::vector<SliceSpec> parse_slice_specs(std::string_view text, const VolumeConfig& config);

/// A rectangle of the slice plane in world metres along (u, v); voxels whose centres lie in
/// [u_min_m, u_max_m] × [v_min_m, v_max_m] are kept (a crop, e.g. around the object).
struct SliceWindow {
  double u_min_m = 0, u_max_m = 0, v_min_m = 0, v_max_m = 0;
};

/// The voxels of one slice. Cell (c, r), c = 0 … nu − 1, r = 0 … nv − 1, is the voxel with
/// volume index u0 + c along u_axis and v0 + r along v_axis; it is stored at r·nu + c (r = 0 is
/// the BOTTOM row of the image).
struct VolumeSlice {
  SliceAxis axis = SliceAxis::kZ;
  int64_t index = 0;           // volume voxel index along `axis`
  double position_m = 0;       // world coordinate (metres) of the slice's voxel centres along `axis`
  int u_axis = 0, v_axis = 1;  // world axes (0 = x, 1 = y, 2 = z) of the columns and rows
  int64_t u0 = 0, v0 = 0;      // volume voxel indices of the first column / row
  int64_t nu = 0, nv = 0;      // columns, rows
  double voxel_size_m = 0;
  double u_edge_min_m = 0;    // world coordinate of the low edge of column 0 along u_axis
  double v_edge_min_m = 0;    // world coordinate of the low edge of row 0 along v_axis
  double truncation_m = 0;    // μ of the volume it came from
  std::vector<float> tsdf_m;  // nu·nv values, metres
  std::vector<float> weight;  // nu·nv values, 0 = unobserved

  size_t cell(int64_t c, int64_t r) const { return static_cast<size_t>(r * nu + c); }
};

/// Copies slice `spec` out of `data` (a box of the volume described by `config`; the box must
/// contain the whole slice plane, or the window's part of it). Error{kInvalidArgument} for an
/// index outside the volume or the box, an inconsistent `data`, or a window holding no voxel.
VolumeSlice extract_slice(const VolumeConfig& config, const VolumeData& data, const SliceSpec& spec,
                          const std::optional<SliceWindow>& window = std::nullopt);

/// The ideal slice of an analytic signed distance sdf_W(p_W) (world metres → metres): every
/// voxel observed (weight 1), tsdf = the distance at the voxel centre clamped to [−μ, μ] —
/// Fig. 2a's "digital twin" panel. Same geometry as extract_slice over the whole volume.
VolumeSlice analytic_slice(const VolumeConfig& config, const SliceSpec& spec,
                           const std::function<double(const Eigen::Vector3d&)>& sdf_W,
                           const std::optional<SliceWindow>& window = std::nullopt);

/// The colour (B, G, R) of a signed distance on the scale [−scale_m, scale_m] (see the top of
/// this file); values beyond saturate, NaN gives the unobserved grey.
cv::Vec3b slice_colour_bgr(double tsdf_m, double scale_m);
/// The colour of unobserved voxels: neutral grey (128, 128, 128).
inline const cv::Vec3b kUnobservedBgr{128, 128, 128};

struct SliceFigureOptions {
  double scale_m = 0;        // colour scale [−scale_m, +scale_m] in metres (> 0), normally μ
  int pixels_per_voxel = 0;  // 0 = auto: smallest integer that makes the largest panel ≥ 400 px
                             // along its longer side, at most 32 (and at least 1)
  std::string title;         // figure title; "" = an automatic one naming the slice
  int columns = 0;           // panels per row; 0 = all panels in one row
  bool write_csv = false;    // write_slice_png / write_slice_panels_png also write CSV files
};

struct TitledSlice {
  std::string title;  // the panel's title, e.g. "average" or "exp n=3"
  VolumeSlice slice;
};

/// A rendered figure and where things are in it (pixels, x right, y down).
struct SliceFigure {
  cv::Mat image_bgr;  // CV_8UC3, white background
  int pixels_per_voxel = 1;
  std::vector<cv::Rect> panels_px;  // the voxel area of each panel (nu·s × nv·s pixels)
  cv::Rect colour_bar_px;           // the one colour bar: top row = +scale_m, bottom = −scale_m
  cv::Rect unobserved_key_px;       // the grey "unobserved" swatch below the colour bar

  /// Centre pixel of cell (c, r) of panel p (r = 0 is the bottom row).
  cv::Point cell_centre_px(size_t panel, int64_t c, int64_t r) const;
};

/// Renders panels side by side (options.columns per row) on one shared colour scale with one
/// colour bar (tick labels in metres) and an "unobserved" key, each panel titled and with world
/// tick labels (metres) along its bottom and left edges. Error{kInvalidArgument} for no panels,
/// scale_m ≤ 0 / non-finite, pixels_per_voxel < 0, columns < 0, or an empty slice.
SliceFigure render_slice_figure(const std::vector<TitledSlice>& panels, const SliceFigureOptions& options);

/// One slice of one volume as a PNG at `png_file` (parent directories created). With
/// options.write_csv also writes the slice as CSV to png_file with the extension ".csv"
/// (write_slice_csv). An empty options.title becomes "TSDF slice <axis> = <position> m
/// (<i|j|k> = <index>), colour scale +/-<scale> m". Returns the figure (as written).
/// Errors: as extract_slice and render_slice_figure; Error{kIo} if a file cannot be written.
SliceFigure write_slice_png(const std::filesystem::path& png_file, const VolumeConfig& config, const VolumeData& data,
                            const SliceSpec& spec, const SliceFigureOptions& options,
                            const std::optional<SliceWindow>& window = std::nullopt);

/// Several slices (e.g. "analytic", "average", "minimum", "exp n=1" …) in one PNG on one
/// colour scale — the paper's Fig. 2. With options.write_csv panel p is also written to
/// <png stem>_<p>.csv next to the PNG. An empty title names the first panel's slice.
SliceFigure write_slice_panels_png(const std::filesystem::path& png_file, const std::vector<TitledSlice>& panels,
                                   const SliceFigureOptions& options);

/// CSV with the header "i,j,tsdf_m,weight" and one row per cell, rows r = 0 … nv − 1 outer,
/// columns c inner: i = volume voxel index along u_axis (u0 + c), j = along v_axis (v0 + r),
/// tsdf_m in metres, weight (0 = unobserved). Error{kIo} naming the file on failure.
void write_slice_csv(const std::filesystem::path& csv_file, const VolumeSlice& slice);

}  // namespace forcefield
