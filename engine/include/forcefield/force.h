#pragma once
// The force computation of Bien et al. 2024 on the CPU, in double precision: the neighbourhood
// gather with step s and the wavefront fill (§III-A.3), the Gaussian derivative kernels and the
// force vector (§III-B, eq. 6–15), and the wrench of several control points (§III-C, eq. 16–18).
// This header holds the parameters, results and building blocks, and the optimised evaluator
// (compute_forces_cpu, compute_forces_from_slabs: ForceQuery's host path). The literal reference
// that every path is tested against is CpuForceQuery (forcefield/cpu_force_query.h); the GPU
// pass is ForceQuery (shaders/force.comp), whose layouts live in shaders/shared_types.h, not
// here. docs/forces.md states each reading of the paper and the defaults.
//
// Thread safety: the functions are pure apart from the ForceWorkspace they are given: they may run
// on several threads at once over the same VolumeData or slabs, each thread with its own
// workspace (one thread at a time per ForceWorkspace). The slabs may even be written meanwhile
// (a volume integrating): every voxel is read with one atomic load of its word
// (read_voxels_from_slabs, force_query.h). Tested in tests/engine/test_threading.cpp.
//
// Frames: W = world (the TSDF's frame), R = the reference frame of the wrench (robot root or end
// effector), given as T_W_R. Units: metres for positions and distances, the TSDF gradient ∇C is
// metres per metre (≈ 1 for an exact signed distance), forces are Ψ(1/d) in 1/m (the paper's
// "inverse distance" force; scale it into newtons downstream).

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "forcefield/volume_config.h"

