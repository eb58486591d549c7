#pragma once
// Verification of bench_fusion (before timing, once per case and engine): ours against the CPU
// reference voxel by voxel, the CPU reference against the analytic scene, the peers' surface
// points against the analytic scene and their voxels against the CPU reference.
//
// V = min(N, 3) verification frames (frames 0 … V−1) on a fresh volume.
//  * CPU reference vs the analytic scene: over up to 1e6 sampled observed voxels, the sign of the
//    stored distance must match the exact signed distance where 1 voxel ≤ |d| ≤ μ/2 (≥ 90 %; the
//    rest are the projective TSDF's known errors behind occluding edges). The error of voxels
//    within half a voxel of the surface is reported, not judged: the projective distance of the
//    far table, seen at a grazing angle, is off by the depth change across a pixel plus noise.
//  * ours vs the CPU reference on the same V frames, every voxel of the volume at every size (the
//    CPU volume exists anyway for its own check): a voxel agrees when both are unobserved, or both
//    are observed with |Δtsdf| ≤ 1e-4 m and |Δweight| ≤ 1e-4·max(1, w). ≥ 99.8 % of all voxels
//    must agree (the rest: float vs double at pixel boundaries and at sdf = −μ).
//  * peers: the surface points they extract (kinfu fetchPointsNormals, Open3D ExtractPointCloud)
//    must lie on the analytic surface: ≥ 100 points, median |d| ≤ ¼ voxel beyond the median |d| of
//    the CPU reference's own zero crossings from the same frames (zero_crossings(); ≈ 0.3 mm on the
//    orbit, half a voxel on the wide view, whose table lies on voxel faces) (half a voxel between
//    where a peer samples a voxel and where it reports it fails it; the per-axis offsets in the
//    JSON say which axis; a self-consistently shifted grid passes it, the voxel check does not).
//  * Open3D's voxels, read onto our grid (Uniform: all; Scalable: its allocated blocks, when its
//    world-anchored grid coincides with ours), vs the CPU reference's on the same V frames (the
//    average case): a voxel agrees when both leave it unobserved, or both observe it with the same
//    weight and |Δtsdf| ≤ 0.2 mm. Pass: ≥ 98 % of the band (reference |tsdf| < μ) agrees, ≥ 99 %
//    of the voxels both observed equally often, ≥ 99 % coverage of the reference's |tsdf| ≤ μ/2
//    voxels, and for Uniform ≥ 99 % of every voxel either observed. Negative controls run while
//    writing this (not part of the suite): Uniform's origin moved by s/2 along x passes the surface
//    check (a self-consistent grid) but fails the band (9.8 % agree at 128³, 13.4 % at 512³); Scalable read one voxel
//    off fails it (8 %); extrinsic = T_W_C instead of T_C_W fails both checks for both. Kinfu exposes no voxels:
//    surface points only.
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "common.h"
#include "forcefield/volume_config.h"
#include "scene/scene.h"

namespace bench_fusion {

constexpr double kAgreeToleranceM = 1e-4;  // GPU float vs CPU double, per voxel
constexpr double kAgreeWeightRelTolerance = 1e-4;
constexpr double kMinAgreeFraction = 0.998;
constexpr double kMinSignAgreement = 0.90;  // CPU reference vs the analytic scene
constexpr int64_t kAnalyticSamples = 1000000;
constexpr int64_t kMinSurfacePoints = 100;
// Peer voxels vs the CPU reference (Open3D, whose grid coincides with ours): float vs double,
// Open3D's ray-length factor of the pixel instead of the voxel's ray (≤ 0.1 mm at |sdf| ≤ μ) and
// its incremental float walk along z. A half-voxel grid offset moves |Δ| by up to s/2 (≥ 1.2 mm at
// 512³) in the band and fails it.
constexpr double kPeerAgreeToleranceM = 2e-4;
constexpr double kPeerMinAgreeObserved = 0.99;  // of the voxels either engine observed
constexpr double kPeerMinAgreeBand = 0.98;      // of the voxels with |tsdf| < μ (not clamped)
constexpr double kPeerMinCoverage = 0.99;       // of the reference's voxels with |tsdf| ≤ μ/2

struct Agreement {
  int64_t voxels = 0, agree = 0, observed_either = 0, agree_observed = 0;
  double max_abs_diff_m = 0;
};

// Every voxel of `test` against `ref` (same config): both unobserved, or both observed with
// |Δtsdf| ≤ kAgreeToleranceM and |Δweight| ≤ weight_rel_tolerance·max(1, w).
Agreement compare_volumes(const ff::VolumeData& test, const ff::VolumeData& ref,
                          double weight_rel_tolerance = kAgreeWeightRelTolerance);

// Voxels whose value differs between two readbacks (the touched count).
int64_t count_changed(const std::vector<float>& before, const std::vector<float>& after);

// Observed voxels against the exact signed distance of the scene (on a sample).
json analytic_check(const ff::VolumeData& data, const ff::VolumeConfig& c, const ff::Scene& scene, bool& passed);

// The zero crossings of a volume along its grid edges (world frame, metres): for two neighbouring
// observed voxels with unclamped tsdf of opposite signs, the point between their centres where the
// linear interpolation of their tsdf is 0 — what the peers' extractors (Open3D's
// ExtractPointCloud, kinfu's fetchPointsNormals) report, here from our CPU reference's volume.
std::vector<Eigen::Vector3d> zero_crossings(const ff::VolumeData& data, const ff::VolumeConfig& c);

// The median |d| of points against the scene's exact distance (+inf when there are none).
double median_abs_distance_m(const std::vector<Eigen::Vector3d>& points, const ff::Scene& scene);

// A peer's extracted surface points (world frame, metres) against the scene's exact distance.
// Passes with ≥ kMinSurfacePoints points whose median |d| is at most voxel/4 beyond the noise
// floor of these frames: the median |d| of the CPU reference's own zero crossings
// (reference_median_m, from the same frames; ≈ 0 on near views, millimetres on far noisy ones).
json surface_points_check(const std::vector<Eigen::Vector3d>& points, const ff::Scene& scene, double voxel_m,
                          double reference_median_m, bool& passed);

// A peer's voxels on our grid (where its grid coincides with ours): what the voxel check reads.
struct PeerVoxels {
  ff::VolumeData data;          // tsdf_m in metres (the peer's sdf/μ × μ), weight (0 = not observed)
  std::vector<uint8_t> stored;  // 1 where the peer holds the voxel (dense: all; Scalable: allocated blocks)
  int64_t stored_inside = 0;    // voxels the peer holds inside our cube
  int64_t stored_outside = 0;   // voxels it holds outside (Scalable only; not compared)
  // Sparse (Scalable): each frame updates only the blocks near that frame's surface points, so a
  // free-space voxel of a block one frame skips legitimately misses that observation.
  bool sparse = false;
};

// The peer's voxels against the CPU reference's on the same V frames (average scheme). A voxel the
// peer stores agrees when both leave it unobserved, or both observe it with the same weight and
// |Δtsdf| ≤ kPeerAgreeToleranceM. Judged: agreement in the band (reference observed, |tsdf| < μ:
// not clamped, so a grid offset or a wrong pose shows), agreement of the voxels both observed the
// same number of times, coverage (the reference's voxels with |tsdf| ≤ μ/2 the peer observed: a
// sparse peer that skipped blocks fails it) and, for a dense peer, agreement over every voxel
// either observed (a sparse one skips free space by design: reported, not judged).
json peer_voxel_check(const PeerVoxels& p, const ff::VolumeData& ref, const ff::VolumeConfig& c, bool& passed);

}  // namespace bench_fusion
