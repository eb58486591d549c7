#include "dataset/npy.h"

#include <bit>
#include <cctype>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <system_error>

#include <zlib.h>

#include "dataset/io_detail.h"
#include "forcefield/error.h"

namespace forcefield {

namespace fs = std::filesystem;
static_assert(std::endian::native == std::endian::little, "npy I/O writes host floats as '<f4'");

namespace {

constexpr char kMagic[] = "\x93NUMPY";  // 6 bytes + NUL
constexpr size_t kMagicLen = 6;
constexpr size_t kMaxHeaderLen = 64 * 1024;

/// product(shape), or nullopt if a dimension is negative or the product overflows int64.
std::optional<int64_t> element_count(std::span<const int64_t> shape) {
  int64_t n = 1;
  for (const int64_t d : shape) {
    if (d < 0) return std::nullopt;
    if (d != 0 && n > std::numeric_limits<int64_t>::max() / d) return std::nullopt;
    n *= d;
  }
  return n;
}

/// Parser of the header's Python dict literal, e.g.
/// {'descr': '<f4', 'fortran_order': False, 'shape': (3, 4, 5), }
class HeaderParser {
 public:
  HeaderParser(const fs::path& file, std::string_view text) : file_(file), s_(text) {}

  std::vector<int64_t> parse() {
    std::optional<std::string> descr;
    std::optional<bool> fortran;
    std::optional<std::vector<int64_t>> shape;
    expect('{');
    while (peek() != '}') {
      const std::string key = quoted();
      expect(':');
      if (key == "descr" && !descr) {
        descr = quoted();
      } else if (key == "fortran_order" && !fortran) {
        fortran = boolean();
      } else if (key == "shape" && !shape) {
        shape = tuple();
      } else {
        fail("unexpected or repeated key '" + key + "'");
      }
      if (peek() != ',') break;
      ++pos_;
    }
    expect('}');
    while (pos_ < s_.size() && (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n')) ++pos_;
    if (pos_ != s_.size() || s_.empty() || s_.back() != '\n') {
      fail("header must end in spaces and a newline after the dict");
    }
    if (!descr || !fortran || !shape) fail("header must have the keys descr, fortran_order and shape");
    if (*descr != "<f4") fail("dtype '" + *descr + "' is not supported (only '<f4', little-endian float32)");
    if (*fortran) fail("fortran_order True is not supported (only C order)");
    return *shape;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    io_detail::fail(ErrorCode::kDataset, file_, "bad .npy header: " + what);
  }
  char peek() {
    while (pos_ < s_.size() && s_[pos_] == ' ') ++pos_;
    return pos_ < s_.size() ? s_[pos_] : '\0';
  }
  void expect(char c) {
    if (peek() != c) fail(std::string("expected '") + c + "' at offset " + std::to_string(pos_));
    ++pos_;
  }
  std::string quoted() {
    const char q = peek();
    if (q != '\'' && q != '"') fail("expected a quoted string at offset " + std::to_string(pos_));
    const size_t end = s_.find(q, pos_ + 1);
    if (end == std::string_view::npos) fail("unterminated string");
    std::string out(s_.substr(pos_ + 1, end - pos_ - 1));
    pos_ = end + 1;
    return out;
  }
  bool boolean() {
    peek();
    for (const auto& [word, value] : {std::pair{std::string_view("True"), true}, {"False", false}}) {
      if (s_.substr(pos_, word.size()) == word) {
        pos_ += word.size();
        return value;
      }
    }
    fail("fortran_order must be True or False");
  }
  std::vector<int64_t> tuple() {
    std::vector<int64_t> dims;
    expect('(');
    while (peek() != ')') {
      if (!std::isdigit(static_cast<unsigned char>(peek()))) {
        fail("shape must be a tuple of non-negative integers");
      }
      int64_t d = 0;
      while (pos_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[pos_]))) {
        const int digit = s_[pos_++] - '0';
        if (d > (std::numeric_limits<int64_t>::max() - digit) / 10) fail("shape dimension out of range");
        d = d * 10 + digit;
      }
      dims.push_back(d);
      if (peek() != ',') break;
      ++pos_;
    }
    expect(')');
    return dims;
  }

