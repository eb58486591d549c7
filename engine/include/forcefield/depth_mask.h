#pragma once
// The self-filter: before a frame is integrated, every depth pixel that falls on or near the
// robot's own body is negated (d → −d), so the arm is never fused as an obstacle: the integrator
// takes a negative depth as invalid, like 0, but forgetting reads it as what it is — the ray met
// the robot at |d|, so it was free up to there (depth_pyramid.h, mask_invalid_depth; without this
// a departed obstacle beside the arm could never be forgotten, docs/dynamic.md). The body is a
// set of capsules given in the camera frame; a pixel (u, v) with a valid depth d (finite, > 0) is
// back-projected to p_C = unproject(K, u, v, d) = ((u − cx)/fx·d, (v − cy)/fy·d, d) (camera.h:
// OpenCV axes, pixel centres at integer coordinates, the exact inverse of project()) and masked
// when, for some capsule, its distance to the capsule's segment is ≤ radius_m + margin_m, i.e.
// when it lies within margin_m of the capsule's surface or inside it. Invalid pixels (0, NaN,
// ±inf, negative) are left as they are and never counted (a negative input therefore reads as
// masked too: the engine's convention for "not to be fused, free up to |d|").
//
// Two implementations of the one test: mask_depth_cpu (double precision, no Vulkan, the
// reference) and DepthMasker (shaders/depth_mask.comp, float). They agree except for pixels whose
// distance to a capsule's segment lies within kDepthMaskGpuToleranceM of radius + margin
// (tests/engine/test_depth_mask.cpp).
//
// Validation (both, before anything is touched): Error{kInvalidIntrinsics} for bad intrinsics
// (validate(K)), Error{kImageSizeMismatch} when the image is not K.width × K.height with
// width·height depths, Error{kInvalidArgument} for more than kMaxMaskCapsules capsules, a
// capsule end that is not finite, a radius that is not finite and > 0, or a margin that is not
// finite and ≥ 0 (the message names the capsule index and field, e.g. "depth mask: capsules[2]:
// radius must be finite and > 0").

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>

#include <Eigen/Core>

#include "forcefield/camera.h"

namespace forcefield {

class Engine;

/// Most capsules one mask call takes (the GPU pass's capsule buffer holds this many).
inline constexpr size_t kMaxMaskCapsules = 64;

/// Largest difference, in metres, between the GPU's (float) and the CPU twin's (double) distance
/// of a pixel's point to a capsule segment that the parity test allows to flip a pixel's decision:
/// pixels whose exact distance lies within this of radius + margin may differ. Float rounding of
/// the back-projection and the segment distance is about 1e-7 relative (a few 1e-7 m at a few
/// metres); measured on lavapipe: pixels placed within 3 µm of the threshold at 1.2 m differ at
/// most 4e-8 m from it. 1e-5 m (10 µm) leaves room for other devices' float arithmetic (fused
/// multiply-add, approximate division) and is far below any margin worth using (millimetres).
inline constexpr double kDepthMaskGpuToleranceM = 1e-5;

/// A capsule in the camera frame C: every point within radius_m of the segment p0_C_m–p1_C_m
/// (metres; p0 == p1 is a ball).
struct MaskCapsule {
  Eigen::Vector3d p0_C_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d p1_C_m = Eigen::Vector3d::Zero();
  double radius_m = 0.0;
};

/// The capsule with ends p0_W, p1_W (world frame, metres) seen from a camera at pose T_W_C
/// (camera → world): its ends mapped by T_C_W = T_W_C⁻¹. Throws Error{kInvalidPose} for a pose
/// that is not rigid (validate_pose); the capsule itself is validated where it is used.
MaskCapsule mask_capsule_from_world(const Eigen::Vector3d& p0_W, const Eigen::Vector3d& p1_W, double radius_m,
                                    const Eigen::Matrix4d& T_W_C);

struct DepthMaskResult {
  DepthImage depth;            // the input with every masked pixel negated (−d)
  uint64_t masked_pixels = 0;  // valid pixels that were negated
};

/// Throws the errors listed at the top of this header; returns normally for valid inputs.
void validate_depth_mask(const DepthImage& depth, const Intrinsics& K, std::span<const MaskCapsule> capsules_C,
                         double margin_m);

/// The reference (double precision, this thread, no Vulkan). Any thread; pure.
DepthMaskResult mask_depth_cpu(const DepthImage& depth, const Intrinsics& K, std::span<const MaskCapsule> capsules_C,
                               double margin_m);

/// Squared distance (m²) of p_C to the segment of `c`, the quantity both implementations compare
/// with (radius_m + margin_m)²: t = clamp((p − p0)·(p1 − p0) / |p1 − p0|², 0, 1) (t = 0 for
/// p0 == p1), distance² = |p − (p0 + t·(p1 − p0))|².
double capsule_segment_distance2(const MaskCapsule& c, const Eigen::Vector3d& p_C);

/// The mask on the device (shaders/depth_mask.comp): uploads the image and the capsules, runs one
/// invocation per pixel, reads the masked image and the count back; blocks until done.
///
/// Thread safety: one thread at a time per DepthMasker (it owns its buffers and command buffer);
/// several DepthMaskers made from one Engine may run on different threads at once (each submit
/// holds the engine's queue lock, engine.h). Destroy it before its Engine.
class DepthMasker {
 public:
  /// Builds the pipeline; buffers are allocated on the first mask() and grow with the image.
  explicit DepthMasker(Engine& engine);
  ~DepthMasker();
  DepthMasker(const DepthMasker&) = delete;
  DepthMasker& operator=(const DepthMasker&) = delete;

  /// The mask of mask_depth_cpu on the device. Validates first (validate_depth_mask, and
  /// Error{kDeviceLimit} for an image larger than one storage-buffer binding or the dispatch
  /// limits allow) and changes nothing on error.
  DepthMaskResult mask(const DepthImage& depth, const Intrinsics& K, std::span<const MaskCapsule> capsules_C,
                       double margin_m);

  /// GPU time of the last mask() dispatch in milliseconds (negative without timestamps).
  double last_gpu_ms() const { return last_gpu_ms_; }

 private:
  struct Impl;
  Engine& engine_;
  std::unique_ptr<Impl> impl_;
  double last_gpu_ms_ = -1.0;
};

}  // namespace forcefield