namespace forcefield {

/// Largest neighbourhood size n (odd): 15³ = 3375 cells fit one workgroup's shared memory on the GPU
/// (13.5 KiB of values), and n = 15 is the largest size the benchmarks use.
inline constexpr int kMaxNeighbourhoodSize = 15;
inline constexpr int kMaxNeighbourhoodCells = kMaxNeighbourhoodSize * kMaxNeighbourhoodSize * kMaxNeighbourhoodSize;
/// Most control points one call accepts (the size of the GPU's fixed result buffer).
inline constexpr std::size_t kMaxControlPoints = 1024;
/// ‖∇C‖ below this (m/m, dimensionless) is a flat neighbourhood: no direction, zero force.
/// An exact signed distance has ‖∇C‖ = 1; float rounding on the GPU stays below 1e-6.
inline constexpr double kMinGradientNorm = 1e-4;
/// FillRule::kPlaneFit treats its 4×4 normal matrix as singular (no direction) when a Cholesky
/// pivot falls below this fraction of its diagonal entry; large enough to hold in float on a GPU.
inline constexpr double kPlaneFitRelativePivot = 1e-5;
/// With ForceParams::truncated_as_unobserved, a cell with |tsdf| ≥ μ·(1 − this) counts as
/// truncated (float storage of μ is within 1e-7 relative of μ).
inline constexpr double kTruncatedRelativeTolerance = 1e-5;

/// Ψ of eq. 6, applied to the magnitude 1/d; the direction is kept.
enum class ForceClamp : uint32_t {
  kHard = 0,  // Ψ = min(1/d, F_max)
  kTanh = 1,  // Ψ = F_max · tanh((1/d) / F_max): ≈ 1/d far away, → F_max smoothly (default)
};

/// How d (eq. 6) is read at the control point.
enum class DistanceSampling : uint32_t {
  kTrilinear = 0,  // trilinear over the 8 voxels around p; nearest when one is unusable (default)
  kNearest = 1,    // the value of the voxel holding p (the paper's "current voxel")
};

/// How a neighbourhood with unobserved cells (but at least ceil(v·n³) observed) is completed
/// (§III-A.3). A complete neighbourhood is never touched: every rule then gives eq. 7–8 exactly.
enum class FillRule : uint32_t {
  // The paper's wavefront fill, then eq. 8: an unobserved cell takes (distance to the nearest
  // observed cell) + (that cell's value), ties → lowest linear index. An upper bound of the
  // distance, exact only where the source lies straight "downhill".
  kNearestSource = 0,
  // Wavefront first arrival: the observed cell minimising value + distance (the tightest upper
  // bound the triangle inequality allows), ties → lowest linear index; then eq. 8.
  kMinArrival = 1,
  // Gaussian-weighted least-squares plane C ≈ c₀ + ∇C·x through the observed cells (weights
  // k⊗k⊗k); unobserved cells take the plane's value. With no cell missing this *is* eq. 7–8
  // (K_x, K_y, K_z are the weighted least-squares slopes); robust to any occluded side (default).
  kPlaneFit = 2,
};

/// The force at or inside a surface (d ≤ 0), eq. 6.
enum class InsideForce : uint32_t {
  kPushOut = 0,    // F = Ψ(1/max(d, 0))·ĝ = F_max·ĝ: out of the obstacle at full strength (default)
  kAsPrinted = 1,  // eq. 6 as printed, F = Ψ(ĝ/d): for d < 0 the vector ĝ/d points along −ĝ, so
                   // F = −Ψ(1/|d|)·ĝ, deeper into the obstacle and weaker the deeper; d = 0 → F_max·ĝ
};

/// Which points eq. 16's 1/n_cp averages over.
enum class WrenchMean : uint32_t {
  kContributing = 0,  // the points whose status has kOk (default): missing points do not dilute
  kAllPoints = 1,     // every control point given, as eq. 16 is printed (a point with no force adds 0)
};

/// Parameters of the force computation; validate() names the offending field.
struct ForceParams {
  int32_t n = 3;                       // neighbourhood and kernel size (odd, 3 … kMaxNeighbourhoodSize)
  int32_t step = 2;                    // s: read every s-th voxel (≥ 1); the paper uses 2
  double sigma_samples = 0.5;          // σ of eq. 9–10 in samples (> 0); default_sigma_samples(3)
  double min_observed_fraction = 0.5;  // v: observed cells / n³ needed to compute (0, 1]
  double f_max = 100.0;                // F_max of Ψ in 1/m (> 0): 1/d saturates near d = 1 cm
  ForceClamp clamp = ForceClamp::kTanh;
  DistanceSampling distance = DistanceSampling::kTrilinear;
  FillRule fill = FillRule::kPlaneFit;
  bool truncated_as_unobserved = false;                // cells at ±μ are treated as unobserved (and filled)
  InsideForce inside = InsideForce::kPushOut;          // eq. 6 for d ≤ 0
  WrenchMean wrench_mean = WrenchMean::kContributing;  // eq. 16's n_cp (ForceQuery::query, CpuForceQuery::wrench)
};

/// Every documented deviation from the paper's literal reading switched to the literal one
/// (docs/paper_literal.md): `d` of the current voxel (kNearest), hard Ψ (kHard), truncated cells
/// unobserved with the nearest-source wavefront fill, eq. 6's sign for d ≤ 0 (kAsPrinted), eq. 16
/// over all control points. n, s, σ, v and F_max keep their values (the paper's n = 3, s = 2).
ForceParams paper_literal(ForceParams params = {});

/// σ that puts the kernel's support [−n/2, n/2] (n unit-wide samples) at ±3σ: σ = n / 6.
constexpr double default_sigma_samples(int n) { return static_cast<double>(n) / 6.0; }

/// Throws Error{kInvalidArgument} naming the field: n even, < 3 or > kMaxNeighbourhoodSize;
/// step < 1; σ, v, F_max not finite or out of range; an enum value outside its enum.
void validate(const ForceParams& params);

/// Observed cells needed for the force: ceil(v · n³) (the integer the GPU compares against).
uint32_t min_observed_cells(const ForceParams& params);

/// Status bits of ForceResult::status.
namespace force_status {
inline constexpr uint32_t kOk = 1u << 0;                      // a force was produced (counts in eq. 16)
inline constexpr uint32_t kOutsideVolume = 1u << 1;           // p is outside the volume: zero force
inline constexpr uint32_t kInsufficientlyObserved = 1u << 2;  // observed < ceil(v·n³): zero force
inline constexpr uint32_t kInsideObject = 1u << 3;            // d ≤ 0: force F_max along ĝ (with kOk)
inline constexpr uint32_t kZeroGradient = 1u << 4;            // ‖∇C‖ < kMinGradientNorm (or a
                                                              // degenerate plane fit): zero force
inline constexpr uint32_t kDistanceFallback = 1u << 5;        // trilinear asked, nearest used
/// The set bits as names joined by '|', e.g. "ok|inside_object" ("none" for 0).
std::string names(uint32_t status);
}  // namespace force_status

/// Parsers for the enum options (command line, config files); throw Error{kInvalidArgument}.
ForceClamp parse_force_clamp(std::string_view name);              // "hard" | "tanh"
DistanceSampling parse_distance_sampling(std::string_view name);  // "trilinear" | "nearest"
FillRule parse_fill_rule(std::string_view name);                  // "nearest" | "arrival" | "plane"
InsideForce parse_inside_force(std::string_view name);            // "push-out" | "as-printed"
WrenchMean parse_wrench_mean(std::string_view name);              // "contributing" | "all"

/// Result for one control point.
struct ForceResult {
  Eigen::Vector3d force_W = Eigen::Vector3d::Zero();     // F of eq. 6, world axes, 1/m
  double distance_m = 0.0;                               // d at p (after the fill), metres
  Eigen::Vector3d gradient_W = Eigen::Vector3d::Zero();  // ∇C of eq. 7 at the centre of the
                                                         // voxel holding p, world axes, m/m
  double observed_fraction = 0.0;                        // observed cells / n³, before the fill
  uint32_t status = 0;                                   // force_status bits
  uint32_t filled = 0;                                   // 1 when missing cells were completed
  uint32_t observed_count = 0;                           // observed cells before the fill
};

/// eq. 11: smoothing kernel k_j = G(j) / Σ_i G(i), j = −(n−1)/2 … (n−1)/2; sums to 1.
std::vector<double> smoothing_kernel_1d(int n, double sigma_samples);

/// eq. 12: derivative kernel as correlation weights, dk_j = j·G(j) / Σ_i i²·G(i): the convolution
/// of eq. 8 with dG/dt, flipped, normalised so that Σ_j dk_j · f(j) is the slope of f (a unit ramp
/// gives exactly +1, a constant 0, the even part of f drops out).
std::vector<double> derivative_kernel_1d(int n, double sigma_samples);

/// eq. 13–15: K_x = dk ⊗ k ⊗ k (derivative along x, smoothing along y and z), K_y, K_z alike.
/// Each is n³ values in C order with the z offset fastest: K[(a·n + b)·n + c] weighs the cell at
/// offsets (a − h, b − h, c − h)·s voxels along (x, y, z), h = (n − 1)/2 — the volume's order.
struct GradientKernels {
  int n = 0;
  std::vector<double> x, y, z;
};
GradientKernels gradient_kernels_3d(int n, double sigma_samples);

/// Ψ (eq. 6) of the magnitude 1/d for a distance d in metres: finite for every d; d ≤ 0 gives
/// F_max. Throws Error{kInvalidArgument} for F_max ≤ 0 / non-finite or an unknown shape.
double clamp_force(double d_m, ForceClamp shape, double f_max);

/// §III-A.3 wavefront fill of an n³ neighbourhood (C order, z fastest, cells spacing_m apart):
/// every cell with observed[i] == 0 gets (Euclidean distance to its source) + (source value),
/// the source being an observed cell chosen by `rule`. Only originally observed cells are
/// sources. rule is kNearestSource or kMinArrival; needs at least one observed cell (else
/// Error{kInvalidArgument}).
void wavefront_fill(int n, double spacing_m, FillRule rule, std::span<double> values_m,
                    std::span<const uint8_t> observed);

/// Force at one control point p_cp_W (world, metres) by the optimised evaluator. See
/// compute_forces_cpu.
ForceResult compute_force_cpu(const VolumeConfig& config, const VolumeData& data, const Eigen::Vector3d& p_cp_W,
                              const ForceParams& params);

/// The optimised evaluator: forces at up to kMaxControlPoints control points, reading a VolumeData
/// (the same code as compute_forces_from_slabs, bit for bit; agrees with CpuForceQuery, the literal
/// reference, to double rounding). `data` must cover the whole volume (origin 0,
/// dims = config.dims, tsdf and weight of voxel_count() entries). Throws Error{kInvalidArgument}
/// for bad params, config or data, a non-finite control point (naming its index) or too many
/// points; a point outside the volume is a status, not an error.
std::vector<ForceResult> compute_forces_cpu(const VolumeConfig& config, const VolumeData& data,
                                            std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params);

/// Reusable state of the force computation: the 1-D kernels of the last (n, σ) and the scratch
/// of one neighbourhood. Holding one across calls makes the computation allocation-free in steady
/// state (ForceQuery's host path keeps one). Thread safety: one thread at a time per workspace;
/// give each thread its own.
class ForceWorkspace {
 public:
  ForceWorkspace();
  ~ForceWorkspace();
  ForceWorkspace(ForceWorkspace&&) noexcept;
  ForceWorkspace& operator=(ForceWorkspace&&) noexcept;
  ForceWorkspace(const ForceWorkspace&) = delete;
  ForceWorkspace& operator=(const ForceWorkspace&) = delete;

  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

/// The same computation reading the volume in place: `slabs[s]` points at the first voxel of
/// slab s in TsdfVolume's layout (x-planes of ny·nz voxels, k fastest; slab s holds planes
/// [s·planes_per_slab, (s + 1)·planes_per_slab)), each voxel stored as `config.storage` says:
/// kFloat32 = interleaved (tsdf_m, weight) floats, kCompact16 = one uint32 decoded by
/// codec::decode_voxel16. This is the host path of ForceQuery on devices whose volume memory the
/// host can read. It gives exactly what compute_forces_cpu gives on the decoded voxels
/// (read_all()): both run the same double-precision evaluator. Writes out[i] for every point
/// (out.size() must equal p_cp_W.size()); validates like compute_forces_cpu.
void compute_forces_from_slabs(const VolumeConfig& config, std::span<const void* const> slabs, int64_t planes_per_slab,
                               std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params,
                               std::span<ForceResult> out, ForceWorkspace& workspace);
/// A voxel as stored: (tsdf_m, weight) of a float32 voxel, or a compact16 word decoded by
/// codec::decode_voxel16. Weight 0 = unobserved.
struct VoxelSample {
  float tsdf_m = 0.0f;
  float weight = 0.0f;
};

/// The voxels ijk[v] = {i, j, k} of slabs in compute_forces_from_slabs's layout, into out[v],
/// each read as the host force path reads it: ONE relaxed atomic load of the voxel's whole word
/// (8 bytes float32, 4 compact16), so a voxel being written meanwhile is seen whole, before or
/// after. For monitoring a live volume and for the threading tests. Throws Error{kInvalidArgument}
/// like compute_forces_from_slabs for the slabs, and naming the entry for an index outside the
/// volume or out.size() != ijk.size(). Allocates nothing (on success).
void read_voxels_from_slabs(const VolumeConfig& config, std::span<const void* const> slabs, int64_t planes_per_slab,
                            std::span<const std::array<int64_t, 3>> ijk, std::span<VoxelSample> out);

/// Convenience overload with its own workspace and result vector (allocates).
std::vector<ForceResult> compute_forces_from_slabs(const VolumeConfig& config, std::span<const void* const> slabs,
                                                   int64_t planes_per_slab, std::span<const Eigen::Vector3d> p_cp_W,
                                                   const ForceParams& params);

/// External wrench [F_ext, T_ext] of eq. 16–18, in the axes of R, torque about R's origin.
struct Wrench {
  Eigen::Vector3d force_R = Eigen::Vector3d::Zero();   // units of ForceResult::force_W
  Eigen::Vector3d torque_R = Eigen::Vector3d::Zero();  // force units · m
  uint32_t n_cp = 0;                                   // control points that contributed (kOk)
  double scale = 1.0;                                  // clamping factor applied (1 = none)
};

/// eq. 16–18: ^R F_i = R_R_W · ^W F_i, ^R T_i = ^R p_i × ^R F_i, both averaged over the n_cp points
/// whose status has kOk (mean = kAllPoints: summed over those and divided by every point given;
/// Wrench::n_cp still counts the contributing ones). The wrench is then scaled by one factor α ≤ 1 so that ‖F‖ ≤ f_max
/// and ‖T‖ ≤ f_max · r_max (r_max = the longest lever arm ‖^R p_i‖ among them), keeping its line of action. f_max is in
/// force units (1/m here). Throws Error{kInvalidArgument} for f_max ≤ 0 / non-finite, mismatched sizes or a non-finite
/// contributing point; Error{kInvalidPose} for T_W_R.
Wrench combine_wrench(std::span<const ForceResult> results, std::span<const Eigen::Vector3d> p_cp_W,
                      const Eigen::Matrix4d& T_W_R, double f_max, WrenchMean mean = WrenchMean::kContributing);

}  // namespace forcefield
