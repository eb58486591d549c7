#pragma once
// A fused TSDF volume on disk, readable from Python with numpy.load:
//
//   <dir>/tsdf.npy     float32, shape (nx, ny, nz), C order: signed distance in metres (±μ, μ
//                      where unobserved); voxel [i, j, k] centre = min_corner_m + voxel_size_m·(i+½, j+½, k+½)
//   <dir>/weight.npy   float32, shape (nx, ny, nz): accumulated weight, 0 where unobserved
//   <dir>/volume.json  {"format": "forcefield-volume", "format_version": 2, "dims": [nx, ny, nz],
//                      "voxel_size_m", "min_corner_m": [x, y, z] (world frame, metres),
//                      "truncation_m" (μ), "merge": "average"|"minimum"|"exp", "exp_n",
//                      "max_weight", "storage": "float32"|"compact16", "frames" (depth frames
//                      integrated), "arrays": {"tsdf.npy": {"bytes", "crc32"}, "weight.npy": …}};
//                      optional (written only when not the default): "exp_weight":
//                      "magnitude"|"as-printed" (eq. 5's reading), "first_weight_one": bool (eq. 3)
//
// "arrays" ties the three files together: the size and CRC-32 (zlib's, as Python's zlib.crc32
// computes it over the whole file) of each .npy as written. Format 1 is the same without
// "format", "format_version" and "arrays" (what forcefield wrote before); it is still read, but
// nothing then proves its files belong together (VolumeFile::format_version says which).

#include <cstdint>
#include <filesystem>

#include "forcefield/volume_config.h"

namespace forcefield {

inline constexpr int kVolumeFormatVersion = 2;  // what write_volume_dir writes

/// |tsdf| may exceed volume.json's μ by this fraction of μ before the reader refuses the pair:
/// float32 rounding of μ and of a weighted mean of values within ±μ (a few ulps, ~1e-7 relative).
inline constexpr double kTruncationSlackRel = 1e-5;

struct VolumeFile {
  VolumeConfig config;
  VolumeData data;         // the whole volume: origin 0, dims == config.dims
  int64_t frames = 0;      // number of depth frames integrated
  int format_version = 1;  // 1: an older volume.json without sizes and checksums (not verified)
};

/// The bytes write_volume_dir writes for `config` (both arrays with their headers, volume.json):
/// for a free-space check before fusing.
uint64_t volume_dir_bytes(const VolumeConfig& config);

/// Writes tsdf.npy, weight.npy and volume.json into `dir` (created if needed). `data` must cover
/// the whole volume (origin 0, dims == config.dims, voxel_count values in each array) and
/// `config` must pass validate(), frames >= 0: Error{kInvalidArgument} otherwise (or the code
/// validate() throws). Error{kIo} naming the file if writing fails.
void write_volume_dir(const std::filesystem::path& dir, const VolumeConfig& config, const VolumeData& data,
                      int64_t frames);

/// Reads a directory written by write_volume_dir. Error{kDataset} naming the file for a missing
/// file, an unknown / missing / mistyped volume.json key, a config that fails validate(), a
/// format_version newer than kVolumeFormatVersion, an npy whose size or CRC-32 differs from
/// volume.json's "arrays" (cut short, or from another volume), an npy shape other than dims, a
/// non-finite tsdf, a negative / non-finite weight, a "storage": "compact16" whose values are
/// not on the compact16 grid (voxel_codec.h), or a |tsdf| above truncation_m·(1 + kTruncationSlackRel).
/// A format 1 folder (no "arrays") is read with format_version = 1: callers should warn.
VolumeFile read_volume_dir(const std::filesystem::path& dir);

}  // namespace forcefield
