#pragma once
// The frozen workload of bench_fusion: the scene, the camera, the orbit, the noisy frames and the
// volume geometry every engine fuses into.
//
// A table (plane z = 0, solid below), a cylinder (5 cm diameter, 10 cm tall) standing on it at the
// origin and a box (10 × 6 × 5 cm, turned 30° about z) beside it, seen by a 640×480 pinhole camera
// (f = 615 px, c = (319.5, 239.5)) from an orbit arc around (0, 0, 0.05) m: radius 0.45 m, 0.30 m
// above the centre, frame f at azimuth −165° + 5°·f, looking at the centre. Depth is ray-cast by
// render_depth (valid range 0.1–3.0 m) and given D435 noise (apply_d435_noise, seed 1, frame index
// f). Volumes: N³ voxels over a 1.2 m cube with min corner (−0.6, −0.6, −0.3) m, μ = 0.15 m, no
// weight cap, merge scheme average, minimum or exp (n = 3). Frame f is the same in every run
// whatever --frames says (--frames only says how many of them are used).
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "common.h"
#include "forcefield/camera.h"
#include "forcefield/volume_config.h"
#include "scene/scene.h"

namespace bench_fusion {

// ================================================================================================
// The workload. FROZEN: do not modify any constant here, or results stop being comparable with
// earlier runs and commits. Add a new, differently named workload instead.
// ================================================================================================
namespace workload {
constexpr int kWidth_px = 640;
constexpr int kHeight_px = 480;
constexpr double kFocal_px = 615.0;
constexpr double kCx_px = 319.5;
constexpr double kCy_px = 239.5;
constexpr double kMinDepth_m = 0.1;
constexpr double kMaxDepth_m = 3.0;
constexpr double kVolumeEdge_m = 1.2;
constexpr double kMinCorner_m[3] = {-0.6, -0.6, -0.3};
constexpr double kTruncation_m = 0.15;
constexpr double kExpN = 3.0;
constexpr uint64_t kNoiseSeed = 1;
constexpr double kOrbitCenter_m[3] = {0.0, 0.0, 0.05};
constexpr double kOrbitRadius_m = 0.45;
constexpr double kOrbitHeight_m = 0.30;
constexpr double kOrbitStartAzimuth_deg = -165.0;
constexpr double kOrbitStepAzimuth_deg = 5.0;
constexpr double kCylinderRadius_m = 0.025;
constexpr double kCylinderHeight_m = 0.10;
constexpr double kBoxCenter_m[3] = {0.12, 0.06, 0.025};
constexpr double kBoxSize_m[3] = {0.10, 0.06, 0.05};
constexpr double kBoxYaw_deg = 30.0;
}  // namespace workload

struct Frame {
  ff::DepthImage depth;       // metres, 0 = invalid (as rendered + noise)
  std::vector<float> peer_m;  // same, every invalid value (non-finite, ≤ min, > max) mapped to 0
  Eigen::Matrix4d T_W_C;
};

// A second workload, "wide" (--workload wide; the same scene as benchmarks/bench_python.py's
// WIDE_SCENE): a table with three boxes, two spheres and a 30 cm post, seen from a full orbit
// 1.1 m out and 0.7 m up around (0, 0, 0.1) m, frame f at azimuth 12°·f, the same camera, noise and
// volume as the orbit. About half the volume lies in view every frame, and the 0.15 m truncation
// band along the table puts about 40 % of the 8³ blocks on the per-voxel path (measured with
// Volume.last_block_stats at 256³). FROZEN like the orbit.
namespace workload_wide {
constexpr double kOrbitCenter_m[3] = {0.0, 0.0, 0.1};
constexpr double kOrbitRadius_m = 1.1;
constexpr double kOrbitHeight_m = 0.7;
constexpr double kOrbitStartAzimuth_deg = 0.0;
constexpr double kOrbitStepAzimuth_deg = 12.0;
}  // namespace workload_wide

// A third workload, "cluttered" (--workload cluttered): the surface band fills much of the volume.
// A 5 × 5 grid of objects 0.22 m apart over the table (row r, column c, centre
// (−0.44 + 0.22·c, −0.44 + 0.22·r)): by (r + c) mod 3 a box (0.10 m square, 0.08 + 0.05·((r·5 + c)
// mod 5) m tall, turned 15°·(r + c)), a sphere (radius 0.05 + 0.01·((r + 2c) mod 4) m, resting on
// the table) or a post (radius 0.035 m, 0.15 + 0.05·((2r + c) mod 4) m tall); seen from a full orbit
// 0.9 m out and 0.6 m up around (0, 0, 0.12) m, frame f at azimuth 12°·f + 6°, the same camera,
// noise and volume as the orbit. With μ = 0.15 m the objects' bands overlap over most of the
// table. FROZEN like the orbit.
namespace workload_cluttered {
constexpr int kGrid = 5;
constexpr double kSpacing_m = 0.22;
constexpr double kOrbitCenter_m[3] = {0.0, 0.0, 0.12};
constexpr double kOrbitRadius_m = 0.9;
constexpr double kOrbitHeight_m = 0.6;
constexpr double kOrbitStartAzimuth_deg = 6.0;
constexpr double kOrbitStepAzimuth_deg = 12.0;
}  // namespace workload_cluttered

/// The workloads --workload names.
inline constexpr const char* kWorkloadOrbit = "orbit";
inline constexpr const char* kWorkloadWide = "wide";
inline constexpr const char* kWorkloadCluttered = "cluttered";

struct Workload {
  std::string name;        // kWorkloadOrbit, kWorkloadWide or kWorkloadCluttered
  std::string scene_text;  // for the report
  std::string orbit_text;  // for the report
  ff::Scene scene;
  ff::Intrinsics K;
  ff::IntegrationParams params;
  std::vector<Frame> frames;
};

// Renders frames 0 … frames−1 of the named workload (progress line per frame); Error
// {kInvalidArgument} for another name.
Workload make_workload(int frames, const std::string& name = kWorkloadOrbit);

// The frozen volume: N³ voxels over the 1.2 m cube, μ, exp n, no weight cap, the given scheme.
ff::VolumeConfig make_config(int64_t n, ff::MergeScheme merge);

}  // namespace bench_fusion
