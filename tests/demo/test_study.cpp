// The demo's study (host/demo/study.h): its statistics against known values, the band-validity
// check on constructed neighbourhoods, the grid's geometry, and the in-memory dataset round trip.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <vector>

#include "dataset/tum_dataset.h"
#include "demo/experiment.h"
#include "demo/study.h"

namespace forcefield {
namespace {

constexpr double kTableTolerance = 1e-3;  // the t table's printed digits

TEST(StudyStatistics, StudentTQuantilesMatchTheTable) {
  EXPECT_NEAR(demo::t_quantile_975(1), 12.706, kTableTolerance);
  EXPECT_NEAR(demo::t_quantile_975(7), 2.365, kTableTolerance);
  EXPECT_NEAR(demo::t_quantile_975(30), 2.042, kTableTolerance);
  // Beyond the table, the Cornish–Fisher expansion against published values.
  EXPECT_NEAR(demo::t_quantile_975(40), 2.021, kTableTolerance);
  EXPECT_NEAR(demo::t_quantile_975(60), 2.000, kTableTolerance);
  EXPECT_NEAR(demo::t_quantile_975(120), 1.980, kTableTolerance);
  EXPECT_NEAR(demo::t_quantile_975(100000), 1.960, kTableTolerance);
  EXPECT_TRUE(std::isnan(demo::t_quantile_975(0)));
}

TEST(StudyStatistics, MeanIntervalOfAKnownSample) {
  const std::vector<double> v{1, 2, 3, 4, 5, std::nan("")};  // the NaN is skipped
  const demo::Interval i = demo::mean_interval(v);
  EXPECT_EQ(i.n, 5);
  EXPECT_DOUBLE_EQ(i.mean, 3.0);
  const double half = 2.776 * std::sqrt(2.5) / std::sqrt(5.0);  // t(4)·s/√n, s² = 2.5
  EXPECT_NEAR(i.low, 3.0 - half, 1e-3);
  EXPECT_NEAR(i.high, 3.0 + half, 1e-3);
  EXPECT_FALSE(i.excludes_zero() && i.low < 0);
  EXPECT_TRUE(i.excludes_zero());
  const demo::Interval one = demo::mean_interval(std::vector<double>{4.0});
  EXPECT_EQ(one.n, 1);
  EXPECT_TRUE(std::isnan(one.low));
  EXPECT_FALSE(one.excludes_zero());
  // Paired differences: a constant offset of 1 has a zero-width interval at 1.
  const demo::Interval d = demo::paired_seed_values({2, 3, 5, 9}, {1, 2, 4, 8});
  EXPECT_DOUBLE_EQ(d.mean, 1.0);
  EXPECT_DOUBLE_EQ(d.low, 1.0);
  EXPECT_DOUBLE_EQ(d.high, 1.0);
}

/// 32³ voxels of 1 cm, μ = 0.1 m, every voxel observed at 0.05 m.
struct Box {
  VolumeConfig config = VolumeConfig::cube(32, 0.32, 0.1, Eigen::Vector3d::Zero());
  VolumeData data;
  Box() {
    data.dims = config.dims;
    data.tsdf_m.assign(size_t(config.voxel_count()), 0.05f);
    data.weight.assign(size_t(config.voxel_count()), 1.0f);
  }
  float& tsdf(int64_t i, int64_t j, int64_t k) { return data.tsdf_m[size_t(config.linear_index(i, j, k))]; }
  float& weight(int64_t i, int64_t j, int64_t k) { return data.weight[size_t(config.linear_index(i, j, k))]; }
};

TEST(StudyValidity, RejectsANeighbourhoodThatTouchesMuOrIsUnobserved) {
  ForceParams force;                               // n = 3, s = 2: cells at the holding voxel ± 2
  const Eigen::Vector3d p_W(0.165, 0.165, 0.165);  // inside voxel (16, 16, 16)
  Box box;
  EXPECT_TRUE(demo::check_point_cells(box.config, box.data, p_W, force).valid());
  // A cell at μ exactly, as position 3 has in every volume (rays over the rim).
  box.tsdf(18, 16, 14) = 0.1f;
  demo::CellCheck c = demo::check_point_cells(box.config, box.data, p_W, force);
  EXPECT_FALSE(c.valid());
  EXPECT_EQ(c.at_mu, 1);
  EXPECT_EQ(c.unobserved, 0);
  // −μ counts too, and a voxel between the sampled cells does not.
  box.tsdf(18, 16, 14) = -0.1f;
  box.tsdf(17, 16, 16) = 0.1f;  // not a cell of the neighbourhood (step 2)
  EXPECT_EQ(demo::check_point_cells(box.config, box.data, p_W, force).at_mu, 1);
  box.tsdf(18, 16, 14) = 0.0999f;  // just inside μ(1 − 1e-5)? 0.0999 < 0.099999: inside
  EXPECT_TRUE(demo::check_point_cells(box.config, box.data, p_W, force).valid());
  // A cell at or behind a surface (tsdf ≤ 0) is counted, not failed here: the study fails the
  // point for it only in the noise-free twin (an occlusion shadow).
  box.tsdf(14, 16, 18) = -0.02f;
  box.tsdf(16, 18, 16) = 0.0f;
  c = demo::check_point_cells(box.config, box.data, p_W, force);
  EXPECT_TRUE(c.valid());
  EXPECT_EQ(c.behind, 2);
  // An unobserved cell.
  box.weight(14, 14, 14) = 0.0f;
  c = demo::check_point_cells(box.config, box.data, p_W, force);
  EXPECT_EQ(c.unobserved, 1);
  EXPECT_FALSE(c.valid());
  // A point whose neighbourhood leaves the box: the cells outside are unobserved.
  Box edge;
  c = demo::check_point_cells(edge.config, edge.data, Eigen::Vector3d(0.005, 0.165, 0.165), force);
  EXPECT_EQ(c.unobserved, 9);  // the 3 × 3 cells at i = −2
}

TEST(StudyPoints, TheGridLiesAtItsNominalDistancesInsideTheDetailBox) {
  const std::vector<demo::StudyPoint> points = demo::study_points();
  const SceneSpec spec = demo::paper_scene_spec();
  ASSERT_EQ(points.size(), 4u + 72u + 21u + 24u);
  int named = 0;
  for (const auto& p : points) {
    const double d = spec.scene.signed_distance(p.p_W);
    if (p.group == "named") {
      ++named;
      continue;
    }
    EXPECT_NEAR(d, p.nominal_distance_m, 1e-9) << p.label;
    EXPECT_GE(p.nominal_distance_m, 0.015 - 1e-12) << p.label;
    EXPECT_LE(p.nominal_distance_m, 0.05 + 1e-12) << p.label;
    EXPECT_LT((p.p_W - demo::kDetailBoxCenter_W).cwiseAbs().maxCoeff(), demo::kDetailBoxHalfEdge_m - 0.01) << p.label;
  }
  EXPECT_EQ(named, 4);
  EXPECT_EQ(points[2].label, "P3");
}

TEST(StudyDatasets, AsSavedEqualsWritingAndReadingTheDataset) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("forcefield_test_study_as_saved_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  DepthImage depth;
  depth.width = 8;
  depth.height = 4;
  for (int i = 0; i < 32; ++i) depth.depth_m.push_back(i == 3 ? 0.0f : 0.3f + 0.01237f * float(i));
  depth.depth_m[5] = 7.0f;  // beyond 65535 raw at 10000 per metre: invalid
  for (double scale : {1000.0, 10000.0}) {
    std::filesystem::remove_all(dir);
    const Intrinsics K = pinhole(10, 10, 3.5, 1.5, 8, 4);
    write_tum_dataset(dir, CameraInfo{K, scale, 0.1, 8.0}, {{0.0, Eigen::Matrix4d::Identity()}}, {depth});
    const TumDataset saved = load_tum_dataset(dir);
    ASSERT_EQ(saved.frames.size(), 1u);
    const DepthImage loaded = load_depth_png(saved.frames[0].depth_path, saved.camera.depth_scale, &K);
    const DepthImage memory = demo::as_saved(depth, scale);
    ASSERT_EQ(loaded.depth_m.size(), memory.depth_m.size());
    for (size_t p = 0; p < loaded.depth_m.size(); ++p) EXPECT_EQ(loaded.depth_m[p], memory.depth_m[p]) << p;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace forcefield
