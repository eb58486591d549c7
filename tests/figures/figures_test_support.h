#pragma once
// Shared by the figure tests: a scratch directory per test (removed afterwards) and small volumes.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <functional>
#include <string>

#include "forcefield/volume_config.h"

namespace forcefield::test {

class ScratchDir {
 public:
  ScratchDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::temp_directory_path() /
            ("forcefield_test_figures_" + std::to_string(::getpid()) + "_" +
             (info ? std::string(info->test_suite_name()) + "_" + info->name() : "x"));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ec;
    if (!std::getenv("FORCEFIELD_KEEP_TEST_FILES")) std::filesystem::remove_all(path_, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  std::filesystem::path operator/(const std::string& rel) const { return path_ / rel; }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

/// A whole-volume VolumeData with every voxel observed (weight 1) and tsdf = sdf(voxel centre)
/// truncated to [−μ, μ].
inline VolumeData fill_volume(const VolumeConfig& config, const std::function<double(const Eigen::Vector3d&)>& sdf_W) {
  VolumeData data;
  data.dims = config.dims;
  data.tsdf_m.resize(static_cast<size_t>(config.voxel_count()));
  data.weight.assign(static_cast<size_t>(config.voxel_count()), 1.0f);
  const double mu = config.truncation_distance_m;
  for (int64_t i = 0; i < config.dims[0]; ++i)
    for (int64_t j = 0; j < config.dims[1]; ++j)
      for (int64_t k = 0; k < config.dims[2]; ++k) {
        const double d = sdf_W(config.voxel_center_m(i, j, k));
        data.tsdf_m[static_cast<size_t>(config.linear_index(i, j, k))] = static_cast<float>(std::clamp(d, -mu, mu));
      }
  return data;
}

}  // namespace forcefield::test
