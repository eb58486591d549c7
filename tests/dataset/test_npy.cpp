#include <gtest/gtest.h>

#include <cstring>

#include "dataset/npy.h"
#include "temp_dir.h"

namespace forcefield {
namespace {

using test::error_message;
using test::read_bytes;
using test::TempDir;
using test::write_text;

std::vector<float> ramp(size_t n) {
  std::vector<float> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = static_cast<float>(i) * 0.5f - 3.0f;
  return v;
}

TEST(Npy, RoundTripsThreeDimensionalFloat32) {
  TempDir dir;
  const std::vector<float> data = ramp(24);
  const std::vector<int64_t> shape = {2, 3, 4};
  write_npy_f32(dir / "a.npy", data, shape);
  const NpyArray a = read_npy_f32(dir / "a.npy");
  EXPECT_EQ(a.shape, shape);
  EXPECT_EQ(a.data, data);

  write_npy_f32(dir / "scalar.npy", std::vector<float>{42.0f}, std::vector<int64_t>{});
  EXPECT_TRUE(read_npy_f32(dir / "scalar.npy").shape.empty());
  write_npy_f32(dir / "empty.npy", std::vector<float>{}, std::vector<int64_t>{0, 5});
  EXPECT_EQ(read_npy_f32(dir / "empty.npy").shape, (std::vector<int64_t>{0, 5}));
}

TEST(Npy, HeaderIsByteExact) {
  TempDir dir;
  write_npy_f32(dir / "a.npy", ramp(24), std::vector<int64_t>{2, 3, 4});
  const std::string bytes = read_bytes(dir / "a.npy");
  // magic, version 1.0, header length 118 = 0x76 little-endian
  ASSERT_GE(bytes.size(), 10u);
  EXPECT_EQ(bytes.substr(0, 10), std::string("\x93NUMPY\x01\x00\x76\x00", 10));
  const size_t header_len = static_cast<unsigned char>(bytes[8]) | static_cast<unsigned char>(bytes[9]) << 8;
  EXPECT_EQ((10 + header_len) % 64, 0u);
  const std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3, 4), }";
  EXPECT_EQ(bytes.substr(10, header_len), dict + std::string(55, ' ') + "\n");
  ASSERT_EQ(bytes.size(), 128u + 24 * 4);
  float second = 0;
  std::memcpy(&second, bytes.data() + 128 + 4, 4);
  EXPECT_EQ(second, -2.5f);

  // A 1-D shape is written as a one-element tuple "(5,)".
  EXPECT_EQ(npy_header_f32(std::vector<int64_t>{5}).substr(10),
            "{'descr': '<f4', 'fortran_order': False, 'shape': (5,), }" + std::string(60, ' ') + "\n");
}

TEST(Npy, ReadsForeignButValidHeaders) {
  TempDir dir;
  // Different key order, double quotes, no trailing comma, v2.0 with a 4-byte length, no alignment.
  const std::string dict = "{\"shape\": (2,3), 'fortran_order': False, 'descr': '<f4'}  \n";
  std::string bytes = std::string("\x93NUMPY\x02\x00", 8);
  const auto len = static_cast<uint32_t>(dict.size());
  for (int b = 0; b < 4; ++b) bytes += static_cast<char>((len >> (8 * b)) & 0xff);
  const std::vector<float> data = ramp(6);
  bytes += dict + std::string(reinterpret_cast<const char*>(data.data()), 24);
  write_text(dir / "v2.npy", bytes);
  const NpyArray a = read_npy_f32(dir / "v2.npy");
  EXPECT_EQ(a.shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ(a.data, data);
}

/// A v1.0 file with the given dict (padded like numpy) followed by `data_bytes` zero bytes.
std::string npy_with_dict(const std::string& dict, size_t data_bytes) {
  std::string h = dict;
  h.append((64 - (10 + h.size() + 1) % 64) % 64, ' ');
  h += '\n';
  std::string out("\x93NUMPY\x01\x00", 8);
  out += static_cast<char>(h.size() & 0xff);
  out += static_cast<char>(h.size() >> 8);
  return out + h + std::string(data_bytes, '\0');
}

TEST(Npy, RejectsMalformedFilesNamingThem) {
  TempDir dir;
  const auto expect_reject = [&](const std::string& name, const std::string& bytes, const std::string& why) {
    write_text(dir / name, bytes);
    const std::string msg = error_message([&] { read_npy_f32(dir / name); }, ErrorCode::kDataset);
    EXPECT_HAS_SUBSTR(msg, (dir / name).string());
    EXPECT_HAS_SUBSTR(msg, why);
  };
  write_npy_f32(dir / "good.npy", ramp(24), std::vector<int64_t>{2, 3, 4});
  const std::string good = read_bytes(dir / "good.npy");

  expect_reject("truncated_data.npy", good.substr(0, good.size() - 3), "data is 93 bytes");
  expect_reject("extra_data.npy", good + "x", "data is 97 bytes");
  expect_reject("truncated_header.npy", good.substr(0, 40), "truncated file (header)");
  expect_reject("tiny.npy", good.substr(0, 5), "truncated file (magic)");
  expect_reject("magic.npy", "\x93NUMPZ" + good.substr(6), "bad magic");
  std::string v9 = good;
  v9[6] = 9;
  expect_reject("version.npy", v9, "unsupported .npy version 9.0");
  const std::string f4 = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3, 4), }";
  expect_reject("f8.npy", npy_with_dict("{'descr': '<f8', 'fortran_order': False, 'shape': (2, 3, 4), }", 192),
                "dtype '<f8'");
  expect_reject("bigendian.npy", npy_with_dict("{'descr': '>f4', 'fortran_order': False, 'shape': (2, 3, 4), }", 96),
                "dtype '>f4'");
  expect_reject("fortran.npy", npy_with_dict("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 3, 4), }", 96),
                "fortran_order True");
  expect_reject("noshape.npy", npy_with_dict("{'descr': '<f4', 'fortran_order': False, }", 4), "shape");
  expect_reject("extra_key.npy", npy_with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': (), 'x': 1}", 4),
                "'x'");
  expect_reject("negative.npy", npy_with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': (-2,), }", 0),
                "non-negative");
  expect_reject("huge.npy",
                npy_with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999, 99999999999), }", 0),
                "needs too many");
  expect_reject("no_newline.npy", good.substr(0, 127) + " " + good.substr(128), "newline");
  // v2.0 header length field of 70000 bytes: over the 64 KiB limit, refused before reading it.
  expect_reject("long_header.npy", std::string("\x93NUMPY\x02\x00\x70\x11\x01\x00", 12) + f4, "exceeds 64 KiB");

  EXPECT_HAS_SUBSTR(error_message([&] { read_npy_f32(dir / "absent.npy"); }, ErrorCode::kDataset), "absent.npy");
}

TEST(Npy, WriterRejectsShapeMismatchAndUnwritablePath) {
  TempDir dir;
  error_message(
      [&] {
        write_npy_f32(dir / "a.npy", ramp(5), std::vector<int64_t>{2, 3});
      },
      ErrorCode::kInvalidArgument);
  error_message([&] { write_npy_f32(dir / "a.npy", ramp(0), std::vector<int64_t>{-1}); }, ErrorCode::kInvalidArgument);
  const std::string msg =
      error_message([&] { write_npy_f32(dir / "no_dir" / "a.npy", ramp(6), std::vector<int64_t>{6}); }, ErrorCode::kIo);
  EXPECT_HAS_SUBSTR(msg, "a.npy");
}

}  // namespace
}  // namespace forcefield