  const fs::path& file_;
  std::string_view s_;
  size_t pos_ = 0;
};

}  // namespace

uint32_t npy_crc32(std::span<const char> bytes, uint32_t crc) {
  // crc32_z takes a size_t length (zlib >= 1.2.9): a 512³ array is one call.
  return static_cast<uint32_t>(
      crc32_z(crc, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<z_size_t>(bytes.size())));
}

std::string npy_header_f32(std::span<const int64_t> shape) {
  std::string dims;
  for (const int64_t d : shape) {
    if (d < 0) throw Error(ErrorCode::kInvalidArgument, "npy: negative dimension " + std::to_string(d));
    dims += (dims.empty() ? "" : ", ") + std::to_string(d);
  }
  if (shape.size() == 1) dims += ",";
  std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (" + dims + "), }";
  const size_t unpadded = kMagicLen + 4 + dict.size() + 1;  // + '\n'
  dict.append((64 - unpadded % 64) % 64, ' ');
  dict += '\n';
  if (dict.size() > std::numeric_limits<uint16_t>::max()) {
    throw Error(ErrorCode::kInvalidArgument, "npy: header too long for format version 1.0");
  }
  const auto len = static_cast<uint16_t>(dict.size());
  std::string header(kMagic, kMagicLen);
  header += '\x01';
  header += '\x00';
  header += static_cast<char>(len & 0xff);
  header += static_cast<char>(len >> 8);
  return header + dict;
}

NpyFileInfo write_npy_f32(const fs::path& file, std::span<const float> data, std::span<const int64_t> shape) {
  const std::optional<int64_t> n = element_count(shape);
  if (!n || static_cast<uint64_t>(*n) != data.size()) {
    throw Error(ErrorCode::kInvalidArgument,
                file.string() + ": npy shape does not match the " + std::to_string(data.size()) + " values given");
  }
  const std::string header = npy_header_f32(shape);
  const std::string_view payload(reinterpret_cast<const char*>(data.data()), data.size() * sizeof(float));
  io_detail::write_file(file, {header, payload});
  return {header.size() + payload.size(), npy_crc32(payload, npy_crc32(header))};
}

NpyArray read_npy_f32(const fs::path& file) {
  auto bad = [&](const std::string& what) { io_detail::fail(ErrorCode::kDataset, file, what); };
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) bad("file not found");
  const uintmax_t size = fs::file_size(file, ec);
  if (ec) bad("cannot determine file size: " + ec.message());
  std::ifstream in(file, std::ios::binary);
  if (!in) bad("cannot open file for reading");

  unsigned char prefix[12] = {};
  auto read = [&](void* dst, uintmax_t count, const char* what) {
    in.read(static_cast<char*>(dst), static_cast<std::streamsize>(count));
    if (static_cast<uintmax_t>(in.gcount()) != count) bad(std::string("truncated file (") + what + ")");
  };
  read(prefix, 8, "magic");
  if (std::memcmp(prefix, kMagic, kMagicLen) != 0) bad("not a .npy file (bad magic)");
  const int major = prefix[6], minor = prefix[7];
  if ((major < 1 || major > 3) || minor != 0) {
    bad("unsupported .npy version " + std::to_string(major) + "." + std::to_string(minor));
  }
  const size_t len_bytes = major == 1 ? 2 : 4;
  read(prefix + 8, len_bytes, "header length");
  uint64_t header_len = 0;
  for (size_t b = 0; b < len_bytes; ++b) header_len |= uint64_t{prefix[8 + b]} << (8 * b);
  if (header_len > kMaxHeaderLen) bad("header of " + std::to_string(header_len) + " bytes exceeds 64 KiB");
  std::string header(header_len, '\0');
  read(header.data(), header_len, "header");

  NpyArray array;
  array.shape = HeaderParser(file, header).parse();
  const std::optional<int64_t> n = element_count(array.shape);
  const uintmax_t data_offset = 8 + len_bytes + header_len;
  const uintmax_t data_bytes = size - data_offset;  // size >= data_offset: the header was read
  const bool fits = n && static_cast<uint64_t>(*n) <= std::numeric_limits<uint64_t>::max() / sizeof(float);
  if (!fits || data_bytes != static_cast<uint64_t>(*n) * sizeof(float)) {
    std::string dims;
    for (const int64_t d : array.shape) dims += (dims.empty() ? "" : ", ") + std::to_string(d);
    bad("data is " + std::to_string(data_bytes) + " bytes, shape (" + dims + ") of float32 needs " +
        (fits ? std::to_string(static_cast<uint64_t>(*n) * sizeof(float)) : std::string("too many")));
  }
  array.data.resize(static_cast<size_t>(*n));
  read(array.data.data(), data_bytes, "data");
  array.file_bytes = size;
  uint32_t crc = npy_crc32({reinterpret_cast<const char*>(prefix), 8 + len_bytes});
  crc = npy_crc32(header, crc);
  array.crc32 = npy_crc32({reinterpret_cast<const char*>(array.data.data()), data_bytes}, crc);
  return array;
}

}  // namespace forcefield
