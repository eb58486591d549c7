#pragma once
// Geometry and merge rule of a dense TSDF volume. Voxel [i, j, k] has its centre at
// min_corner_m + voxel_size_m · (i + ½, j + ½, k + ½) in the world frame; storage and readback
// are C order with k fastest, index = (i·ny + j)·nz + k, matching NumPy shape (nx, ny, nz).
// Thread safety: value types and pure functions; any thread.

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

namespace forcefield {

enum class MergeScheme : uint32_t {
  kAverage = 0,  // eq. 1–4: running weighted mean, observation weight 1
  kMinimum = 1,  // keep the observation with the smallest |f| (Oleynikova et al.)
  kExp = 2,      // eq. 1 with the observation weight of eq. 5 (see docs/merging.md)
};

/// How eq. 5's f is read (docs/merging.md, "Why eq. 5 is read with |f|"; docs/paper_literal.md).
enum class ExpWeightReading : uint32_t {
  kMagnitude = 0,  // w = exp(−n·|f|/μ): symmetric about the surface, in [e⁻ⁿ, 1] (default)
  kAsPrinted = 1,  // w = exp(n·|1 − f/μ|)/exp(n) = exp(−n·f/μ) as printed: up to eⁿ for f < 0
};

/// "magnitude" | "as-printed"; throws Error{kInvalidArgument} otherwise.
ExpWeightReading parse_exp_weight_reading(std::string_view name);
const char* to_string(ExpWeightReading reading) noexcept;

/// How each voxel is stored on the device (see forcefield/voxel_codec.h for the exact encoding).
enum class VoxelStorage : uint32_t {
  kFloat32 = 0,    // (tsdf_m, weight) as two floats: 8 bytes per voxel
  kCompact16 = 1,  // one uint32: int16 tsdf/μ (snorm, low half) | float16 weight (high half): 4 bytes
};

/// "float32" | "compact16"; throws Error{kInvalidArgument} otherwise.
VoxelStorage parse_voxel_storage(std::string_view name);
const char* to_string(VoxelStorage storage) noexcept;

/// "average" | "minimum" | "exp"; throws Error{kUnknownMergeScheme} otherwise.
MergeScheme parse_merge_scheme(std::string_view name);
const char* to_string(MergeScheme scheme) noexcept;

struct VolumeConfig {
  std::array<int64_t, 3> dims{0, 0, 0};                    // voxels along x, y, z (world axes)
  double voxel_size_m = 0;                                 // edge of a cubic voxel
  Eigen::Vector3d min_corner_m = Eigen::Vector3d::Zero();  // world-frame corner of voxel [0,0,0]
  double truncation_distance_m = 0;                        // μ
  MergeScheme merge = MergeScheme::kAverage;
  double exp_n = 3.0;                             // n of eq. 5 (used by kExp), paper's best
  double max_weight = 0.0;                        // cap on the accumulated weight; 0 = no cap
  VoxelStorage storage = VoxelStorage::kFloat32;  // device storage of each voxel
  // The paper-literal readings of the merge (docs/paper_literal.md); the defaults are ours.
  ExpWeightReading exp_weight = ExpWeightReading::kMagnitude;  // eq. 5's f (kExp only)
  // eq. 3 (w₀ = 1) literally: a voxel's first observation is stored with weight 1 whatever its
  // observation weight. Changes only kExp (average and minimum store 1 anyway). Default false:
  // the first observation keeps its own weight w_M1, so a first far-from-surface observation
  // (weight e⁻ⁿ) does not count as much as a surface one.
  bool first_weight_one = false;

  int64_t voxel_count() const { return dims[0] * dims[1] * dims[2]; }
  Eigen::Vector3d voxel_center_m(int64_t i, int64_t j, int64_t k) const {
    return min_corner_m + voxel_size_m * Eigen::Vector3d(double(i) + 0.5, double(j) + 0.5, double(k) + 0.5);
  }
  int64_t linear_index(int64_t i, int64_t j, int64_t k) const { return (i * dims[1] + j) * dims[2] + k; }

