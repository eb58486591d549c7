#pragma once
// Double-precision CPU twin of BlockCuller (shaders/cull.comp), no Vulkan: the class of every
// 8³ block of a volume for one frame — skip, free space or general (block_class.h) — from the
// block's eight corner voxel centres and the frame's depth pyramid (depth_pyramid.h), by the
// same tests in the same order as the shader. Tests compare the GPU's classes with it block by
// block.
// Thread safety: classify() is const and keeps no state: several threads may call it at once on
// one object. Tested in tests/engine/test_threading.cpp (ThreadingCpu.*).

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "forcefield/block_class.h"
#include "forcefield/camera.h"
#include "forcefield/volume_config.h"

namespace forcefield {

/// How far (metres) a camera-frame coordinate the shader computes in float may lie from the
/// double value here: float rounding of metre-scale transforms is ~3e-7 m, this is 30× that.
/// A test whose double quantity lies within this of its threshold (or within the pixel error it
/// implies, fx·δ/z·(1 + |x|/z), for pixel coordinates) may go either way on the GPU.
inline constexpr double kCullAmbiguityM = 1e-5;  // 10 µm

/// One block's class in double precision, and every class the block could get when each tested
/// quantity is moved within its ambiguity tolerance (every combination of near-threshold tests
/// is followed). Where `possible` holds one class, float rounding cannot change the class.
struct BlockVerdict {
  BlockClass block_class = BlockClass::kGeneral;
  uint32_t possible = 0;  // bit c set: class c is reachable
  bool ambiguous() const { return (possible & (possible - 1)) != 0; }
  bool allows(BlockClass c) const { return (possible >> static_cast<uint32_t>(c) & 1u) != 0; }
};

class CpuBlockCuller {
 public:
  explicit CpuBlockCuller(const VolumeConfig& config);  // validates

  /// The verdict of every block for one frame: depth in metres, K in pixels, T_W_C camera →
  /// world (metres), params the depth range (metres). Block (bx, by, bz) is at index
  /// (bx·nby + by)·nbz + bz, as in cull.comp. Validates the frame (validation.h) first.
  std::vector<BlockVerdict> classify(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                                     const IntegrationParams& params = {}) const;

  int64_t block_count() const;

 private:
  VolumeConfig config_;
};

}  // namespace forcefield
