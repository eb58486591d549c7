#include "volume.h"

#include <chrono>
#include <stdexcept>

#include "dataset/volume_io.h"
#include "forcefield/error.h"
#include "util/output_dir.h"

namespace forcefield::python {

Volume::Volume(std::shared_ptr<Engine> engine, const VolumeConfig& config) : engine_(std::move(engine)) {
  volume_ = std::make_unique<TsdfVolume>(*engine_, config);
  integrator_ = std::make_unique<ProjectiveIntegrator>(*engine_, *volume_);
}

Volume::~Volume() {
  queries_.clear();
  integrator_.reset();
  volume_.reset();
}

void Volume::integrate(const DepthImage& depth, const Intrinsics& K, const Eigen::Matrix4d& T_W_C,
                       const IntegrationParams& params, const FrameStamp& stamp) {
  std::lock_guard owner(owner_mutex_);
  const auto t0 = std::chrono::steady_clock::now();
  integrator_->integrate(*volume_, depth, K, T_W_C, params, stamp);
  last_host_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  last_gpu_ms_ = integrator_->last_integration_gpu_ms();
}

VolumeData Volume::read(const std::array<int64_t, 3>& origin, const std::array<int64_t, 3>& dims) const {
  std::lock_guard owner(owner_mutex_);
  return volume_->read(origin, dims);
}

void Volume::write(const VolumeData& data) {
  std::lock_guard owner(owner_mutex_);
  std::unique_lock change(change_mutex_);
  volume_->write(data);
}

void Volume::reset() {
  std::lock_guard owner(owner_mutex_);
  std::unique_lock change(change_mutex_);
  volume_->reset();
  frames_base_ = 0;
}

void Volume::save(const std::filesystem::path& dir) const {
  std::lock_guard owner(owner_mutex_);
  const VolumeData data = volume_->read_all();
  const int64_t frames = frames_base_ + volume_->frames_integrated();
  write_output_dir(dir, "Volume.save", [&](const std::filesystem::path& staging) {
    write_volume_dir(staging, volume_->config(), data, frames);
  });
}

std::unique_ptr<Volume> Volume::load(std::shared_ptr<Engine> engine, const std::filesystem::path& dir,
                                     int* format_version) {
  const VolumeFile file = read_volume_dir(dir);
  auto volume = std::make_unique<Volume>(std::move(engine), file.config);
  volume->volume_->write(file.data);
  volume->frames_base_ = file.frames;
  if (format_version) *format_version = file.format_version;
  return volume;
}

TriangleMesh Volume::mesh(const MeshOptions& options) const {
  VolumeData data;
  {
    std::lock_guard owner(owner_mutex_);
    data = volume_->read_all();
  }
  return extract_mesh(volume_->config(), data, options);
}

ForceCall Volume::forces(std::span<const Eigen::Vector3d> p_cp_W, const ForceParams& params, ForceBackend backend) {
  std::lock_guard query_lock(query_mutex_);
  auto& query = queries_[backend];
  if (!query) {
    ForceQueryOptions options;
    options.backend = backend;
    try {
      query = std::make_unique<ForceQuery>(*engine_, *volume_, options);
    } catch (...) {
      queries_.erase(backend);
      throw;
    }
  }
  std::shared_lock change(change_mutex_);
  ForceCall call;
  call.results.resize(p_cp_W.size());
  const auto t0 = std::chrono::steady_clock::now();
  const QueriedMap seen = query->compute(p_cp_W, params, call.results);
  last_forces_ms_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  // reset()/write() hold the change lock exclusively, so nothing can have overlapped.
  if (!seen.consistent) throw std::logic_error("forcefield: internal error: a force query overlapped a reset or write");
  call.map_state = seen.state;
  call.map_state.frames += frames_base_;
  call.backend = query->backend();
  return call;
}

ProjectiveIntegrator::BlockStats Volume::last_block_stats() const {
  std::lock_guard owner(owner_mutex_);
  return integrator_->last_block_stats();
}

MapState Volume::map_state() const {
  MapState state = volume_->map_state();
  state.frames += frames_base_;
  return state;
}

}  // namespace forcefield::python
