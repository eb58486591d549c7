#pragma once
// NumPy .npy files of float32 ('<f4', C order, any shape), format version 1.0 as written by
// numpy.save: magic "\x93NUMPY", version 1 0, uint16 LE header length, a Python dict literal
// padded with spaces so that the data starts at a multiple of 64 bytes, ending in '\n'.
// Spec: https://numpy.org/doc/stable/reference/generated/numpy.lib.format.html

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

namespace forcefield {

struct NpyArray {
  std::vector<int64_t> shape;  // NumPy shape; () is a scalar
  std::vector<float> data;     // C order (last index fastest), product(shape) values
  uint64_t file_bytes = 0;     // size of the whole file
  uint32_t crc32 = 0;          // CRC-32 of the whole file (npy_crc32), computed while reading
};

/// Size and checksum of a written .npy file, as volume.json records them.
struct NpyFileInfo {
  uint64_t bytes = 0;
  uint32_t crc32 = 0;
};

/// CRC-32 (zlib's, ISO-HDLC polynomial: what Python's zlib.crc32 and `gzip` compute) of `bytes`,
/// continuing from `crc` (0 to start). Chosen over a stronger hash because every reader has it
/// at hand (Python's standard library, zlib in C/C++) and it runs at memory speed; it guards
/// against files that do not belong together or were cut short, not against tampering.
uint32_t npy_crc32(std::span<const char> bytes, uint32_t crc = 0);

/// The complete v1.0 header (magic through the closing '\n') for a '<f4' C-order array.
/// Throws Error{kInvalidArgument} for a negative dimension.
std::string npy_header_f32(std::span<const int64_t> shape);

/// Writes `data` (C order) as a .npy file of the given shape. Throws Error{kInvalidArgument} if
/// product(shape) != data.size(), Error{kIo} naming the file if it cannot be written. Returns
/// the file's size and CRC-32.
NpyFileInfo write_npy_f32(const std::filesystem::path& file, std::span<const float> data,
                          std::span<const int64_t> shape);

/// Reads a .npy file of float32 ('<f4', fortran_order False; versions 1.0–3.0 accepted). Checks
/// magic, version, the header dict (exactly descr, fortran_order, shape), a header of at most
/// 64 KiB and a file size of exactly header + 4·product(shape) bytes. Throws Error{kDataset}
/// naming the file and the problem otherwise.
NpyArray read_npy_f32(const std::filesystem::path& file);

}  // namespace forcefield
