#include "dataset/volume_io.h"

#include <cmath>
#include <string>

#include "dataset/io_detail.h"
#include "dataset/npy.h"
#include "forcefield/error.h"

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

/// Reads one of the npy files and checks its shape against dims.
std::vector<float> read_grid(const fs::path& file, const std::array<int64_t, 3>& dims) {
  NpyArray a = read_npy_f32(file);
  if (a.shape != std::vector<int64_t>(dims.begin(), dims.end())) {
    fail(ErrorCode::kDataset, file,
         "shape " + dims_string(a.shape) + " does not match volume.json dims " + dims_string(dims));
  }
  return std::move(a.data);
}

}  // namespace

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
  write_npy_f32(dir / "tsdf.npy", data.tsdf_m, config.dims);
  write_npy_f32(dir / "weight.npy", data.weight, config.dims);
  const Eigen::Vector3d& c = config.min_corner_m;
  const nlohmann::json j = {{"dims", config.dims},
                            {"voxel_size_m", config.voxel_size_m},
                            {"min_corner_m", {c.x(), c.y(), c.z()}},
                            {"truncation_m", config.truncation_distance_m},
                            {"merge", to_string(config.merge)},
                            {"exp_n", config.exp_n},
                            {"max_weight", config.max_weight},
                            {"storage", to_string(config.storage)},
                            {"frames", frames}};
  io_detail::write_file(dir / "volume.json", {j.dump(2), "\n"});
}

VolumeFile read_volume_dir(const fs::path& dir) {
  const fs::path json_path = dir / "volume.json";
  const nlohmann::json j = io_detail::read_json_object(json_path);
  io_detail::json_reject_unknown_keys(
      j, {"dims", "voxel_size_m", "min_corner_m", "truncation_m", "merge", "exp_n", "max_weight", "frames", "storage"},
      json_path);
  VolumeFile v;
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
  try {
    cfg.merge = parse_merge_scheme(merge->get<std::string>());
    if (storage != j.end()) cfg.storage = parse_voxel_storage(storage->get<std::string>());
    validate(cfg);
  } catch (const Error& e) {
    fail(ErrorCode::kDataset, json_path, e.what());
  }

  v.data.dims = cfg.dims;
  v.data.tsdf_m = read_grid(dir / "tsdf.npy", cfg.dims);
  v.data.weight = read_grid(dir / "weight.npy", cfg.dims);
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
  return v;
}

}  // namespace forcefield
