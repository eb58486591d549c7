#pragma once
// The changing world of a `forcefield simulate` scenario (crossing, control/scenarios.h) during
// one closed-loop run: the analytic scene at the current time — what the clearance is measured
// against — and, when the run has a volume, the fixed live cameras, each of which renders the world
// with the posed arm in view at the scenario's live_rate_hz, masks the arm out (the self-filter,
// DepthMasker, docs/self_filter.md) and fuses the frame with the scenario's forgetting
// (IntegrationParams::forget_rate, docs/merging.md). run_simulation calls step() once per control
// step (control::WorldStepFn).
//
// Thread safety: one thread at a time (it owns an integrator and a masker on the caller's
// Engine, whose queue lock serialises their submits with other users of the engine). The
// Scenario, the Engine and the volume must outlive it.
#include <cstdint>
#include <optional>

#include <Eigen/Core>

#include "control/panda.h"
#include "control/robot_body.h"
#include "control/scenarios.h"
#include "forcefield/depth_mask.h"
#include "forcefield/engine.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"
#include "scene/scene.h"

namespace forcefield::simulate {

class LiveWorld {
 public:
  /// volume == nullptr: only the scene follows the time (a run with forces off needs no volume).
  /// `forget_rate` replaces the scenario's (a run without forgetting passes 0). Throws
  /// Error{kInvalidArgument} for a scenario without a changing world or invalid IntegrationParams.
  LiveWorld(Engine& engine, TsdfVolume* volume, const control::Scenario& scenario, double forget_rate, bool noise);
  ~LiveWorld();
  LiveWorld(const LiveWorld&) = delete;
  LiveWorld& operator=(const LiveWorld&) = delete;

  /// Fuses the scenario's views of the world at t = 0 with the arm at q_rad (before a run); they
  /// do not count as live frames.
  void prefuse(const control::JointVector& q_rad);
  /// Moves the world to t_s; fuses a live frame of each live camera (arm at q_rad) when one is
  /// due: frame k is due at k / live_rate_hz, rendered at the step's time.
  void step(double t_s, const control::JointVector& q_rad);

  const Scene& scene() const { return scene_; }
  int live_frames() const { return live_frames_; }  // every camera's, together
  /// Wall time per live frame (render, noise, mask, integrate), milliseconds.
  double fuse_ms_per_frame() const { return live_frames_ > 0 ? fuse_ms_ / live_frames_ : 0.0; }
  uint64_t masked_pixels() const { return masked_pixels_; }

 private:
  // Renders scene_ with the arm at q_rad from T_W_C, masks the arm, fuses.
  void fuse_frame(const control::JointVector& q_rad, const Eigen::Matrix4d& T_W_C, int64_t camera_id);

  const control::Scenario& s_;
  TsdfVolume* volume_;
  bool noise_;
  control::RobotBody body_;
  control::PandaKinematics kinematics_;
  Scene scene_;
  IntegrationParams params_;
  std::optional<ProjectiveIntegrator> integrator_;
  std::optional<DepthMasker> masker_;
  double next_frame_s_ = 0;
  int64_t frame_index_ = 0;
  uint64_t seed_index_ = 0, masked_pixels_ = 0;
  int live_frames_ = 0;
  double fuse_ms_ = 0;
};

}  // namespace forcefield::simulate
