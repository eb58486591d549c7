#pragma once
// A fused TSDF volume on disk, readable from Python with numpy.load:
//
//   <dir>/tsdf.npy     float32, shape (nx, ny, nz), C order: signed distance in metres (±μ, μ
//                      where unobserved); voxel [i, j, k] centre = min_corner_m + voxel_size_m·(i+½, j+½, k+½)
//   <dir>/weight.npy   float32, shape (nx, ny, nz): accumulated weight, 0 where unobserved
//   <dir>/volume.json  {"dims": [nx, ny, nz], "voxel_size_m", "min_corner_m": [x, y, z] (world
//                      frame, metres), "truncation_m" (μ), "merge": "average"|"minimum"|"exp",
//                      "exp_n", "max_weight", "frames" (depth frames integrated)}

#include <cstdint>
#include <filesystem>

#include "forcefield/volume_config.h"

namespace forcefield {

struct VolumeFile {
  VolumeConfig config;
  VolumeData data;     // the whole volume: origin 0, dims == config.dims
  int64_t frames = 0;  // number of depth frames integrated
};

/// Writes tsdf.npy, weight.npy and volume.json into `dir` (created if needed). `data` must cover
/// the whole volume (origin 0, dims == config.dims, voxel_count values in each array) and
/// `config` must pass validate(), frames >= 0: Error{kInvalidArgument} otherwise (or the code
/// validate() throws). Error{kIo} naming the file if writing fails.
void write_volume_dir(const std::filesystem::path& dir, const VolumeConfig& config, const VolumeData& data,
                      int64_t frames);

/// Reads a directory written by write_volume_dir. Error{kDataset} naming the file for a missing
/// file, an unknown / missing / mistyped volume.json key, a config that fails validate(), an npy
/// shape other than dims, a non-finite tsdf or a negative / non-finite weight.
VolumeFile read_volume_dir(const std::filesystem::path& dir);

}  // namespace forcefield
