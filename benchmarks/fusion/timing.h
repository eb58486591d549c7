#pragma once
// Timing and the figures derived from it.
//
// Per (size, scheme, engine): a fresh volume; one untimed warm-up frame (frame 0) then a reset
// (not for the CPU reference, which has no JIT or lazy state); then frames 0 … N−1, each timed
// on its own. "wall" is host steady_clock around the engine's integrate call, submit to
// completion (for ours: validation, the depth upload into mapped memory, record, submit, fence
// wait). "gpu" is ProjectiveIntegrator::last_integration_gpu_ms() (timestamps around the dispatches).
// Peers: their integrate call alone (Peer::timed_call says what it includes); their inputs
// (kinfu's cv::Mat, Open3D's RGBDImage) are built untimed in Peer::create(), and Open3D's
// RGBDImage construction is timed separately for the record. The peers run in the average case
// of each size only (they have no other merge rule); the tables compare every scheme with it.
// Figures are medians over frames; the JSON keeps every frame.
//
// Touched voxels and the bytes model:
// Touched = voxels whose stored value a frame changes (a valid observation: in front of the
// camera, inside the image, valid depth, sdf ≥ −μ). Measured for ours on the GPU: read the volume
// back before and after the last verification frame and count voxels whose weight changed (every
// scheme adds a positive weight to each observed voxel, no cap). Measured the same way on the CPU
// reference's own volume, and on Open3D's own voxels (Uniform and Scalable expose them). kinfu
// (no voxel access) uses the CPU reference's fraction of the same frame.
// Effective bytes per frame = touched voxels × (bytes read + written per touched voxel) + one read
// of the depth image (640·480·4 B). Per touched voxel: ours 8 B read + 8 B written (float tsdf,
// weight); CPU reference 16 + 16 (double, double); kinfu 2 + 2 (int8 tsdf, uint8 weight); Open3D
// 8 + 8 (its float tsdf_ and weight_; the TSDFVoxel stride of Uniform is larger and whole cache
// lines move, which the model ignores). Voxels that are visited but not changed cost no volume
// traffic in this model (ours reads no voxel it does not change), and depth reads hit the cache.
// The figure is then divided by each limit measured in the same run (machine.h).
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "common.h"
#include "machine.h"

namespace bench_fusion {

// per_frame plus median, mean, min and max of a series.
json summary(std::vector<double> v);

// The figures of one timed engine: ms per frame (GPU timestamps when every frame has them, else
// host wall), volume and touched voxels per second, effective bytes and their fraction of `lim`.
json metrics(const std::vector<double>& wall_ms, const std::vector<double>& gpu_ms, int64_t voxels,
             double touched_fraction, const std::string& touched_source, double bytes_per_touched_voxel,
             const Limits& lim);

// Times frames 0 … n−1; `integrate(f)` does one frame, `gpu_ms()` returns its GPU time or < 0.
void time_frames(const std::string& label, int n, const std::function<void(size_t)>& integrate,
                 const std::function<double()>& gpu_ms, std::vector<double>& wall_out, std::vector<double>& gpu_out);

}  // namespace bench_fusion