  /// The paper's setting: 512³ voxels over a 1.2 m cube, μ = 0.15 m, min corner given.
  static VolumeConfig cube(int64_t resolution, double size_m, double truncation_m, const Eigen::Vector3d& min_corner_m);
};

/// The merge readings taken literally (docs/paper_literal.md): eq. 5 as printed and eq. 3's w₀ = 1;
/// everything else of `config` unchanged. ForceParams has its own preset (force.h).
inline VolumeConfig paper_literal(VolumeConfig config) {
  config.exp_weight = ExpWeightReading::kAsPrinted;
  config.first_weight_one = true;
  return config;
}

/// Throws Error{kInvalidArgument} for dims ≤ 0, voxel size ≤ 0 or non-finite, a non-finite
/// corner, μ ≤ 0, μ < voxel size, exp_n ≤ 0 / non-finite (for kExp), max_weight < 0 / non-finite;
/// Error{kUnknownMergeScheme} for a scheme value outside the enum.
void validate(const VolumeConfig& config);

/// IntegrationParams::forget_came.
enum class ForgetCame : uint32_t { kSeenThrough = 0, kAlways = 1 };
const char* to_string(ForgetCame came) noexcept;
/// "seen-through" / "always"; Error{kInvalidArgument} naming the choices otherwise.
ForgetCame parse_forget_came(std::string_view name);

/// Per-frame integration parameters.
struct IntegrationParams {
  double min_depth_m = 0.0;   // pixels with depth ≤ this are invalid
  double max_depth_m = 10.0;  // pixels with depth > this are invalid (beyond max range)
  // Forgetting, for scenes that change (docs/merging.md, "Forgetting"). Evidence of change is
  //   gone: the frame sees free space all around a voxel (every pixel within δ = forget_threshold_mu·μ
  //     of its pixel valid and ≥ δ beyond it: confidently_free(), depth_pyramid.h) that holds a
  //     surface nearer than δ — the observation is not merged, the weight decays by 1 − forget_rate,
  //     and once it falls below one observation's (kForgetClearWeight) the history is dropped and
  //     the observation becomes the voxel's first;
  //   came: a surface seen in a voxel that has seen only free space — it becomes the first, if
  //     the same camera's previous frame saw free space all around where that surface is now
  //     (forget_came, below).
  // Everything else merges as without forgetting. forget_rate = 0: off, every voxel bit for bit as
  // without forgetting. Both travel in fixed point (ForgetFixedPoint): λ in steps of 1/4096, δ/μ of
  // 1/2048.
  double forget_rate = 0.0;          // λ ∈ [0, 1): the weight fraction one piece of evidence removes
  double forget_threshold_mu = 0.5;  // δ/μ ∈ [0, 2): the evidence radius δ = this·μ
  // When "came" applies (docs/merging.md, "Forgetting"). kSeenThrough (the default): only where the
  // previous frame of the same camera (FrameStamp::camera_id; -1 is a camera too) saw free space
  // all around the surface point the voxel's ray meets now, within δ and at least δ beyond it
  // (confidently_free() on that frame's free-to pyramid) — the surface is new, not a static one
  // that this view reaches and earlier views passed beside. No previous frame of that camera
  // (its first, or one of another image size): no "came". kAlways: every surface seen in a voxel
  // that has seen only free space (the rule before 2026-12-25; it costs a static scan's force
  // directions, docs/dynamic.md).
  ForgetCame forget_came = ForgetCame::kSeenThrough;
  // What a pixel the self-filter masked (depth −d: the robot at d, depth_mask.h) is evidence of.
  // false (the default): free to the range, like a ray that met nothing — the robot's own body
  // does not keep a claim alive that every other ray around it contradicts (a ghost next to the
  // hand, which the hand's pixels would otherwise hide for as long as the ghost holds the hand
  // there; docs/dynamic.md). true: free only up to the robot, so that nothing the robot hides is
  // forgotten. Only forgetting reads it: masked pixels are never integrated.
  bool robot_blocks_forgetting = false;
  // Decay of what the robot hides (docs/merging.md, "What the robot hides"). A voxel behind a pixel
  // the self-filter masked (depth −d, the robot at d; the voxel's camera z > d) is seen by this
  // camera neither as free nor as a surface: no evidence reaches it. With λ_h > 0 such a voxel, if
  // it holds a surface (tsdf below free space), loses the fraction λ_h of its weight each frame,
  // and once the weight falls below one observation's (kForgetClearWeight) it is unobserved again.
  // A claim that only the arm's own body keeps out of view then fades, at a rate of its own; a real
  // obstacle the arm hides from every camera fades too (the cost, measured in docs/dynamic.md).
  // 0 (the default): off, every voxel bit for bit as without it. Fixed point as forget_rate
  // (steps of 1/4096). Independent of forget_rate.
  double robot_hidden_decay_rate = 0.0;  // λ_h ∈ [0, 1) per frame
};
/// Throws Error{kInvalidArgument} for a depth range that is not 0 ≤ min < max, a forget_rate or
/// robot_hidden_decay_rate that is not finite in [0, 1) or a forget_threshold_mu not finite in
/// [0, 2).
void validate(const IntegrationParams& params);

/// The forgetting parameters as the device carries them (shaders/shared_types.h, kForget*).
struct ForgetFixedPoint {
  uint32_t rate_q = 0;         // round(λ·4096) ∈ [0, 4095]; 0 = forgetting off
  uint32_t threshold_q = 0;    // round(δ/μ·2048) ∈ [0, 4095]
  uint32_t hidden_rate_q = 0;  // round(λ_h·4096) ∈ [0, 4095]; 0 = the hidden decay off
  /// 1 − λ = (4096 − rate_q)/4096, exact in float and double.
  double keep() const { return double(4096u - rate_q) / 4096.0; }
  /// 1 − λ_h, the same way.
  double hidden_keep() const { return double(4096u - hidden_rate_q) / 4096.0; }
  /// δ in metres for truncation μ.
  double threshold_m(double truncation_m) const { return truncation_m * (double(threshold_q) / 2048.0); }
};
/// Rounds (a λ > 0 that rounds to 0 is off; values are clamped to the fields' ranges).
ForgetFixedPoint forget_fixed_point(const IntegrationParams& params);

/// Host copy of a box of the volume (or all of it): tsdf in metres, truncated to ±μ and equal to
/// μ where unobserved; weight 0 where unobserved. C order over the box, k fastest.
struct VolumeData {
  std::array<int64_t, 3> origin{0, 0, 0};  // first voxel index of the box
  std::array<int64_t, 3> dims{0, 0, 0};    // box size in voxels
  std::vector<float> tsdf_m;
  std::vector<float> weight;
  int64_t index(int64_t i, int64_t j, int64_t k) const { return (i * dims[1] + j) * dims[2] + k; }

  /// A box of dims voxels at origin with room for every voxel (values zero). Large boxes ask for
  /// huge pages before their memory is first touched (host_memory.h): a 512³ read-back fills 1 GiB.
  static VolumeData box(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims);
};

}  // namespace forcefield
