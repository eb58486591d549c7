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

#include <Eigen/Core>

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
  std::vector<float> free_to_m;     // the free-to image itself (the "came" rule's reference)
  std::vector<float> hidden_tiles;  // the same over the hidden-from image (empty: the decay is off)
  static DepthPyramid build(const DepthImage& depth, const IntegrationParams& params);
};
/// Floats in the device's tile buffer for a W × H image: three pyramids of (max, min) tiles, the
/// pair that carries 1 − λ_h (at float 6·pyramid_tile_count), the "came" header
/// (kCameHeaderFloats, shared_types.h) and the camera's previous free-to image (W·H floats).
inline constexpr uint32_t kCameHeaderFloats = 20;
uint64_t integration_tile_floats(uint32_t width_px, uint32_t height_px);
/// Float offsets of the "came" header and of the previous frame's free-to image in that buffer.
uint64_t came_header_float_offset(uint32_t width_px, uint32_t height_px);
uint64_t came_image_float_offset(uint32_t width_px, uint32_t height_px);

/// Forgetting's "came" rule (IntegrationParams::forget_came, docs/merging.md "Forgetting"): what a
/// camera's previous frame showed, kept by both integrators per camera id while forgetting is on.
struct CameReference {
  uint32_t width_px = 0, height_px = 0;
  Intrinsics K;
  Eigen::Matrix4d T_C_W = Eigen::Matrix4d::Identity();  // that frame's world → camera
  std::vector<float> free_to_m;                         // its free-to image (mask_invalid_depth), row-major
};
/// The window of "seen through" for a camera that has moved since its previous frame: the pixel
/// the point projects to and kCameWindowPx pixels on each side. A point on a static object's
/// silhouette projects, from a slightly moved camera, onto or next to that object's silhouette
/// there, so some of the object's pixels lie in the window and the test fails, as it should; a new
/// obstacle's surface point lies where the previous frame saw the background. Small, so that an
/// obstacle moving more than kCameWindowPx pixels per frame is still seen as new (1 px is 2.6 mm at
/// 1 m for a 385 px focal length).
inline constexpr int kCameWindowPx = 2;
/// A camera that has not moved (came_camera_still(): its previous pose within these of its current
/// one) reads the point's own pixel only, and only a reading there of a surface at or before the
/// point denies "came"; a pixel without a reading (0: a dropout) does not. Its rays are the same as
/// a frame ago: the voxel's own ray saw it free, a static silhouette stays where it was and needs
/// no window, and an obstacle moving less than kCameWindowPx pixels per frame — a box sliding at
/// 14 cm/s, 2 px a frame at 30 Hz in `simulate --scenarios crossing` — is still seen as new. A
/// dropout must not deny it: the voxel would merge the surface into its free history and never be
/// asked again (in that scenario, with dropouts denying, the hand ended 15 mm from its goal).
inline constexpr double kCameStillTranslationM = 1e-3;
inline constexpr double kCameStillRotationRad = 1e-3;
bool came_camera_still(const Eigen::Matrix4d& T_R_C);
/// The depth margin of "seen through", in voxels: every ray of the window must reach at least this
/// far beyond the point. Small against how far a surface moves along the ray in a frame (the
/// crossing box's face: about 5 mm at 30 Hz); depth noise needs no more where it matters, since on a
/// static surface seen by a moving camera the window holds that surface at about the point's depth.
inline constexpr double kCameMarginVoxels = 0.5;
/// Whether the reference frame saw free space where the ray through a voxel meets the surface now:
/// the voxel at p_C (this frame's camera, metres), the surface f_m beyond it along the ray,
/// p_hit = p_C + f_m·p_C/‖p_C‖, at p_R = T_R_C·p_hit in the reference camera (T_R_C =
/// reference.T_C_W · T_W_C): in front of it (z_R > 0), its nearest pixel (nearest_pixel()) and the
/// window_px pixels around it inside the image, and every one of those pixels' free-to depth
/// ≥ z_R + margin_m (a valid depth beyond the point, or a ray beyond the range; 0 = no evidence).
/// window_px: 0 where came_camera_still(T_R_C) — then the pixel alone, and 0 there passes — else
/// kCameWindowPx.
bool seen_through(const CameReference& reference, const Eigen::Matrix4d& T_R_C, const Eigen::Vector3d& p_C, double f_m,
                  double margin_m, int window_px);

}  // namespace forcefield
