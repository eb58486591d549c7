#include "timing.h"

#include <algorithm>
#include <numeric>

#include "workload.h"

namespace bench_fusion {

json summary(std::vector<double> v) {
  json j;
  j["per_frame"] = v;
  if (v.empty()) return j;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  j["median"] = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  j["mean"] = std::accumulate(v.begin(), v.end(), 0.0) / to_d(n);
  j["min"] = v.front();
  j["max"] = v.back();
  return j;
}

json metrics(const std::vector<double>& wall_ms, const std::vector<double>& gpu_ms, int64_t voxels,
             double touched_fraction, const std::string& touched_source, double bytes_per_touched_voxel,
             const Limits& lim) {
  json m;
  m["ms_per_frame_wall"] = summary(wall_ms);
  const bool have_gpu = !gpu_ms.empty() && std::all_of(gpu_ms.begin(), gpu_ms.end(), [](double x) { return x >= 0; });
  m["ms_per_frame_gpu"] = have_gpu ? summary(gpu_ms) : json(nullptr);
  const double ms =
      have_gpu ? m["ms_per_frame_gpu"]["median"].get<double>() : m["ms_per_frame_wall"]["median"].get<double>();
  m["basis"] = have_gpu ? "gpu_timestamps_median" : "host_wall_median";
  m["ms_per_frame"] = ms;
  const double s = ms * 1e-3;
  const double touched = touched_fraction * to_d(voxels);
  m["volume_voxels"] = voxels;
  m["touched_fraction"] = touched_fraction;
  m["touched_fraction_source"] = touched_source;
  m["volume_gvoxels_per_s"] = to_d(voxels) / s / 1e9;
  m["touched_gvoxels_per_s"] = touched / s / 1e9;
  const double depth_bytes = to_d(int64_t{workload::kWidth_px} * workload::kHeight_px * 4);
  const double bytes = touched * bytes_per_touched_voxel + depth_bytes;
  m["bytes_per_touched_voxel"] = bytes_per_touched_voxel;
  m["bytes_per_frame"] = bytes;
  const double gbps = bytes / s / 1e9;
  m["effective_gb_per_s"] = gbps;
  m["fraction_of_device_copy"] = lim.device_copy_gbps > 0 ? gbps / lim.device_copy_gbps : 0.0;
  m["fraction_of_host_copy_1_thread"] = gbps / lim.host_copy_1t_gbps;
  m["fraction_of_host_copy_all_threads"] = gbps / lim.host_copy_all_gbps;
  m["bandwidth_bound_ms_per_frame_device_copy"] =
      lim.device_copy_gbps > 0 ? bytes / (lim.device_copy_gbps * 1e9) * 1e3 : 0.0;
  m["bandwidth_bound_ms_per_frame_host_copy_all_threads"] = bytes / (lim.host_copy_all_gbps * 1e9) * 1e3;
  return m;
}

void time_frames(const std::string& label, int n, const std::function<void(size_t)>& integrate,
                 const std::function<double()>& gpu_ms, std::vector<double>& wall_out, std::vector<double>& gpu_out) {
  for (int f = 0; f < n; ++f) {
    const double t0 = now_ms();
    integrate(static_cast<size_t>(f));
    const double wall = now_ms() - t0;
    wall_out.push_back(wall);
    const double g = gpu_ms();
    if (g >= 0) gpu_out.push_back(g);
    if (g >= 0) {
      progress("%s: frame %d/%d  %.2f ms wall, %.2f ms GPU", label.c_str(), f + 1, n, wall, g);
    } else {
      progress("%s: frame %d/%d  %.2f ms wall", label.c_str(), f + 1, n, wall);
    }
  }
}

}  // namespace bench_fusion
