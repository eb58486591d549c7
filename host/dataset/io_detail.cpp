#include "dataset/io_detail.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <system_error>

namespace forcefield::io_detail {

namespace fs = std::filesystem;

void fail(ErrorCode code, const fs::path& file, const std::string& what) {
  throw Error(code, file.string() + ": " + what);
}

void fail_line(const fs::path& file, size_t line, const std::string& what) {
  throw Error(ErrorCode::kDataset, file.string() + ", line " + std::to_string(line) + ": " + what);
}

void require_regular_file(const fs::path& file) {
  std::error_code ec;
  const fs::file_status status = fs::status(file, ec);
  if (!fs::exists(status)) fail(ErrorCode::kDataset, file, "file not found");
  if (fs::is_directory(status)) fail(ErrorCode::kDataset, file, "is a directory, not a file");
  if (!fs::is_regular_file(status)) fail(ErrorCode::kDataset, file, "is not a regular file");
}

std::string read_text_file(const fs::path& file, size_t max_bytes) {
  require_regular_file(file);
  std::error_code ec;
  const uintmax_t size = fs::file_size(file, ec);
  if (ec) fail(ErrorCode::kDataset, file, "cannot read the file size: " + ec.message());
  if (size > max_bytes) {
    fail(ErrorCode::kDataset, file,
         "is " + std::to_string(size) + " bytes, more than the " + std::to_string(max_bytes) +
             " bytes accepted for this kind of file");
  }
  std::ifstream in(file, std::ios::binary);
  if (!in) fail(ErrorCode::kDataset, file, "cannot open file for reading");
  std::string text(static_cast<size_t>(size), '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  if (in.bad() || static_cast<uintmax_t>(in.gcount()) != size) fail(ErrorCode::kDataset, file, "read error");
  return text;
}

std::string printable(std::string_view text) {
  constexpr size_t kMaxShown = 40;
  std::string out;
  for (size_t i = 0; i < text.size() && i < kMaxShown; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c < 0x20 || c >= 0x7f) {
      static constexpr char kHex[] = "0123456789abcdef";
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 15];
    } else {
      out += static_cast<char>(c);
    }
  }
  if (text.size() > kMaxShown) out += "...";
  return out;
}

std::string json_error_text(const nlohmann::json::exception& e) {
  std::string text = e.what();
  if (text.starts_with("[json.exception.")) {
    const size_t close = text.find("] ");
    if (close != std::string::npos) text.erase(0, close + 2);
  }
  return text;
}

std::vector<TextLine> read_lines(const fs::path& file) {
  require_regular_file(file);
  std::ifstream in(file, std::ios::binary);
  if (!in) fail(ErrorCode::kDataset, file, "cannot open file for reading");
  std::vector<TextLine> lines;
  std::string text;
  for (size_t line = 1; std::getline(in, text); ++line) {
    if (line == 1 && text.starts_with("\xEF\xBB\xBF")) text.erase(0, 3);
    if (text.ends_with('\r')) text.pop_back();
    const size_t first = text.find_first_not_of(" \t\r");
    if (first == std::string::npos || text[first] == '#') continue;
    lines.push_back({line, std::move(text)});
  }
  if (in.bad()) fail(ErrorCode::kDataset, file, "read error");
  return lines;
}

std::vector<TableRow> read_table(const fs::path& file) {
  std::vector<TableRow> rows;
  for (TextLine& line : read_lines(file)) {
    TableRow row{line.line, {}};
    std::string field;
    for (const char c : line.text) {
      if (c == ' ' || c == '\t' || c == ',' || c == '\r') {
        if (!field.empty()) row.fields.push_back(std::move(field));
        field.clear();
      } else {
        field.push_back(c);
      }
    }
    if (!field.empty()) row.fields.push_back(std::move(field));
    if (!row.fields.empty()) rows.push_back(std::move(row));  // a line of only separators is blank
  }
  return rows;
}

double parse_double(const std::string& field, const fs::path& file, size_t line, const char* what) {
  double value = 0;
  const char* end = field.data() + field.size();
  const auto [ptr, ec] = std::from_chars(field.data(), end, value);
  if (ec != std::errc() || ptr != end || !std::isfinite(value)) {
    fail_line(file, line, std::string(what) + " '" + field + "' is not a finite number");
  }
  return value;
}

nlohmann::json read_json_object(const fs::path& file) {
  require_regular_file(file);
  std::ifstream in(file);
  if (!in) fail(ErrorCode::kDataset, file, "cannot open file for reading");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    fail(ErrorCode::kDataset, file, "invalid JSON: " + json_error_text(e));
  }
  if (!j.is_object()) fail(ErrorCode::kDataset, file, "top level must be a JSON object");
  return j;
}

static const nlohmann::json& member(const nlohmann::json& obj, const char* key, const fs::path& file) {
  const auto it = obj.find(key);
  if (it == obj.end()) fail(ErrorCode::kDataset, file, std::string("missing key '") + key + "'");
  return *it;
}

double json_number(const nlohmann::json& obj, const char* key, const fs::path& file) {
  const nlohmann::json& v = member(obj, key, file);
  if (!v.is_number()) fail(ErrorCode::kDataset, file, std::string("key '") + key + "' must be a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) fail(ErrorCode::kDataset, file, std::string("key '") + key + "' must be finite");
  return d;
}

int64_t json_integer(const nlohmann::json& obj, const char* key, const fs::path& file) {
  const nlohmann::json& v = member(obj, key, file);
  if (v.is_number_unsigned() && v.get<uint64_t>() > static_cast<uint64_t>(INT64_MAX)) {
    fail(ErrorCode::kDataset, file, std::string("key '") + key + "' is out of range");
  }
  if (!v.is_number_integer()) {
    fail(ErrorCode::kDataset, file, std::string("key '") + key + "' must be an integer");
  }
  return v.get<int64_t>();
}

void json_reject_unknown_keys(const nlohmann::json& obj, const std::vector<std::string_view>& allowed,
                              const fs::path& file) {
  for (const auto& [key, value] : obj.items()) {
    bool known = false;
    for (const std::string_view a : allowed) known = known || a == key;
    if (!known) {
      std::string list;
      for (const std::string_view a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
      fail(ErrorCode::kDataset, file, "unknown key '" + key + "' (allowed: " + list + ")");
    }
  }
}

void create_directories(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) {
    fail(ErrorCode::kIo, dir, "cannot create directory" + (ec ? ": " + ec.message() : std::string()));
  }
}

void write_file(const fs::path& file, std::initializer_list<std::string_view> parts) {
  // POSIX calls rather than an ofstream, so that the message says why a write failed (a full disk,
  // a file-size limit: "File too large") and a failure of the final flush is not lost.
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail(ErrorCode::kIo, file, std::string("cannot open file for writing: ") + std::strerror(errno));
  for (const std::string_view bytes : parts) {
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const int e = n < 0 ? errno : ENOSPC;
        ::close(fd);
        fail(ErrorCode::kIo, file, std::string("write failed: ") + std::strerror(e));
      }
      done += static_cast<size_t>(n);
    }
  }
  if (::close(fd) != 0) fail(ErrorCode::kIo, file, std::string("write failed: ") + std::strerror(errno));
}

}  // namespace forcefield::io_detail
