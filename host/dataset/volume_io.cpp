#include "dataset/volume_io.h"

#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <optional>
#include <string>

#include "dataset/io_detail.h"
#include "dataset/npy.h"
#include "forcefield/error.h"
#include "forcefield/voxel_codec.h"

namespace forcefield {

namespace fs = std::filesystem;
using io_detail::fail;

namespace {

std::string dims_string(std::span<const int64_t> dims) {
  std::string s;
  for (const int64_t d : dims) s += (s.empty() ? "" : ", ") + std::to_string(d);
  return "(" + s + ")";
}

const nlohmann::json& array_member(const nlohmann::json& j, const char* key, const fs::path& file) {
  const auto it = j.find(key);
  if (it == j.end()) fail(ErrorCode::kDataset, file, std::string("missing key '") + key + "'");
  if (!it->is_array() || it->size() != 3) {
    fail(ErrorCode::kDataset, file, std::string("key '") + key + "' must be an array of 3 numbers");
  }
  return *it;
}

constexpr const char* kFormatName = "forcefield-volume";

/// What volume.json records of one array (format 2).
struct ArrayRecord {
  uint64_t bytes = 0;
  uint32_t crc32 = 0;
};

std::string hex32(uint32_t v) {
  char text[16];
  std::snprintf(text, sizeof text, "0x%08" PRIx32, v);
  return text;
}

nlohmann::json array_record_json(const NpyFileInfo& info) { return {{"bytes", info.bytes}, {"crc32", info.crc32}}; }

ArrayRecord parse_array_record(const nlohmann::json& arrays, const char* name, const fs::path& json_path) {
  const auto it = arrays.find(name);
  const std::string key = std::string("arrays.") + name;
  if (it == arrays.end() || !it->is_object()) fail(ErrorCode::kDataset, json_path, "missing key '" + key + "'");
  io_detail::json_reject_unknown_keys(*it, {"bytes", "crc32"}, json_path);
  ArrayRecord r;
  const int64_t bytes = io_detail::json_integer(*it, "bytes", json_path);
  const int64_t crc = io_detail::json_integer(*it, "crc32", json_path);
  if (bytes < 0) fail(ErrorCode::kDataset, json_path, "key '" + key + ".bytes' must be >= 0");
  if (crc < 0 || crc > int64_t{UINT32_MAX}) {
    fail(ErrorCode::kDataset, json_path, "key '" + key + ".crc32' must be a 32-bit unsigned integer");
  }
  r.bytes = static_cast<uint64_t>(bytes);
  r.crc32 = static_cast<uint32_t>(crc);
  return r;
}

/// Reads one of the npy files: its size against volume.json's record first (before reading a
/// file that was cut short), then its shape against dims, then its CRC-32 against the record.
std::vector<float> read_grid(const fs::path& file, const std::array<int64_t, 3>& dims,
                             const std::optional<ArrayRecord>& record) {
  if (record) {
    std::error_code ec;
    const uintmax_t size = fs::file_size(file, ec);
    if (ec) fail(ErrorCode::kDataset, file, "file not found");
    if (size != record->bytes) {
      fail(ErrorCode::kDataset, file,
           "is " + std::to_string(size) + " bytes, volume.json records " + std::to_string(record->bytes) +
               ": the file was cut short or changed, or it is not the one written with this volume.json");
    }
  }
  NpyArray a = read_npy_f32(file);
  if (a.shape != std::vector<int64_t>(dims.begin(), dims.end())) {
    fail(ErrorCode::kDataset, file,
         "shape " + dims_string(a.shape) + " does not match volume.json dims " + dims_string(dims));
  }
  if (record && a.crc32 != record->crc32) {
    fail(ErrorCode::kDataset, file,
         "CRC-32 " + hex32(a.crc32) + " differs from volume.json's " + hex32(record->crc32) +
             ": the file was changed, or it belongs to another volume");
  }
  return std::move(a.data);
}

}  // namespace

uint64_t volume_dir_bytes(const VolumeConfig& config) {
  constexpr uint64_t kJsonBytes = 1024;
  const std::string header = npy_header_f32(config.dims);
  return 2 * (header.size() + sizeof(float) * static_cast<uint64_t>(config.voxel_count())) + kJsonBytes;
}

void write_volume_dir(const fs::path& dir, const VolumeConfig& config, const VolumeData& data, int64_t frames) {
  validate(config);
  auto invalid = [&](const std::string& what) {
    throw Error(ErrorCode::kInvalidArgument, "write_volume_dir " + dir.string() + ": " + what);
  };
  if (data.origin != std::array<int64_t, 3>{0, 0, 0} || data.dims != config.dims) {
    invalid("data must cover the whole volume: origin " + dims_string(data.origin) + ", dims " +
            dims_string(data.dims) + ", volume dims " + dims_string(config.dims));
  }
  const auto n = static_cast<size_t>(config.voxel_count());
  if (data.tsdf_m.size() != n || data.weight.size() != n) {
    invalid("expected " + std::to_string(n) + " tsdf and weight values, got " + std::to_string(data.tsdf_m.size()) +
            " and " + std::to_string(data.weight.size()));
  }
  if (frames < 0) invalid("frames must be >= 0");

  io_detail::create_directories(dir);
  const NpyFileInfo tsdf = write_npy_f32(dir / "tsdf.npy", data.tsdf_m, config.dims);
  const NpyFileInfo weight = write_npy_f32(dir / "weight.npy", data.weight, config.dims);
  const Eigen::Vector3d& c = config.min_corner_m;
  nlohmann::json j = {{"format", kFormatName},
                      {"format_version", kVolumeFormatVersion},
                      {"arrays", {{"tsdf.npy", array_record_json(tsdf)}, {"weight.npy", array_record_json(weight)}}},
                      {"dims", config.dims},
                      {"voxel_size_m", config.voxel_size_m},
                      {"min_corner_m", {c.x(), c.y(), c.z()}},
                      {"truncation_m", config.truncation_distance_m},
                      {"merge", to_string(config.merge)},
                      {"exp_n", config.exp_n},
                      {"max_weight", config.max_weight},
                      {"storage", to_string(config.storage)},
                      {"frames", frames}};
  // The paper-literal merge readings, written only when set (absent = the defaults).
  if (config.exp_weight != ExpWeightReading::kMagnitude) j["exp_weight"] = to_string(config.exp_weight);
  if (config.first_weight_one) j["first_weight_one"] = true;
  io_detail::write_file(dir / "volume.json", {j.dump(2), "\n"});
}

VolumeFile read_volume_dir(const fs::path& dir) {
  const fs::path json_path = dir / "volume.json";
  const nlohmann::json j = io_detail::read_json_object(json_path);
  io_detail::json_reject_unknown_keys(
      j,
      {"format", "format_version", "arrays", "dims", "voxel_size_m", "min_corner_m", "truncation_m", "merge", "exp_n",
       "max_weight", "frames", "storage", "exp_weight", "first_weight_one"},
      json_path);
  VolumeFile v;
  // The format: absent in volumes written before format 2 (read, but not verified).
  std::optional<ArrayRecord> tsdf_record, weight_record;
  if (j.contains("format") || j.contains("format_version") || j.contains("arrays")) {
    const auto format = j.find("format");
    if (format == j.end() || !format->is_string() || format->get<std::string>() != kFormatName) {
      fail(ErrorCode::kDataset, json_path, std::string("key 'format' must be \"") + kFormatName + "\"");
    }
    const int64_t version = io_detail::json_integer(j, "format_version", json_path);
    if (version != kVolumeFormatVersion) {
      fail(ErrorCode::kDataset, json_path,
           "format_version " + std::to_string(version) + " is not the one this forcefield reads (" +
               std::to_string(kVolumeFormatVersion) + (version > kVolumeFormatVersion ? "); update forcefield" : ")"));
    }
    const auto arrays = j.find("arrays");
    if (arrays == j.end() || !arrays->is_object()) {
      fail(ErrorCode::kDataset, json_path, "key 'arrays' must be an object (the size and CRC-32 of each .npy)");
    }
    io_detail::json_reject_unknown_keys(*arrays, {"tsdf.npy", "weight.npy"}, json_path);
    tsdf_record = parse_array_record(*arrays, "tsdf.npy", json_path);
    weight_record = parse_array_record(*arrays, "weight.npy", json_path);
    v.format_version = static_cast<int>(version);
  }
  VolumeConfig& cfg = v.config;
  const nlohmann::json& dims = array_member(j, "dims", json_path);
  for (size_t a = 0; a < 3; ++a) {
    if (!dims[a].is_number_integer()) fail(ErrorCode::kDataset, json_path, "key 'dims' must hold 3 integers");
    cfg.dims[a] = dims[a].get<int64_t>();
  }
  const nlohmann::json& corner = array_member(j, "min_corner_m", json_path);
  for (Eigen::Index a = 0; a < 3; ++a) {
    const nlohmann::json& value = corner[static_cast<size_t>(a)];
    if (!value.is_number()) fail(ErrorCode::kDataset, json_path, "key 'min_corner_m' must hold 3 numbers");
    cfg.min_corner_m[a] = value.get<double>();
  }
  cfg.voxel_size_m = io_detail::json_number(j, "voxel_size_m", json_path);
  cfg.truncation_distance_m = io_detail::json_number(j, "truncation_m", json_path);
  cfg.exp_n = io_detail::json_number(j, "exp_n", json_path);
  cfg.max_weight = io_detail::json_number(j, "max_weight", json_path);
  const auto merge = j.find("merge");
  if (merge == j.end() || !merge->is_string()) {
    fail(ErrorCode::kDataset, json_path, "key 'merge' must be a string (average, minimum or exp)");
  }
  v.frames = io_detail::json_integer(j, "frames", json_path);
  if (v.frames < 0) fail(ErrorCode::kDataset, json_path, "key 'frames' must be >= 0");
  const auto storage = j.find("storage");  // optional: files written before it existed are float32
  if (storage != j.end() && !storage->is_string()) {
    fail(ErrorCode::kDataset, json_path, "key 'storage' must be a string (float32 or compact16)");
  }
  const auto exp_weight = j.find("exp_weight");  // optional: absent = magnitude
  if (exp_weight != j.end() && !exp_weight->is_string()) {
    fail(ErrorCode::kDataset, json_path, "key 'exp_weight' must be a string (magnitude or as-printed)");
  }
  const auto first_weight_one = j.find("first_weight_one");  // optional: absent = false
  if (first_weight_one != j.end()) {
    if (!first_weight_one->is_boolean()) fail(ErrorCode::kDataset, json_path, "key 'first_weight_one' must be a bool");
    cfg.first_weight_one = first_weight_one->get<bool>();
  }
  try {
    cfg.merge = parse_merge_scheme(merge->get<std::string>());
    if (storage != j.end()) cfg.storage = parse_voxel_storage(storage->get<std::string>());
    if (exp_weight != j.end()) cfg.exp_weight = parse_exp_weight_reading(exp_weight->get<std::string>());
    validate(cfg);
  } catch (const Error& e) {
    fail(ErrorCode::kDataset, json_path, e.what());
  }

  v.data.dims = cfg.dims;
  v.data.tsdf_m = read_grid(dir / "tsdf.npy", cfg.dims, tsdf_record);
  v.data.weight = read_grid(dir / "weight.npy", cfg.dims, weight_record);
  for (size_t i = 0; i < v.data.tsdf_m.size(); ++i) {
    if (!std::isfinite(v.data.tsdf_m[i])) {
      fail(ErrorCode::kDataset, dir / "tsdf.npy", "non-finite value at flat index " + std::to_string(i));
    }
    if (!std::isfinite(v.data.weight[i]) || v.data.weight[i] < 0) {
      fail(ErrorCode::kDataset, dir / "weight.npy",
           "weight must be finite and >= 0, flat index " + std::to_string(i) + " is " +
               std::to_string(v.data.weight[i]));
    }
  }
  // The arrays must be what volume.json's μ and storage can produce (a volume.json edited, or
  // copied from another volume, is caught here even where the checksums of the arrays agree).
  const double mu_m = cfg.truncation_distance_m;
  size_t max_at = 0;
  for (size_t i = 1; i < v.data.tsdf_m.size(); ++i) {
    if (std::abs(v.data.tsdf_m[i]) > std::abs(v.data.tsdf_m[max_at])) max_at = i;
  }
  if (!v.data.tsdf_m.empty() && std::abs(double(v.data.tsdf_m[max_at])) > mu_m * (1 + kTruncationSlackRel)) {
    fail(ErrorCode::kDataset, dir / "tsdf.npy",
         "|tsdf| reaches " + std::to_string(std::abs(v.data.tsdf_m[max_at])) + " m at flat index " +
             std::to_string(max_at) + ", more than the truncation distance " + std::to_string(mu_m) + " m of " +
             json_path.string() + ": the arrays do not belong to this volume.json");
  }
  if (cfg.storage == VoxelStorage::kCompact16) {
    // Every voxel of a compact16 volume is a decoded compact16 word: encoding it again and decoding
    // gives the same floats bit for bit (voxel_codec.h). A float32 volume's observed voxels are not.
    const auto mu_f = static_cast<float>(mu_m);
    for (size_t i = 0; i < v.data.tsdf_m.size(); ++i) {
      float tsdf = 0, weight = 0;
      codec::decode_voxel16(codec::encode_voxel16(v.data.tsdf_m[i], v.data.weight[i], mu_f), mu_f, tsdf, weight);
      if (tsdf != v.data.tsdf_m[i] || weight != v.data.weight[i]) {
        fail(ErrorCode::kDataset, json_path,
             "storage is compact16, but tsdf.npy/weight.npy at flat index " + std::to_string(i) + " (" +
                 std::to_string(v.data.tsdf_m[i]) + " m, weight " + std::to_string(v.data.weight[i]) +
                 ") is not a compact16 value: the arrays come from a float32 volume or were changed");
      }
    }
  }
  return v;
}

}  // namespace forcefield
