#include "forcefield/depth_pyramid.h"

#include <algorithm>
#include <cmath>

namespace forcefield {

void mask_invalid_depth(const DepthImage& depth, const IntegrationParams& params, float* depth_out, float* free_to_out,
                        float* hidden_from_out) {
  const float min_d = static_cast<float>(params.min_depth_m);
  const float max_d = static_cast<float>(std::min(params.max_depth_m, 3.0e38));
  const bool hidden = forget_fixed_point(params).hidden_rate_q != 0;
  for (size_t p = 0; p < depth.depth_m.size(); ++p) {
    const float d = depth.depth_m[p];
    const bool valid = std::isfinite(d) && d > min_d && d <= max_d;
    // The hidden decay keeps a masked pixel's negated depth (still invalid: < 0).
    depth_out[p] = valid ? d : (hidden && is_robot_pixel(d, min_d) ? d : 0.0f);
  }
  if (hidden_from_out) {
    for (size_t p = 0; p < depth.depth_m.size(); ++p) {
      const float d = depth.depth_m[p];
      hidden_from_out[p] = is_robot_pixel(d, min_d) ? -d : kNoRobotDepthM;
    }
  }
  if (!free_to_out) return;
  for (size_t p = 0; p < depth.depth_m.size(); ++p) {
    const float d = depth.depth_m[p];
    // NaN fails every comparison; +inf is beyond the range; −inf is no evidence; a finite
    // negative depth is a masked pixel: the ray met the robot at −d, and what the robot hides is
    // read as free to the range unless the robot blocks forgetting (IntegrationParams).
    const bool robot = d < 0.0f && std::isfinite(d) && -d > min_d;
    const float a = robot ? (params.robot_blocks_forgetting ? -d : INFINITY) : d;
    free_to_out[p] = a > max_d ? max_d : (a > min_d ? a : 0.0f);
  }
}

std::array<uint32_t, 2> pyramid_level_tiles(uint32_t width_px, uint32_t height_px, uint32_t level) {
  const uint32_t px = kDepthTileBasePx << level;
  return {(width_px + px - 1) / px, (height_px + px - 1) / px};
}

uint32_t pyramid_level_count(uint32_t width_px, uint32_t height_px) {
  uint32_t levels = 1;
  while (levels < kDepthPyramidMaxLevels && (kDepthTileBasePx << (levels - 1)) < std::max(width_px, height_px)) {
    ++levels;
  }
  return levels;
}

uint64_t pyramid_tile_count(uint32_t width_px, uint32_t height_px) {
  uint64_t n = 0;
  for (uint32_t l = 0; l < pyramid_level_count(width_px, height_px); ++l) {
    const auto t = pyramid_level_tiles(width_px, height_px, l);
    n += uint64_t{t[0]} * t[1];
  }
  return n;
}

void build_depth_pyramid(const float* depth_m, uint32_t width, uint32_t height, float* tiles) {
  // Level 0 from the pixels.
  const auto t0 = pyramid_level_tiles(width, height, 0);
  for (uint32_t ty = 0; ty < t0[1]; ++ty) {
    for (uint32_t tx = 0; tx < t0[0]; ++tx) {
      float d_max = 0.0f, d_min = 3.0e38f;
      const uint32_t y1 = std::min(height, (ty + 1) * kDepthTileBasePx);
      const uint32_t x1 = std::min(width, (tx + 1) * kDepthTileBasePx);
      for (uint32_t y = ty * kDepthTileBasePx; y < y1; ++y) {
        const float* row = depth_m + static_cast<size_t>(y) * width;
        for (uint32_t x = tx * kDepthTileBasePx; x < x1; ++x) {
          d_max = std::max(d_max, row[x]);
          d_min = std::min(d_min, row[x]);
        }
      }
      float* t = tiles + 2 * (static_cast<size_t>(ty) * t0[0] + tx);
      t[0] = d_max;
      t[1] = d_min;
    }
  }
  // Each further level from its 2 × 2 children.
  const uint32_t levels = pyramid_level_count(width, height);
  size_t child_offset = 0;
  for (uint32_t l = 1; l < levels; ++l) {
    const auto tc = pyramid_level_tiles(width, height, l - 1);
    const auto tp = pyramid_level_tiles(width, height, l);
    const size_t offset = child_offset + size_t{tc[0]} * tc[1];
    for (uint32_t ty = 0; ty < tp[1]; ++ty) {
      for (uint32_t tx = 0; tx < tp[0]; ++tx) {
        float d_max = 0.0f, d_min = 3.0e38f;
        for (uint32_t cy = 2 * ty; cy < std::min(tc[1], 2 * ty + 2); ++cy) {
          for (uint32_t cx = 2 * tx; cx < std::min(tc[0], 2 * tx + 2); ++cx) {
            const float* c = tiles + 2 * (child_offset + size_t{cy} * tc[0] + cx);
            d_max = std::max(d_max, c[0]);
            d_min = std::min(d_min, c[1]);
          }
        }
        float* t = tiles + 2 * (offset + size_t{ty} * tp[0] + tx);
        t[0] = d_max;
        t[1] = d_min;
      }
    }
    child_offset = offset;
  }
}

DepthPyramid DepthPyramid::build(const DepthImage& depth, const IntegrationParams& params) {
  DepthPyramid out;
  out.width_px = static_cast<uint32_t>(depth.width);
  out.height_px = static_cast<uint32_t>(depth.height);
  out.levels = pyramid_level_count(out.width_px, out.height_px);
  out.depth_m.resize(depth.depth_m.size());
  std::vector<float> free_to_m(depth.depth_m.size());
  const bool hidden = forget_fixed_point(params).hidden_rate_q != 0;
  std::vector<float> hidden_from_m(hidden ? depth.depth_m.size() : 0);
  mask_invalid_depth(depth, params, out.depth_m.data(), free_to_m.data(), hidden ? hidden_from_m.data() : nullptr);
  out.tiles.resize(2 * pyramid_tile_count(out.width_px, out.height_px));
  build_depth_pyramid(out.depth_m.data(), out.width_px, out.height_px, out.tiles.data());
  out.free_tiles.resize(out.tiles.size());
  build_depth_pyramid(free_to_m.data(), out.width_px, out.height_px, out.free_tiles.data());
  out.free_to_m = std::move(free_to_m);
  if (hidden) {
    out.hidden_tiles.resize(out.tiles.size());
    build_depth_pyramid(hidden_from_m.data(), out.width_px, out.height_px, out.hidden_tiles.data());
  }
  return out;
}

uint64_t integration_tile_floats(uint32_t width_px, uint32_t height_px) {
  return came_image_float_offset(width_px, height_px) + uint64_t{width_px} * height_px;
}

uint64_t came_header_float_offset(uint32_t width_px, uint32_t height_px) {
  return 6 * pyramid_tile_count(width_px, height_px) + 2;
}

uint64_t came_image_float_offset(uint32_t width_px, uint32_t height_px) {
  return came_header_float_offset(width_px, height_px) + kCameHeaderFloats;
}

bool came_camera_still(const Eigen::Matrix4d& T_R_C) {
  const double cos_angle = std::clamp(0.5 * (T_R_C.topLeftCorner<3, 3>().trace() - 1.0), -1.0, 1.0);
  return T_R_C.topRightCorner<3, 1>().norm() < kCameStillTranslationM && std::acos(cos_angle) < kCameStillRotationRad;
}

bool seen_through(const CameReference& reference, const Eigen::Matrix4d& T_R_C, const Eigen::Vector3d& p_C, double f_m,
                  double margin_m, int window_px) {
  const Eigen::Vector3d p_hit_C = p_C + f_m * p_C.normalized();
  const Eigen::Vector3d p_R = T_R_C.topLeftCorner<3, 3>() * p_hit_C + T_R_C.topRightCorner<3, 1>();
  if (!(p_R.z() > 0)) return false;
  int u = 0, v = 0;
  if (!nearest_pixel(reference.K, project(reference.K, p_R), u, v)) return false;
  const int w = static_cast<int>(reference.width_px), h = static_cast<int>(reference.height_px);
  if (u < window_px || v < window_px || u + window_px >= w || v + window_px >= h) return false;
  // In float, as the device compares.
  const float needed = static_cast<float>(p_R.z()) + static_cast<float>(margin_m);
  if (window_px == 0) {
    // A camera that has not moved: its ray through this pixel is the one that saw the voxel free
    // before. Only a previous reading of a surface at or before the point denies it; a pixel without
    // a reading (a dropout) does not (see came_camera_still()).
    const float d = reference.free_to_m[size_t(v) * size_t(w) + size_t(u)];
    return !(d > 0.0f) || d >= needed;
  }
  for (int y = v - window_px; y <= v + window_px; ++y) {
    for (int x = u - window_px; x <= u + window_px; ++x) {
      if (!(reference.free_to_m[size_t(y) * size_t(w) + size_t(x)] >= needed)) return false;
    }
  }
  return true;
}

std::array<double, 4> sphere_pixel_bounds(double fx_px, double fy_px, double u_px, double v_px, double x_m, double y_m,
                                          double z_m, double radius_m) {
  // The planes x = t·z through the camera's y axis tangent to the sphere: the distance from the
  // centre, |x − t·z| / √(1 + t²), equals r, so t²(z² − r²) − 2·t·x·z + x² − r² = 0 and
  // t = (x·z ± r·√(x² + z² − r²)) / (z² − r²); u = cx + fx·t with cx = u_c − fx·x/z. The same in y.
  const double den = z_m * z_m - radius_m * radius_m;
  const double s_x = std::sqrt(x_m * x_m + den), s_y = std::sqrt(y_m * y_m + den);
  const double tx = x_m / z_m, ty = y_m / z_m;
  return {u_px + fx_px * ((x_m * z_m - radius_m * s_x) / den - tx),
          u_px + fx_px * ((x_m * z_m + radius_m * s_x) / den - tx),
          v_px + fy_px * ((y_m * z_m - radius_m * s_y) / den - ty),
          v_px + fy_px * ((y_m * z_m + radius_m * s_y) / den - ty)};
}

bool confidently_free(const float* free_tiles, uint32_t width_px, uint32_t height_px, uint32_t levels, double fx_px,
                      double fy_px, double u_px, double v_px, double x_m, double y_m, double z_m, double radius_m) {
  if (!(z_m > radius_m)) return false;  // the sphere reaches the camera's plane
  const auto [u_lo, u_hi, v_lo, v_hi] = sphere_pixel_bounds(fx_px, fy_px, u_px, v_px, x_m, y_m, z_m, radius_m);
  const double lo_u = std::floor(u_lo + 0.5), lo_v = std::floor(v_lo + 0.5);
  const double hi_u = std::floor(u_hi + 0.5), hi_v = std::floor(v_hi + 0.5);
  if (lo_u < 0 || lo_v < 0 || hi_u >= double(width_px) || hi_v >= double(height_px)) return false;  // leaves the image
  const auto lo_x = static_cast<uint32_t>(lo_u), lo_y = static_cast<uint32_t>(lo_v);
  const auto hi_x = static_cast<uint32_t>(hi_u), hi_y = static_cast<uint32_t>(hi_v);
  const uint32_t extent = std::max(hi_x - lo_x, hi_y - lo_y) + 1;
  uint32_t level = 0;
  uint64_t offset = 0;
  while (level + 1 < levels && (kDepthTileBasePx << level) * kFreeDiscTileSpan < extent) {
    const auto t = pyramid_level_tiles(width_px, height_px, level);
    offset += uint64_t{t[0]} * t[1];
    ++level;
  }
  const auto tiles_x = pyramid_level_tiles(width_px, height_px, level)[0];
  const uint32_t shift = kDepthTileBaseShift + level;
  float d_min = INFINITY;
  for (uint32_t ty = lo_y >> shift; ty <= hi_y >> shift; ++ty) {
    for (uint32_t tx = lo_x >> shift; tx <= hi_x >> shift; ++tx) {
      d_min = std::min(d_min, free_tiles[2 * (offset + uint64_t{ty} * tiles_x + tx) + 1]);
    }
  }
  return double(d_min) >= z_m + radius_m;  // a pixel without evidence makes the minimum 0
}

}  // namespace forcefield
