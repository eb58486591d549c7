#include "forcefield/cpu_block_culler.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "forcefield/depth_pyramid.h"
#include "forcefield/validation.h"

namespace forcefield {
namespace {

/// The outcomes of the near-threshold tests of one classification: a forced prefix (the branch
/// being explored), then the double-precision outcome of every further one, recorded.
class Branches {
 public:
  explicit Branches(std::vector<bool> prefix) : path_(std::move(prefix)) {}
  /// A test whose double outcome is `exact` and whose quantity lies `distance` from its
  /// threshold; within `tolerance` the float computation may go either way.
  bool test(bool exact, double distance, double tolerance) {
    if (!(std::abs(distance) <= tolerance)) return exact;
    if (next_ < path_.size()) return path_[next_++];
    path_.push_back(exact);
    ++next_;
    return exact;
  }
  /// floor(x) where x may be off by `tolerance`: either neighbouring integer when x is that close
  /// to one.
  int64_t floor(double x, double tolerance) {
    const double lo = std::floor(x - tolerance), hi = std::floor(x + tolerance);
    if (lo == hi) return static_cast<int64_t>(lo);
    return static_cast<int64_t>(test(std::floor(x) == hi, 0.0, 1.0) ? hi : lo);
  }
  const std::vector<bool>& path() const { return path_; }

