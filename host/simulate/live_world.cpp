// The live camera of a changing simulate scenario (see live_world.h).
#include "simulate/live_world.h"

#include <algorithm>
#include <utility>
#include <vector>

#include "forcefield/error.h"
#include "scene/d435_noise.h"
#include "util/progress.h"

namespace forcefield::simulate {

LiveWorld::LiveWorld(Engine& engine, TsdfVolume* volume, const control::Scenario& s, double forget_rate, bool noise)
    : s_(s), volume_(volume), noise_(noise), body_(control::default_panda_body()) {
  if (!s.changing()) throw Error(ErrorCode::kInvalidArgument, "LiveWorld: the scenario's world does not change");
  scene_ = s.world_at(0.0);
  params_ = IntegrationParams{s.min_depth_m, s.max_depth_m, forget_rate, s.forget_threshold_mu};
  params_.forget_came = s.forget_came;
  params_.robot_blocks_forgetting = s.robot_blocks_forgetting;
  params_.robot_hidden_decay_rate = s.robot_hidden_decay_rate;
  if (s.live_cameras_T_W_C.empty())
    throw Error(ErrorCode::kInvalidArgument, "LiveWorld: the scenario has no live camera");
  validate(params_);
  if (volume_) {
    integrator_.emplace(engine, *volume_);
    if (s.self_filter) masker_.emplace(engine);
  }
}

LiveWorld::~LiveWorld() = default;

void LiveWorld::prefuse(const control::JointVector& q_rad) {
  if (!volume_) return;
  scene_ = s_.world_at(0.0);
  Progress progress("simulate: fuse frame", s_.camera_poses_W.size());
  for (size_t f = 0; f < s_.camera_poses_W.size(); ++f) {
    fuse_frame(q_rad, s_.camera_poses_W[f], -1);  // the scan's moving camera
    progress.update(f + 1);
  }
  live_frames_ = 0;
  fuse_ms_ = 0;
  masked_pixels_ = 0;
}

void LiveWorld::step(double t_s, const control::JointVector& q_rad) {
  scene_ = s_.world_at(t_s);
  // A small slack so that a frame due at k / rate is not missed by the step clock's rounding.
  constexpr double kFrameClockSlack_s = 1e-9;
  if (!volume_ || t_s + kFrameClockSlack_s < next_frame_s_) return;
  // Each live camera its own id (FrameStamp::camera_id), so that forgetting's "came" rule reads
  // that camera's previous frame.
  for (size_t c = 0; c < s_.live_cameras_T_W_C.size(); ++c) fuse_frame(q_rad, s_.live_cameras_T_W_C[c], int64_t(c));
  next_frame_s_ = double(++frame_index_) / s_.live_rate_hz;
}

void LiveWorld::fuse_frame(const control::JointVector& q_rad, const Eigen::Matrix4d& T_W_C, int64_t camera_id) {
  const double t0_s = now_s();
  // The camera sees the world as it is now (scene_) and the arm; the clearance is measured to the
  // world only.
  Scene view = scene_;
  control::add_posed_body(view, body_, kinematics_, q_rad, s_.sim.T_W_B);
  // The camera reports depth out to its range; frames are integrated to max_depth_m, and a pixel
  // beyond it is forgetting's evidence of free space (Scenario::live_sensor_range_m).
  DepthImage depth = render_depth(view, s_.K, T_W_C, s_.min_depth_m, std::max(s_.max_depth_m, s_.live_sensor_range_m));
  if (noise_) {
    D435NoiseParams np;
    np.seed = 1;
    depth = apply_d435_noise(depth, s_.K.fx, np, seed_index_);
  }
  ++seed_index_;
  if (masker_) {
    const std::vector<MaskCapsule> capsules_C =
        control::body_mask_capsules_C(control::posed_body_W(body_, kinematics_, q_rad, s_.sim.T_W_B), T_W_C);
    DepthMaskResult masked = masker_->mask(depth, s_.K, capsules_C, s_.robot_margin_m);
    masked_pixels_ += masked.masked_pixels;
    depth = std::move(masked.depth);
  }
  integrator_->integrate(*volume_, depth, s_.K, T_W_C, params_, FrameStamp{live_frames_, -1, camera_id});
  fuse_ms_ += 1e3 * (now_s() - t0_s);
  ++live_frames_;
}

}  // namespace forcefield::simulate
