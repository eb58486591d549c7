#include <gtest/gtest.h>

#include <limits>

#include <nlohmann/json.hpp>

#include "dataset/npy.h"
#include "dataset/volume_io.h"
#include "temp_dir.h"

namespace forcefield {
namespace {

using test::error_message;
using test::read_bytes;
using test::TempDir;
using test::write_text;

VolumeConfig small_config() {
  VolumeConfig c;
  c.dims = {3, 4, 5};
  c.voxel_size_m = 0.01;
  c.min_corner_m = Eigen::Vector3d(-0.1, 0.2, 0.3);
  c.truncation_distance_m = 0.05;
  c.merge = MergeScheme::kExp;
  c.exp_n = 2.5;
  c.max_weight = 100;
  return c;
}

VolumeData small_data(const VolumeConfig& c) {
  VolumeData d;
  d.dims = c.dims;
  for (int64_t i = 0; i < c.dims[0]; ++i)
    for (int64_t j = 0; j < c.dims[1]; ++j)
      for (int64_t k = 0; k < c.dims[2]; ++k) {
        d.tsdf_m.push_back(0.05f - 0.001f * static_cast<float>(c.linear_index(i, j, k)));
        d.weight.push_back(static_cast<float>(i + 2 * j + 3 * k));
      }
  return d;
}

TEST(VolumeIo, RoundTrips) {
  TempDir dir;
  const VolumeConfig c = small_config();
  const VolumeData d = small_data(c);
  write_volume_dir(dir / "vol", c, d, 7);
  const VolumeFile v = read_volume_dir(dir / "vol");
  EXPECT_EQ(v.frames, 7);
  EXPECT_EQ(v.config.dims, c.dims);
  EXPECT_EQ(v.config.voxel_size_m, c.voxel_size_m);
  EXPECT_EQ(v.config.min_corner_m, c.min_corner_m);
  EXPECT_EQ(v.config.truncation_distance_m, c.truncation_distance_m);
  EXPECT_EQ(v.config.merge, c.merge);
  EXPECT_EQ(v.config.exp_n, c.exp_n);
  EXPECT_EQ(v.config.max_weight, c.max_weight);
  EXPECT_EQ(v.data.origin, (std::array<int64_t, 3>{0, 0, 0}));
  EXPECT_EQ(v.data.dims, c.dims);
  EXPECT_EQ(v.data.tsdf_m, d.tsdf_m);
  EXPECT_EQ(v.data.weight, d.weight);

  // The files are what numpy / other tools expect.
  EXPECT_EQ(read_npy_f32(dir / "vol" / "tsdf.npy").shape, (std::vector<int64_t>{3, 4, 5}));
  const auto j = nlohmann::json::parse(read_bytes(dir / "vol" / "volume.json"));
  EXPECT_EQ(j.at("merge"), "exp");
  EXPECT_EQ(j.at("dims"), nlohmann::json({3, 4, 5}));
  EXPECT_EQ(j.size(), 9u);  // dims, voxel_size_m, min_corner_m, truncation_m, merge, exp_n, max_weight, storage, frames
}

TEST(VolumeIo, WriterRejectsPartialOrMismatchedData) {
  TempDir dir;
  const VolumeConfig c = small_config();
  VolumeData d = small_data(c);
  d.origin = {1, 0, 0};
  error_message([&] { write_volume_dir(dir.path(), c, d, 1); }, ErrorCode::kInvalidArgument);
  d = small_data(c);
  d.dims = {3, 4, 4};
  error_message([&] { write_volume_dir(dir.path(), c, d, 1); }, ErrorCode::kInvalidArgument);
  d = small_data(c);
  d.weight.pop_back();
  error_message([&] { write_volume_dir(dir.path(), c, d, 1); }, ErrorCode::kInvalidArgument);
  error_message([&] { write_volume_dir(dir.path(), c, small_data(c), -1); }, ErrorCode::kInvalidArgument);
  VolumeConfig bad = c;
  bad.truncation_distance_m = 0.001;  // below one voxel
  error_message([&] { write_volume_dir(dir.path(), bad, small_data(c), 1); }, ErrorCode::kInvalidArgument);
}

TEST(VolumeIo, ReaderRejectsMismatchedShapesAndBadJson) {
  TempDir dir;
  const VolumeConfig c = small_config();
  write_volume_dir(dir.path(), c, small_data(c), 3);
  const std::string json = read_bytes(dir / "volume.json");
  const auto expect_reject = [&](const std::string& file, const std::string& why) {
    const std::string msg = error_message([&] { read_volume_dir(dir.path()); }, ErrorCode::kDataset);
    EXPECT_HAS_SUBSTR(msg, (dir / file).string());
    EXPECT_HAS_SUBSTR(msg, why);
  };

  write_npy_f32(dir / "weight.npy", std::vector<float>(60, 1.0f), std::vector<int64_t>{3, 5, 4});
  expect_reject("weight.npy", "shape (3, 5, 4) does not match volume.json dims (3, 4, 5)");
  write_npy_f32(dir / "weight.npy", std::vector<float>(60, 1.0f), std::vector<int64_t>{60});
  expect_reject("weight.npy", "shape (60)");
  write_npy_f32(dir / "weight.npy", std::vector<float>(60, -1.0f), std::vector<int64_t>{3, 4, 5});
  expect_reject("weight.npy", "weight must be finite and >= 0");
  write_npy_f32(dir / "weight.npy", std::vector<float>(60, 1.0f), std::vector<int64_t>{3, 4, 5});
  std::vector<float> tsdf(60, 0.0f);
  tsdf[17] = std::numeric_limits<float>::quiet_NaN();
  write_npy_f32(dir / "tsdf.npy", tsdf, std::vector<int64_t>{3, 4, 5});
  expect_reject("tsdf.npy", "flat index 17");
  std::filesystem::remove(dir / "tsdf.npy");
  expect_reject("tsdf.npy", "not found");

  write_volume_dir(dir.path(), c, small_data(c), 3);
  const auto with = [&](const std::string& key, const nlohmann::json& value) {
    nlohmann::json j = nlohmann::json::parse(json);
    if (value.is_null()) {
      j.erase(key);
    } else {
      j[key] = value;
    }
    write_text(dir / "volume.json", j.dump());
  };
  with("dims", {3, 4, 6});
  expect_reject("tsdf.npy", "does not match volume.json dims (3, 4, 6)");
  with("dims", {3, 4});
  expect_reject("volume.json", "'dims'");
  with("merge", "median");
  expect_reject("volume.json", "median");
  with("merge", 1);
  expect_reject("volume.json", "'merge' must be a string");
  with("truncation_m", 0.001);
  expect_reject("volume.json", "smaller than one voxel");
  with("frames", -2);
  expect_reject("volume.json", "'frames'");
  with("frames", 1.5);
  expect_reject("volume.json", "'frames' must be an integer");
  with("voxel_size_m", nullptr);
  expect_reject("volume.json", "missing key 'voxel_size_m'");
  with("colour", "red");
  expect_reject("volume.json", "unknown key 'colour'");
  std::filesystem::remove(dir / "volume.json");
  expect_reject("volume.json", "not found");
}

}  // namespace
}  // namespace forcefield
