#pragma once
// forcefield.Volume: a TsdfVolume with its ProjectiveIntegrator and ForceQuery objects, made safe
// to call from any Python thread.
//
// Threading rule (docs/python.md): every method may be called from any Python thread, and every
// method that does engine work releases the GIL while it runs. Two locks order the calls:
//  - the owner lock serialises the volume's owner operations (TsdfVolume's rule: integrate, read,
//    tsdf/weight, write, reset, save, mesh — one at a time, in the order the calls take the lock);
//  - the query lock serialises forces()/wrench() (ForceQuery's rule: one thread per object); they
//    run concurrently with integrate() and read(), as the engine allows;
//  - reset() and write() also take the change lock exclusively and queries take it shared, so a
//    query never sees a volume mid-reset or mid-write (its result is always "consistent").
// Lock order: owner → change, query → change; the GIL is never taken while either is held.
// Tested in tests/python_module/test_threads.py.
#include <array>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "figures/mesh.h"
#include "forcefield/camera.h"
#include "forcefield/engine.h"
#include "forcefield/force.h"
#include "forcefield/force_query.h"
#include "forcefield/projective_integrator.h"
#include "forcefield/tsdf_volume.h"

namespace forcefield::python {

/// What one forces()/wrench() call computed, with the map state it saw.
struct ForceCall {
  std::vector<ForceResult> results;
  MapState map_state;
  ForceBackend backend = ForceBackend::kAuto;
};

class Volume {
 public:
  Volume(std::shared_ptr<Engine> engine, const VolumeConfig& config);
  ~Volume();
  Volume(const Volume&) = delete;
  Volume& operator=(const Volume&) = delete;

  /// Blocks until the frame is fused (the GIL must be released by the caller).
  void integrate(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                 const IntegrationParams& params, const FrameStamp& stamp);
  VolumeData read(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims) const;
  void write(const VolumeData& data);
  void reset();
  /// Writes the fuse output format into `dir` atomically (util/output_dir.h).
  void save(const std::filesystem::path& dir) const;
  /// Volume.load: the config, voxels and frame count of a folder written by fuse or save().
  static std::unique_ptr<Volume> load(std::shared_ptr<Engine> engine, const std::filesystem::path& dir,
                                      int* format_version);
  TriangleMesh mesh(const MeshOptions& options) const;
  ForceCall forces(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params, ForceBackend backend);

  const VolumeConfig& config() const { return volume_->config(); }
  /// Frames fused since construction or the last reset(), plus those a loaded folder held.
  int64_t frames_integrated() const { return frames_base_.load() + volume_->frames_integrated(); }
  MapState map_state() const;
  /// How the last integrate() classified the volume's 8³ blocks (ProjectiveIntegrator::BlockStats).
  ProjectiveIntegrator::BlockStats last_block_stats() const;
  double last_integration_gpu_ms() const { return last_gpu_ms_.load(); }
  /// Host wall time of the last integrate() inside the engine call (no Python around it), ms.
  double last_integration_host_ms() const { return last_host_ms_.load(); }
  /// Host wall time of the last forces() inside the engine call (ForceQuery::compute), ms.
  double last_forces_host_ms() const { return last_forces_ms_.load(); }
  const std::shared_ptr<Engine>& engine() const { return engine_; }

 private:
  std::shared_ptr<Engine> engine_;
  // Declared in this order so that destruction runs queries → integrator → volume, as the engine
  // requires (a query and an integrator must go before their volume).
  std::unique_ptr<TsdfVolume> volume_;
  std::unique_ptr<ProjectiveIntegrator> integrator_;
  std::map<ForceBackend, std::unique_ptr<ForceQuery>> queries_;
  mutable std::mutex owner_mutex_;
  mutable std::shared_mutex change_mutex_;
  std::mutex query_mutex_;
  std::atomic<int64_t> frames_base_{0};  // written under owner + change (exclusive), read by any thread
  // Timings of the last calls, readable from any thread without waiting for a call in progress.
  std::atomic<double> last_host_ms_{-1.0};
  std::atomic<double> last_gpu_ms_{-1.0};
  std::atomic<double> last_forces_ms_{-1.0};
};

}  // namespace forcefield::python