 private:
  std::vector<bool> path_;
  size_t next_ = 0;
};

struct Frame {
  const VolumeConfig& config;
  const Intrinsics& K;
  Eigen::Matrix3d R_C_W;
  Eigen::Vector3d t_C_W;
  const DepthPyramid& pyramid;
};

/// cull.comp's decision for block b, step by step; every comparison against a threshold goes
/// through `br`.
BlockClass classify_block(const Frame& f, const std::array<int64_t, 3>& b, Branches& br) {
  constexpr double tol_m = kCullAmbiguityM;
  const double mu_m = f.config.truncation_distance_m, margin_m = kCullMarginM;
  const double width = f.K.width, height = f.K.height;
  std::array<int64_t, 3> lo{}, hi{};
  for (int a = 0; a < 3; ++a) {
    lo[a] = b[a] * kBlockEdgeVoxels;
    hi[a] = std::min(lo[a] + kBlockEdgeVoxels - 1, f.config.dims[a] - 1);
  }
  // 1. The eight corner voxel centres: camera depth range and, for those in front, the bounding
  // box of their projections with its float error (fx·δ/z·(1 + |x|/z), plus float rounding of u).
  constexpr double inf = std::numeric_limits<double>::infinity();
  double z_min = inf, z_max = -inf;
  Eigen::Vector2d uv_min(inf, inf), uv_max(-inf, -inf);
  double tol_u = 0, tol_v = 0;
  bool any_front = false;
  for (uint32_t c = 0; c < 8; ++c) {
    const Eigen::Vector3d p_W =
        f.config.voxel_center_m((c & 1u) ? hi[0] : lo[0], (c & 2u) ? hi[1] : lo[1], (c & 4u) ? hi[2] : lo[2]);
    const Eigen::Vector3d p_C = f.R_C_W * p_W + f.t_C_W;
    z_min = std::min(z_min, p_C.z());
    z_max = std::max(z_max, p_C.z());
    const bool front = br.test(p_C.z() > 0.0, p_C.z(), tol_m);
    any_front = any_front || front;
    if (front) {
      const Eigen::Vector2d uv = project(f.K, p_C);
      uv_min = uv_min.cwiseMin(uv);
      uv_max = uv_max.cwiseMax(uv);
      // Only used once z_min > margin ≫ tol_m, where z below is ≥ margin.
      const double z = std::max(p_C.z(), margin_m);
      tol_u = std::max(tol_u, f.K.fx * tol_m / z * (1.0 + std::abs(p_C.x()) / z) + 1e-6 * (1.0 + std::abs(uv.x())));
      tol_v = std::max(tol_v, f.K.fy * tol_m / z * (1.0 + std::abs(p_C.y()) / z) + 1e-6 * (1.0 + std::abs(uv.y())));
    }
  }
  // 2. Wholly behind the camera, straddling its plane, or outside the image.
  if (!any_front) return BlockClass::kSkip;
  if (!br.test(z_min > margin_m, z_min - margin_m, tol_m)) return BlockClass::kGeneral;
  if (br.test(uv_max.x() < -1.0, uv_max.x() + 1.0, tol_u) || br.test(uv_max.y() < -1.0, uv_max.y() + 1.0, tol_v) ||
      br.test(uv_min.x() > width, uv_min.x() - width, tol_u) ||
      br.test(uv_min.y() > height, uv_min.y() - height, tol_v)) {
    return BlockClass::kSkip;
  }
  // 3. The pixels a voxel can read (nearest pixel of any point of the box, widened by one) and
  // the finest pyramid level whose kCullTileSpan tiles cover them: at most (kCullTileSpan + 1)².
  const auto clamp_px = [](int64_t p, double size) {
    return std::clamp<int64_t>(p, 0, static_cast<int64_t>(size) - 1);
  };
  const int64_t px_lo_x = clamp_px(br.floor(uv_min.x() + 0.5, tol_u) - 1, width);
  const int64_t px_lo_y = clamp_px(br.floor(uv_min.y() + 0.5, tol_v) - 1, height);
  const int64_t px_hi_x = clamp_px(br.floor(uv_max.x() + 0.5, tol_u) + 1, width);
  const int64_t px_hi_y = clamp_px(br.floor(uv_max.y() + 0.5, tol_v) + 1, height);
  const auto extent = static_cast<uint64_t>(std::max(px_hi_x - px_lo_x, px_hi_y - px_lo_y)) + 1;
  const uint32_t w_px = f.pyramid.width_px, h_px = f.pyramid.height_px;
  uint32_t level = 0;
  uint64_t offset = 0;
  auto tiles = pyramid_level_tiles(w_px, h_px, 0);
  while (level + 1 < f.pyramid.levels && (uint64_t{kDepthTileBasePx} << level) * kCullTileSpan < extent) {
    offset += uint64_t{tiles[0]} * tiles[1];
    ++level;
    tiles = pyramid_level_tiles(w_px, h_px, level);
  }
  const uint32_t shift = kDepthTileBaseShift + level;
  double d_max = 0.0, d_min = 3.0e38;
  for (auto ty = static_cast<uint64_t>(px_lo_y) >> shift; ty <= static_cast<uint64_t>(px_hi_y) >> shift; ++ty) {
    for (auto tx = static_cast<uint64_t>(px_lo_x) >> shift; tx <= static_cast<uint64_t>(px_hi_x) >> shift; ++tx) {
      const float* t = f.pyramid.tiles.data() + 2 * (offset + ty * tiles[0] + tx);
      d_max = std::max(d_max, double(t[0]));
      d_min = std::min(d_min, double(t[1]));
    }
  }
  // 4. sdf = (d − z)·‖p‖/z with ‖p‖/z ≥ 1, so z − d > μ ⇒ sdf < −μ and d − z ≥ μ ⇒ sdf ≥ μ.
  const double band_m = mu_m + margin_m;
  BlockClass cls = BlockClass::kGeneral;
  if (!(d_max > 0.0)) {
    cls = BlockClass::kSkip;  // no valid depth where the block projects
  } else if (br.test(z_min - d_max > band_m, z_min - d_max - band_m, tol_m)) {
    cls = BlockClass::kSkip;  // every voxel more than μ behind the surface
  } else {
    const bool inside = br.test(uv_min.x() >= 0.5, uv_min.x() - 0.5, tol_u) &&
                        br.test(uv_min.y() >= 0.5, uv_min.y() - 0.5, tol_v) &&
                        br.test(uv_max.x() <= width - 1.5, uv_max.x() - (width - 1.5), tol_u) &&
                        br.test(uv_max.y() <= height - 1.5, uv_max.y() - (height - 1.5), tol_v);
    if (inside && d_min > 0.0 && br.test(d_min - z_max >= band_m, d_min - z_max - band_m, tol_m)) {
      cls = BlockClass::kFree;
    }
  }
  // 5. The hidden decay: a block that may hold a voxel behind a masked pixel (camera z beyond the
  // nearest robot depth in its footprint, the hidden-from pyramid's min channel) is visited.
  if (cls == BlockClass::kSkip && !f.pyramid.hidden_tiles.empty()) {
    double r_min = 3.0e38;
    for (auto ty = static_cast<uint64_t>(px_lo_y) >> shift; ty <= static_cast<uint64_t>(px_hi_y) >> shift; ++ty) {
      for (auto tx = static_cast<uint64_t>(px_lo_x) >> shift; tx <= static_cast<uint64_t>(px_hi_x) >> shift; ++tx) {
        r_min = std::min(r_min, double(f.pyramid.hidden_tiles[2 * (offset + ty * tiles[0] + tx) + 1]));
      }
    }
    if (br.test(z_max + margin_m > r_min, z_max + margin_m - r_min, tol_m)) cls = BlockClass::kGeneral;
  }
  return cls;
}

/// Follows every combination of near-threshold outcomes (few: most blocks have none).
BlockVerdict verdict(const Frame& f, const std::array<int64_t, 3>& b) {
  constexpr size_t kMaxBranches = 256;  // beyond this, call every class possible
  BlockVerdict out;
  std::vector<std::vector<bool>> todo{{}};
  for (size_t run = 0; !todo.empty(); ++run) {
    if (run == kMaxBranches) {
      out.possible = 7u;
      break;
    }
    std::vector<bool> prefix = std::move(todo.back());
    todo.pop_back();
    const size_t fixed = prefix.size();
    Branches br(std::move(prefix));
    const BlockClass c = classify_block(f, b, br);
    if (run == 0) out.block_class = c;  // the first run follows every double outcome
    out.possible |= 1u << static_cast<uint32_t>(c);
    const auto& path = br.path();
    for (size_t i = fixed; i < path.size(); ++i) {
      std::vector<bool> alternative(path.begin(), path.begin() + static_cast<std::ptrdiff_t>(i));
      alternative.push_back(!path[i]);
      todo.push_back(std::move(alternative));
    }
  }
  return out;
}

}  // namespace

CpuBlockCuller::CpuBlockCuller(const VolumeConfig& config) : config_(config) { validate(config_); }

int64_t CpuBlockCuller::block_count() const {
  return blocks_along(config_.dims[0]) * blocks_along(config_.dims[1]) * blocks_along(config_.dims[2]);
}

std::vector<BlockVerdict> CpuBlockCuller::classify(const DepthImage& depth, const Intrinsics& K,
                                                   const Eigen::Matrix4d& T_W_C,
                                                   const IntegrationParams& params) const {
  validate_frame(depth, K, T_W_C, params);
  const DepthPyramid pyramid = DepthPyramid::build(depth, params);
  const Eigen::Matrix4d T_C_W = T_W_C.inverse();
  const Frame f{config_, K, T_C_W.topLeftCorner<3, 3>(), T_C_W.topRightCorner<3, 1>(), pyramid};
  const int64_t nby = blocks_along(config_.dims[1]), nbz = blocks_along(config_.dims[2]);
  std::vector<BlockVerdict> out(static_cast<size_t>(block_count()));
  for (size_t n = 0; n < out.size(); ++n) {
    const auto block = static_cast<int64_t>(n);
    out[n] = verdict(f, {block / (nby * nbz), (block / nbz) % nby, block % nbz});
  }
  return out;
}

}  // namespace forcefield
