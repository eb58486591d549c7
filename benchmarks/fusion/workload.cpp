#include "workload.h"

#include <cmath>

#include <Eigen/Geometry>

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

}  // namespace

Workload make_workload(int frames) {
  Workload w;
  w.scene = make_scene();
  w.K = ff::pinhole(workload::kFocal_px, workload::kFocal_px, workload::kCx_px, workload::kCy_px, workload::kWidth_px,
                    workload::kHeight_px);
  w.params = ff::IntegrationParams{workload::kMinDepth_m, workload::kMaxDepth_m};
  const Eigen::Vector3d center(workload::kOrbitCenter_m[0], workload::kOrbitCenter_m[1], workload::kOrbitCenter_m[2]);
  const double end_deg = workload::kOrbitStartAzimuth_deg + workload::kOrbitStepAzimuth_deg * (frames - 1);
  const auto poses = ff::orbit_trajectory(center, workload::kOrbitRadius_m, workload::kOrbitHeight_m,
                                          workload::kOrbitStartAzimuth_deg, end_deg, frames);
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
    progress("workload: rendered frame %d/%d (azimuth %.0f deg)", f + 1, frames,
             workload::kOrbitStartAzimuth_deg + workload::kOrbitStepAzimuth_deg * f);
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
