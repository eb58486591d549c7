#include <gtest/gtest.h>

#include <filesystem>
#include <limits>

#include <nlohmann/json.hpp>

#include "dataset/npy.h"
#include "dataset/volume_io.h"
#include "forcefield/voxel_codec.h"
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
  // format, format_version, arrays, dims, voxel_size_m, min_corner_m, truncation_m, merge, exp_n,
  // max_weight, storage, frames
  EXPECT_EQ(j.size(), 12u);
  EXPECT_EQ(j.at("format"), "forcefield-volume");
  EXPECT_EQ(j.at("format_version"), kVolumeFormatVersion);
  EXPECT_EQ(v.format_version, kVolumeFormatVersion);
  for (const char* name : {"tsdf.npy", "weight.npy"}) {
    const std::string bytes = read_bytes(dir / "vol" / name);
    EXPECT_EQ(j.at("arrays").at(name).at("bytes"), bytes.size()) << name;
    EXPECT_EQ(j.at("arrays").at(name).at("crc32"), npy_crc32(bytes)) << name;
  }
}

// The checksum is the CRC-32 everyone has (zlib, Python's zlib.crc32): its check value.
TEST(VolumeIo, ChecksumIsTheStandardCrc32) {
  const std::string check = "123456789";
  EXPECT_EQ(npy_crc32(check), 0xCBF43926u);
  // Chained over parts it is the checksum of the whole.
  EXPECT_EQ(npy_crc32(std::string_view(check).substr(4), npy_crc32(std::string_view(check).substr(0, 4))), 0xCBF43926u);
}

/// Removes the format 2 keys from dir/volume.json: a volume as forcefield wrote it before.
void make_format1(const std::filesystem::path& dir) {
  nlohmann::json j = nlohmann::json::parse(read_bytes(dir / "volume.json"));
  for (const char* key : {"format", "format_version", "arrays"}) j.erase(key);
  write_text(dir / "volume.json", j.dump());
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
  // The value checks, on a format 1 folder (in format 2 a rewritten array fails its checksum first).
  make_format1(dir.path());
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

class VolumeIoBelonging : public ::testing::Test {
 protected:
  void SetUp() override {
    const VolumeConfig c = small_config();
    write_volume_dir(dir / "a", c, small_data(c), 3);
    VolumeData other = small_data(c);
    for (float& w : other.weight) w += 1;  // another volume of the same grid
    write_volume_dir(dir / "b", c, other, 4);
    read_volume_dir(dir / "a");  // as written, it is accepted
  }
  std::string reject(const std::string& file) {
    const std::string msg = error_message([&] { read_volume_dir(dir / "a"); }, ErrorCode::kDataset);
    EXPECT_HAS_SUBSTR(msg, (dir / "a" / file).string());
    return msg;
  }
  void edit_json(const std::string& key, const nlohmann::json& value) {
    nlohmann::json j = nlohmann::json::parse(read_bytes(dir / "a" / "volume.json"));
    j[key] = value;
    write_text(dir / "a" / "volume.json", j.dump());
  }
  TempDir dir;
};

TEST_F(VolumeIoBelonging, RefusesAnArrayFromAnotherVolume) {
  std::filesystem::copy_file(dir / "b" / "weight.npy", dir / "a" / "weight.npy",
                             std::filesystem::copy_options::overwrite_existing);
  EXPECT_HAS_SUBSTR(reject("weight.npy"), "belongs to another volume");
}

TEST_F(VolumeIoBelonging, RefusesAnArrayCutShort) {
  const auto size = std::filesystem::file_size(dir / "a" / "tsdf.npy");
  std::filesystem::resize_file(dir / "a" / "tsdf.npy", size - 4);
  EXPECT_HAS_SUBSTR(reject("tsdf.npy"),
                    "is " + std::to_string(size - 4) + " bytes, volume.json records " + std::to_string(size));
}

TEST_F(VolumeIoBelonging, RefusesAStorageTheArraysCannotHave) {
  edit_json("storage", "compact16");
  EXPECT_HAS_SUBSTR(reject("volume.json"), "is not a compact16 value");
}

TEST_F(VolumeIoBelonging, RefusesATruncationBelowTheLargestTsdf) {
  edit_json("truncation_m", 0.02);  // the data reach 0.05 m; 0.02 is still >= one voxel (0.01 m)
  const std::string msg = reject("tsdf.npy");
  EXPECT_HAS_SUBSTR(msg, "more than the truncation distance");
  EXPECT_HAS_SUBSTR(msg, "volume.json");
}

TEST_F(VolumeIoBelonging, RefusesAFormatItDoesNotKnow) {
  edit_json("format_version", kVolumeFormatVersion + 1);
  EXPECT_HAS_SUBSTR(reject("volume.json"), "update forcefield");
  edit_json("format_version", kVolumeFormatVersion);
  nlohmann::json j = nlohmann::json::parse(read_bytes(dir / "a" / "volume.json"));
  j["arrays"].erase("weight.npy");
  write_text(dir / "a" / "volume.json", j.dump());
  EXPECT_HAS_SUBSTR(reject("volume.json"), "arrays.weight.npy");
}

TEST_F(VolumeIoBelonging, ReadsAFormat1VolumeUnverified) {
  make_format1(dir / "a");
  std::filesystem::copy_file(dir / "b" / "weight.npy", dir / "a" / "weight.npy",
                             std::filesystem::copy_options::overwrite_existing);
  const VolumeFile v = read_volume_dir(dir / "a");  // nothing to check the mix against
  EXPECT_EQ(v.format_version, 1);
}

TEST(VolumeIo, AcceptsACompact16VolumeWhoseValuesAreOnItsGrid) {
  TempDir dir;
  VolumeConfig c = small_config();
  c.storage = VoxelStorage::kCompact16;
  VolumeData d = small_data(c);
  const auto mu = static_cast<float>(c.truncation_distance_m);
  for (size_t i = 0; i < d.tsdf_m.size(); ++i) {  // what a compact16 volume reads back
    codec::decode_voxel16(codec::encode_voxel16(d.tsdf_m[i], d.weight[i], mu), mu, d.tsdf_m[i], d.weight[i]);
  }
  write_volume_dir(dir.path(), c, d, 2);
  EXPECT_EQ(read_volume_dir(dir.path()).config.storage, VoxelStorage::kCompact16);
  write_volume_dir(dir.path(), c, small_data(c), 2);  // the float32 values, labelled compact16
  EXPECT_HAS_SUBSTR(error_message([&] { read_volume_dir(dir.path()); }, ErrorCode::kDataset), "compact16");
}

}  // namespace
}  // namespace forcefield
