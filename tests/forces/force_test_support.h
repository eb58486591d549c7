#pragma once
// Analytic scenes for the force tests: volumes filled with the exact truncated signed distance of
// a plane, a sphere or a capped cylinder, every voxel observed (weight 1).

#include <algorithm>
#include <cmath>
#include <functional>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "forcefield/force.h"
#include "forcefield/volume_config.h"

namespace forcefield::test {

inline constexpr int64_t kTestDims = 64;     // voxels per axis
inline constexpr double kTestVoxelM = 0.01;  // β, metres
inline constexpr double kTestMuM = 0.15;     // μ, metres

using Sdf = std::function<double(const Eigen::Vector3d&)>;

/// 64³ voxels of 1 cm from the origin (the cube [0, 0.64] m), μ = 0.15 m.
inline VolumeConfig test_config() {
  return VolumeConfig::cube(kTestDims, double(kTestDims) * kTestVoxelM, kTestMuM, Eigen::Vector3d::Zero());
}

/// Every voxel observed (weight 1) with the signed distance truncated to ±μ.
inline VolumeData tsdf_volume(const VolumeConfig& config, const Sdf& sdf) {
  VolumeData data;
  data.dims = config.dims;
  data.tsdf_m.resize(size_t(config.voxel_count()));
  data.weight.assign(size_t(config.voxel_count()), 1.0f);
  const double mu = config.truncation_distance_m;
  for (int64_t i = 0; i < config.dims[0]; ++i) {
    for (int64_t j = 0; j < config.dims[1]; ++j) {
      for (int64_t k = 0; k < config.dims[2]; ++k) {
        const double d = sdf(config.voxel_center_m(i, j, k));
        data.tsdf_m[size_t(config.linear_index(i, j, k))] = float(std::clamp(d, -mu, mu));
      }
    }
  }
  return data;
}

/// Plane through `point` with unit normal `normal` (positive on the normal's side).
inline Sdf plane_sdf(const Eigen::Vector3d& point, const Eigen::Vector3d& normal) {
  const Eigen::Vector3d n = normal.normalized();
  return [point, n](const Eigen::Vector3d& p) { return n.dot(p - point); };
}

inline Sdf sphere_sdf(const Eigen::Vector3d& centre, double radius_m) {
  return [centre, radius_m](const Eigen::Vector3d& p) { return (p - centre).norm() - radius_m; };
}

/// Cylinder with its axis along z through `centre`, radius r, height 2·half_height.
inline Sdf capped_cylinder_sdf(const Eigen::Vector3d& centre, double radius_m, double half_height_m) {
  return [=](const Eigen::Vector3d& p) {
    const Eigen::Vector3d q = p - centre;
    const double dr = std::hypot(q.x(), q.y()) - radius_m;
    const double dz = std::abs(q.z()) - half_height_m;
    return std::min(std::max(dr, dz), 0.0) + std::hypot(std::max(dr, 0.0), std::max(dz, 0.0));
  };
}

/// Analytic gradient by central differences of the SDF (h small against every scene feature).
inline Eigen::Vector3d sdf_gradient(const Sdf& sdf, const Eigen::Vector3d& p) {
  constexpr double h = 1e-6;
  Eigen::Vector3d g;
  for (int a = 0; a < 3; ++a) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[a] = h;
    g[a] = (sdf(p + e) - sdf(p - e)) / (2 * h);
  }
  return g;
}

inline double cosine(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return a.dot(b) / (a.norm() * b.norm()); }

/// Centre of the voxel holding p.
inline Eigen::Vector3d snap_to_voxel_centre(const VolumeConfig& c, const Eigen::Vector3d& p) {
  const Eigen::Vector3d u = ((p - c.min_corner_m) / c.voxel_size_m).array().floor();
  return c.min_corner_m + c.voxel_size_m * (u + Eigen::Vector3d::Constant(0.5));
}

}  // namespace forcefield::test

namespace forcefield::test {

/// Marks chosen cells of the neighbourhood of p (as compute_force_cpu gathers it) unobserved in
/// `data` for the lifetime of the object, then restores them. `remove(a, b, c, cell)` gets the
/// offsets in samples (−h … h) and the neighbourhood's linear index.
class ScopedRemoval {
 public:
  template <typename Pred>
  ScopedRemoval(const VolumeConfig& config, VolumeData& data, const Eigen::Vector3d& p, const ForceParams& params,
                Pred remove)
      : data_(data) {
    const Eigen::Vector3d u = ((p - config.min_corner_m) / config.voxel_size_m).array().floor();
    const int n = params.n, h = (n - 1) / 2;
    int cell = 0;
    for (int a = -h; a <= h; ++a) {
      for (int b = -h; b <= h; ++b) {
        for (int c = -h; c <= h; ++c, ++cell) {
          const int64_t i = int64_t(u.x()) + params.step * a, j = int64_t(u.y()) + params.step * b,
                        k = int64_t(u.z()) + params.step * c;
          if (i < 0 || j < 0 || k < 0 || i >= config.dims[0] || j >= config.dims[1] || k >= config.dims[2] ||
              !remove(a, b, c, cell)) {
            continue;
          }
          const auto index = size_t(config.linear_index(i, j, k));
          saved_.emplace_back(index, data.weight[index]);
          data.weight[index] = 0.0f;
        }
      }
    }
  }
  ~ScopedRemoval() {
    for (const auto& [index, weight] : saved_) data_.weight[index] = weight;
  }
  ScopedRemoval(const ScopedRemoval&) = delete;
  ScopedRemoval& operator=(const ScopedRemoval&) = delete;
  size_t removed() const { return saved_.size(); }

 private:
  VolumeData& data_;
  std::vector<std::pair<size_t, float>> saved_;
};

}  // namespace forcefield::test
