#pragma once
// The per-frame depth image as the integration reads it (no Vulkan), shared by the GPU path
// (ProjectiveIntegrator uploads exactly this) and the CPU twins: every invalid pixel mapped to 0,
// and a min/max depth pyramid over it that the block classification (cull.comp, CpuBlockCuller)
// reads. Level 0 holds one tile per kDepthTileBasePx² pixels, each further level one per 2 × 2
// tiles of the level below, until one tile covers the image.
// Thread safety: pure functions writing only the buffers they are given; any thread.

#include <array>
#include <cstdint>
#include <vector>

#include "forcefield/camera.h"
#include "forcefield/volume_config.h"

namespace forcefield {

inline constexpr uint32_t kDepthTileBasePx = 8;     // level 0: 8 × 8 pixel tiles
inline constexpr uint32_t kDepthTileBaseShift = 3;  // log2(kDepthTileBasePx)
static_assert(kDepthTileBasePx == 1u << kDepthTileBaseShift);
inline constexpr uint32_t kDepthPyramidMaxLevels = 12;
/// cull.comp and CpuBlockCuller read the finest level whose kCullTileSpan tiles cover a block's
/// footprint, so at most (kCullTileSpan + 1)² tiles per block.
inline constexpr uint32_t kCullTileSpan = 4;

/// Writes depth.width·depth.height values (metres) to depth_out: the pixel's depth where it is
/// valid (finite, > min_depth_m, ≤ max_depth_m, compared in float as stored), else 0. The
/// shaders then need a single `d > 0` test, and both sides agree on what is invalid.
///
/// When free_to_out is given, it receives the same number of values: how far the pixel's ray is
/// known to be free (forgetting's evidence, docs/merging.md "Forgetting"): the depth where it is
/// valid; max_depth_m where the depth is beyond the integration range (> max_depth_m, +inf
/// included: ROS REP 117's "no return within range" — the ray met nothing before max_depth_m, the
/// rule of voxblox's `allow_clear`); for a finite negative depth d with −d > min_depth_m (a pixel
/// the self-filter masked, depth_mask.h: the ray met the robot at −d) max_depth_m, or
/// min(−d, max_depth_m) with params.robot_blocks_forgetting; 0 elsewhere (0, NaN, −inf, ≤ min_depth_m in magnitude: no
/// evidence). Such pixels are never integrated; they only let a nearby ghost be forgotten.
///
/// With the hidden decay on (params.robot_hidden_decay_rate rounds to a rate > 0), a masked pixel
/// (finite d < 0 with −d > min_depth_m) is written to depth_out as d itself, the robot's depth
/// negated, instead of 0: still invalid to every `d > 0` test, and integrate.comp reads from it
/// which voxels the robot hides (camera z > −d). hidden_from_out, when given, receives −d there and
/// kNoRobotDepthM elsewhere, the image whose pyramid (its min channel: the nearest robot depth per
/// tile) lets the cull keep the blocks behind the robot.
inline constexpr float kNoRobotDepthM = 3.0e38f;
void mask_invalid_depth(const DepthImage& depth, const IntegrationParams& params, float* depth_out,
                        float* free_to_out = nullptr, float* hidden_from_out = nullptr);
/// True where mask_invalid_depth reads a raw depth as a pixel the self-filter masked.
inline bool is_robot_pixel(float d, float min_depth_m) { return d < 0.0f && -d > min_depth_m && -d < kNoRobotDepthM; }

/// Tiles of pyramid level l: ceil(W / (8·2^l)) × ceil(H / (8·2^l)) for a W × H pixel image.
std::array<uint32_t, 2> pyramid_level_tiles(uint32_t width_px, uint32_t height_px, uint32_t level);
/// Levels until one tile covers the image (at most kDepthPyramidMaxLevels); cull.comp walks the
/// same sequence.
uint32_t pyramid_level_count(uint32_t width_px, uint32_t height_px);
/// Tiles over every level.
uint64_t pyramid_tile_count(uint32_t width_px, uint32_t height_px);

/// Fills tiles (2·pyramid_tile_count floats, levels one after another, row-major) with
/// (max depth, min depth) per tile of a masked image (invalid pixels already 0, so the min is 0
/// wherever a tile holds an invalid pixel). Max and min are exact: the pyramid is the same bits
/// wherever it is built.
void build_depth_pyramid(const float* depth_m, uint32_t width_px, uint32_t height_px, float* tiles);

/// Forgetting's evidence that the scene is free around a voxel (docs/merging.md, "Forgetting"),
/// twin of ff_confidently_free in shaders/integrate.comp: the pixel rectangle that holds the
/// projection of the sphere of radius_m around the voxel (at p_C = (x, y, z), projecting to
/// (u, v); sphere_pixel_bounds) lies inside the image and every ray in it is known free at least
/// radius_m beyond the voxel (free-to depth ≥ z_m + radius_m; a valid depth, or max_depth_m for a
/// pixel beyond the range, see mask_invalid_depth) — read conservatively from the free-to pyramid
/// (`free_tiles`, build_depth_pyramid over the free-to image; its min channel): the finest level on
/// which the rectangle spans at most kFreeDiscTileSpan + 1 tiles per axis, the minimum over them.
/// False when z_m ≤ radius_m.
inline constexpr uint32_t kFreeDiscTileSpan = 4;
bool confidently_free(const float* free_tiles, uint32_t width_px, uint32_t height_px, uint32_t levels, double fx_px,
                      double fy_px, double u_px, double v_px, double x_m, double y_m, double z_m, double radius_m);
/// The exact pixel bounds (u_lo, u_hi, v_lo, v_hi) of the projection of the sphere of radius_m
/// around p_C = (x, y, z) (z > radius_m), whose centre projects to (u, v): the tangent planes
/// through the camera's axes. The square u ± r·f/z of the centre's depth misses part of it off
/// the axis, by 1/cos θ radially (15 % at 30°): there a true surface read as free space.
std::array<double, 4> sphere_pixel_bounds(double fx_px, double fy_px, double u_px, double v_px, double x_m, double y_m,
                                          double z_m, double radius_m);

/// A masked depth image and its pyramids, as the CPU twins use them. The device's tile buffer
/// holds `tiles`, then `free_tiles` (only filled when forgetting is on), then `hidden_tiles` (only
/// filled when the hidden decay is on), then one (1 − λ_h, 0) pair: kIntegrationTileFloats.
struct DepthPyramid {
  uint32_t width_px = 0, height_px = 0, levels = 0;
  std::vector<float> depth_m;       // masked, row-major
  std::vector<float> tiles;         // (max, min) per tile, as build_depth_pyramid writes them
  std::vector<float> free_tiles;    // the same over the free-to image (confidently_free reads it)
  std::vector<float> hidden_tiles;  // the same over the hidden-from image (empty: the decay is off)
  static DepthPyramid build(const DepthImage& depth, const IntegrationParams& params);
};
/// Floats in the device's tile buffer for a W × H image: three pyramids of (max, min) tiles and
/// the pair that carries 1 − λ_h (at float 6·pyramid_tile_count).
uint64_t integration_tile_floats(uint32_t width_px, uint32_t height_px);

}  // namespace forcefield
