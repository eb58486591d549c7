#pragma once
// Scene files: JSON describing solids, the camera, a trajectory and the noise model.
//
//   {
//     "solids": [
//       {"type": "plane",    "point": [0, 0, 0], "normal": [0, 0, 1]},
//       {"type": "box",      "center": [0, 0, 0.1], "size": [0.2, 0.1, 0.2],
//                            "rpy_deg": [0, 0, 30]},                       // rpy_deg optional
//       {"type": "sphere",   "center": [0.3, 0, 0.1], "radius": 0.1},
//       {"type": "cylinder", "base_center": [0, 0.3, 0], "axis": [0, 0, 1],
//                            "radius": 0.025, "height": 0.1},
//       {"type": "capsule",  "p0": [0, 0, 0.1], "p1": [0, 0, 0.4], "radius": 0.06}
//     ],
//     "camera": {"width": 640, "height": 480, "fx": 600, "fy": 600, "cx": 319.5, "cy": 239.5,
//                "min_depth_m": 0.1, "max_depth_m": 3.0},
//     "trajectory": {"type": "orbit", "center": [0, 0, 0], "radius_m": 0.8, "height_m": 0.5,
//                    "start_deg": 0, "end_deg": 360, "frames": 60},
//              or   {"type": "poses", "file": "groundtruth.txt"},
//     "noise": {"model": "d435", "subpixel": 0.08, "baseline_m": 0.05, "seed": 1,
//               "quantisation_m": 0.001, "left_band": true, "shadows": true,
//               "shadow_edge_probability": 0.5, "flying_pixel_probability": 0.5,
//               "flying_min_disparity_px": 1.0}   (the edge artefacts: d435_noise.h)
//              or   {"model": "none"}
//   }
//
// Moving solids (issue 15): any solid may carry "motion": {"keys": [{"t": 0.0, "offset": [0, 0.5,
// 0]}, {"t": 1.0, "offset": [0, 0, 0]}], "from_s": 0.5, "until_s": 3.0} — a translation
// interpolated linearly between keys (seconds on the trajectory's clock: i/30 s for an orbit, the
// poses file's timestamps otherwise; strictly increasing t; held before the first and after the
// last key) and the time interval in which the solid exists (both optional; from_s < until_s).
// `render` renders each frame at its timestamp (scene_at).
//
// Required: solids (an array, may be empty), camera (all eight keys), trajectory (all keys of
// its type). Optional: noise (default {"model": "none"}); of the d435 keys only "model" is
// required, the rest default to D435NoiseParams. Box rotation: optional "rpy_deg" = [roll,
// pitch, yaw] in degrees, R_W_B = Rz(yaw)·Ry(pitch)·Rx(roll) (rotations about the fixed world
// x, then y, then z axes); absent = identity. Capsule: every point within "radius" of the
// segment p0–p1 (p0 == p1 is a sphere). Vectors are arrays of 3 numbers; width, height,
// frames and seed must be JSON integers. Poses files are TUM groundtruth text
// ("timestamp tx ty tz qx qy qz qw" per line, '#' comments and blank lines skipped), relative
// to the scene file's directory unless absolute; each line gives T_W_C via pose_from_tum.
//
// Errors: unknown keys, missing required keys, wrong types and bad values throw
// Error{kInvalidArgument} with a message "scene: <key path>: <problem>", e.g.
// "scene: solids[2].radius: must be finite and > 0" or "scene: camera.fx: must be a number".
// A JSON syntax error is Error{kInvalidArgument} with nlohmann's line and column; load_scene_spec
// puts "scene file <path>: " in front of these messages instead of "scene: ". A missing,
// unreadable or directory scene file is Error{kIo} naming it; a missing or malformed poses file
// Error{kDataset} naming the file and line.

#include <cmath>
#include <filesystem>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "forcefield/camera.h"
#include "scene/d435_noise.h"
#include "scene/scene.h"

namespace forcefield {

enum class NoiseModel { kNone, kD435 };

/// How a solid moves (optional "motion" of a solid, issue 15): piecewise-linear translation
/// between keys {"t": seconds, "offset": [x, y, z] metres} (strictly increasing t; before the first
/// key the first offset, after the last the last), and presence in [from_s, until_s).
struct SolidMotion {
  std::vector<double> key_t_s;                    // empty: no translation
  std::vector<Eigen::Vector3d> key_offset_W;      // one per key
  double from_s = -INFINITY, until_s = INFINITY;  // the solid exists for from_s <= t < until_s
  bool moves() const { return !key_t_s.empty() || std::isfinite(from_s) || std::isfinite(until_s); }
  /// The translation at time t (zero without keys).
  Eigen::Vector3d offset_at(double t_s) const;
};

struct SceneSpec {
  Scene scene;                       // the solids at rest (offset zero), all present
  std::vector<SolidMotion> motions;  // one per solid of `scene`, in its order
  Intrinsics K;
  double min_depth_m = 0.0, max_depth_m = 0.0;
  std::vector<Eigen::Matrix4d> T_W_C;  // one pose per frame
  std::vector<double> timestamps_s;    // per frame: from the poses file, or i/30 for an orbit
  NoiseModel noise = NoiseModel::kNone;
  D435NoiseParams d435;  // used when noise == kD435
};

/// The scene at time t_s (seconds, the trajectory's clock): every solid translated by its motion's
/// offset_at(t_s), those outside [from_s, until_s) left out. The scene itself for a static spec.
Scene scene_at(const SceneSpec& spec, double t_s);
/// Whether any solid moves or appears/disappears.
bool has_motion(const SceneSpec& spec);

/// Parses JSON text; `base_dir` resolves a relative poses file.
SceneSpec parse_scene_spec(std::string_view json_text, const std::filesystem::path& base_dir);

/// Reads and parses a scene file (poses files relative to its directory).
SceneSpec load_scene_spec(const std::filesystem::path& scene_file);

}  // namespace forcefield
