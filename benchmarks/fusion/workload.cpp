#include "workload.h"

#include <cmath>

#include <Eigen/Geometry>

#include "forcefield/error.h"
#include "scene/d435_noise.h"

namespace bench_fusion {
namespace {

ff::Scene make_scene() {
  ff::Plane table;  // z = 0, solid below
  ff::Cylinder cylinder;
  cylinder.base_center_W = Eigen::Vector3d::Zero();
  cylinder.radius_m = workload::kCylinderRadius_m;
  cylinder.height_m = workload::kCylinderHeight_m;
  ff::Box box;
  box.center_W = Eigen::Vector3d(workload::kBoxCenter_m[0], workload::kBoxCenter_m[1], workload::kBoxCenter_m[2]);
  box.size_m = Eigen::Vector3d(workload::kBoxSize_m[0], workload::kBoxSize_m[1], workload::kBoxSize_m[2]);
  box.R_W_B = Eigen::AngleAxisd(workload::kBoxYaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return ff::Scene({ff::Solid(table), ff::Solid(cylinder), ff::Solid(box)});
}

ff::Scene make_wide_scene() {
  auto box = [](Eigen::Vector3d c, Eigen::Vector3d size, double yaw_deg) {
    ff::Box b;
    b.center_W = c;
    b.size_m = size;
    b.R_W_B = Eigen::AngleAxisd(yaw_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    return ff::Solid(b);
  };
  auto sphere = [](Eigen::Vector3d c, double r) {
    ff::Sphere s;
    s.center_W = c;
    s.radius_m = r;
    return ff::Solid(s);
  };
  ff::Cylinder post;
  post.radius_m = 0.04;
  post.height_m = 0.30;
  return ff::Scene({ff::Solid(ff::Plane{}), box({0.22, 0.15, 0.10}, {0.20, 0.15, 0.20}, 20.0),
                    box({-0.25, 0.22, 0.06}, {0.30, 0.12, 0.12}, -35.0),
                    box({0.05, -0.35, 0.04}, {0.16, 0.16, 0.08}, 0.0), sphere({-0.12, -0.22, 0.12}, 0.12),
                    sphere({0.32, -0.18, 0.07}, 0.07), ff::Solid(post)});
}

ff::Scene make_cluttered_scene() {
  namespace wc = workload_cluttered;
  std::vector<ff::Solid> solids{ff::Solid(ff::Plane{})};
  for (int r = 0; r < wc::kGrid; ++r) {
    for (int c = 0; c < wc::kGrid; ++c) {
      const double x = (c - (wc::kGrid - 1) / 2.0) * wc::kSpacing_m, y = (r - (wc::kGrid - 1) / 2.0) * wc::kSpacing_m;
      switch ((r + c) % 3) {
        case 0: {
          ff::Box b;
          const double h = 0.08 + 0.05 * ((r * wc::kGrid + c) % 5);
          b.center_W = Eigen::Vector3d(x, y, h / 2);
          b.size_m = Eigen::Vector3d(0.10, 0.10, h);
          b.R_W_B = Eigen::AngleAxisd(15.0 * (r + c) * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
          solids.emplace_back(b);
          break;
        }
        case 1: {
          ff::Sphere s;
          s.radius_m = 0.05 + 0.01 * ((r + 2 * c) % 4);
          s.center_W = Eigen::Vector3d(x, y, s.radius_m);
          solids.emplace_back(s);
          break;
        }
        default: {
          ff::Cylinder post;
          post.base_center_W = Eigen::Vector3d(x, y, 0.0);
          post.radius_m = 0.035;
          post.height_m = 0.15 + 0.05 * ((2 * r + c) % 4);
          solids.emplace_back(post);
          break;
        }
      }
    }
  }
  return ff::Scene(std::move(solids));
}

}  // namespace

Workload make_workload(int frames, const std::string& name) {
  Workload w;
  w.name = name;
  if (name != kWorkloadOrbit && name != kWorkloadWide && name != kWorkloadCluttered) {
    throw ff::Error(ff::ErrorCode::kInvalidArgument,
                    "unknown workload '" + name + "' (expected orbit, wide or cluttered)");
  }
  const bool wide = name == kWorkloadWide, cluttered = name == kWorkloadCluttered;
  w.scene = wide ? make_wide_scene() : cluttered ? make_cluttered_scene() : make_scene();
  w.scene_text = wide ? "table plane z=0 (solid below); boxes 0.20x0.15x0.20 m at (0.22, 0.15, 0.10) yaw 20 deg, "
                        "0.30x0.12x0.12 m at (-0.25, 0.22, 0.06) yaw -35 deg, 0.16x0.16x0.08 m at (0.05, -0.35, "
                        "0.04); spheres r=0.12 m at (-0.12, -0.22, 0.12), r=0.07 m at (0.32, -0.18, 0.07); post "
                        "r=0.04 m h=0.30 m at the origin"
                      : "table plane z=0 (solid below); cylinder r=0.025 m h=0.10 m at the origin; box "
                        "0.10x0.06x0.05 m at (0.12, 0.06, 0.025) m, yaw 30 deg";
  if (cluttered) {
    w.scene_text =
        "table plane z=0 (solid below); a 5x5 grid of boxes, spheres and posts 0.22 m apart "
        "(benchmarks/fusion/workload.h, workload_cluttered)";
  }
  w.orbit_text = wide        ? "center (0,0,0.1) m, radius 1.1 m, height 0.7 m, azimuth 12*f deg, looking at the center"
                 : cluttered ? "center (0,0,0.12) m, radius 0.9 m, height 0.6 m, azimuth 6 + 12*f deg, looking at "
                               "the center"
                             : "center (0,0,0.05) m, radius 0.45 m, height 0.30 m, azimuth -165 + 5*f deg, looking "
                               "at the center";
  w.K = ff::pinhole(workload::kFocal_px, workload::kFocal_px, workload::kCx_px, workload::kCy_px, workload::kWidth_px,
                    workload::kHeight_px);
  w.params = ff::IntegrationParams{workload::kMinDepth_m, workload::kMaxDepth_m};
  namespace wc = workload_cluttered;
  namespace ww = workload_wide;
  const double* c = wide ? ww::kOrbitCenter_m : cluttered ? wc::kOrbitCenter_m : workload::kOrbitCenter_m;
  const Eigen::Vector3d center(c[0], c[1], c[2]);
  const double start_deg = wide        ? ww::kOrbitStartAzimuth_deg
                           : cluttered ? wc::kOrbitStartAzimuth_deg
                                       : workload::kOrbitStartAzimuth_deg;
  const double step_deg = wide        ? ww::kOrbitStepAzimuth_deg
                          : cluttered ? wc::kOrbitStepAzimuth_deg
                                      : workload::kOrbitStepAzimuth_deg;
  const double radius_m = wide ? ww::kOrbitRadius_m : cluttered ? wc::kOrbitRadius_m : workload::kOrbitRadius_m;
  const double height_m = wide ? ww::kOrbitHeight_m : cluttered ? wc::kOrbitHeight_m : workload::kOrbitHeight_m;
  const double end_deg = start_deg + step_deg * (frames - 1);
  const auto poses = ff::orbit_trajectory(center, radius_m, height_m, start_deg, end_deg, frames);
  ff::D435NoiseParams noise;
  noise.seed = workload::kNoiseSeed;
  for (int f = 0; f < frames; ++f) {
    Frame fr;
    fr.T_W_C = poses[static_cast<size_t>(f)];
    const ff::DepthImage clean = ff::render_depth(w.scene, w.K, fr.T_W_C, workload::kMinDepth_m, workload::kMaxDepth_m);
    fr.depth = ff::apply_d435_noise(clean, w.K.fx, noise, static_cast<uint64_t>(f));
    fr.peer_m.resize(fr.depth.depth_m.size());
    for (size_t p = 0; p < fr.peer_m.size(); ++p) {
      const float d = fr.depth.depth_m[p];
      const bool valid = std::isfinite(d) && d > workload::kMinDepth_m && d <= workload::kMaxDepth_m;
      fr.peer_m[p] = valid ? d : 0.0f;
    }
    w.frames.push_back(std::move(fr));
    progress("workload %s: rendered frame %d/%d (azimuth %.0f deg)", name.c_str(), f + 1, frames,
             start_deg + step_deg * f);
  }
  return w;
}

ff::VolumeConfig make_config(int64_t n, ff::MergeScheme merge) {
  ff::VolumeConfig c = ff::VolumeConfig::cube(
      n, workload::kVolumeEdge_m, workload::kTruncation_m,
      Eigen::Vector3d(workload::kMinCorner_m[0], workload::kMinCorner_m[1], workload::kMinCorner_m[2]));
  c.merge = merge;
  c.exp_n = workload::kExpN;
  c.max_weight = 0.0;
  return c;
}

}  // namespace bench_fusion
