#include "dataset/points_csv.h"

#include <array>
#include <charconv>
#include <cmath>
#include <string>
#include <system_error>

#include "dataset/io_detail.h"
#include "forcefield/error.h"

namespace forcefield {

namespace fs = std::filesystem;
using io_detail::fail;
using io_detail::fail_line;

namespace {

constexpr std::string_view kUtf8Bom = "\xEF\xBB\xBF";
constexpr std::array<std::string_view, 3> kAxisNames = {"x", "y", "z"};

std::string_view trim_blanks(std::string_view s) {
  const size_t first = s.find_first_not_of(" \t");
  if (first == std::string_view::npos) return {};
  const size_t last = s.find_last_not_of(" \t");
  return s.substr(first, last - first + 1);
}

bool equals_ignoring_case(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    const auto lower = [](char c) { return (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : c; };
    if (lower(a[i]) != lower(b[i])) return false;
  }
  return true;
}

/// The fields of one line, split at every comma and trimmed of spaces and tabs.
std::vector<std::string_view> split_fields(std::string_view line) {
  std::vector<std::string_view> fields;
  for (size_t start = 0;;) {
    const size_t comma = line.find(',', start);
    fields.push_back(trim_blanks(line.substr(start, comma == std::string_view::npos ? comma : comma - start)));
    if (comma == std::string_view::npos) return fields;
    start = comma + 1;
  }
}

bool is_header(const std::vector<std::string_view>& fields) {
  if (fields.size() != kAxisNames.size()) return false;
  for (size_t a = 0; a < kAxisNames.size(); ++a) {
    if (!equals_ignoring_case(fields[a], kAxisNames[a])) return false;
  }
  return true;
}

/// One coordinate: an optional '+', then all of the field as std::from_chars reads a double,
/// finite. Returns false with `why` set otherwise.
bool parse_coordinate(std::string_view field, double& value, std::string& why) {
  std::string_view digits = field;
  if (digits.starts_with('+')) {
    digits.remove_prefix(1);
    if (digits.starts_with('+') || digits.starts_with('-')) {  // "++1", "+-1"
      why = "is not a number";
      return false;
    }
  }
  const char* end = digits.data() + digits.size();
  const auto [ptr, ec] = std::from_chars(digits.data(), end, value);
  if (ec == std::errc::result_out_of_range) {
    why = "is out of the range of a double";
    return false;
  }
  if (ec != std::errc() || ptr == digits.data()) {
    why = "is not a number";
    return false;
  }
  if (ptr != end) {
    why = "has '" + io_detail::printable(std::string_view(ptr, static_cast<size_t>(end - ptr))) + "' after the number";
    return false;
  }
  if (!std::isfinite(value)) {
    why = "is not finite";
    return false;
  }
  return true;
}

}  // namespace

std::vector<Eigen::Vector3d> parse_points_csv(std::string_view text, const fs::path& file) {
  if (text.starts_with(kUtf8Bom)) text.remove_prefix(kUtf8Bom.size());
  std::vector<Eigen::Vector3d> points;
  bool seen_content = false, header = false;
  size_t line_no = 0;
  for (size_t start = 0; start < text.size();) {
    const size_t newline = text.find('\n', start);
    std::string_view line = text.substr(start, newline == std::string_view::npos ? newline : newline - start);
    start = newline == std::string_view::npos ? text.size() : newline + 1;
    ++line_no;
    if (line.ends_with('\r')) line.remove_suffix(1);
    const std::string_view content = trim_blanks(line);
    if (content.empty() || content.front() == '#') continue;

    const std::vector<std::string_view> fields = split_fields(line);
    const bool first = !seen_content;
    seen_content = true;
    if (first && is_header(fields)) {
      header = true;
      continue;
    }
    // A first line that is neither a header nor data is most likely a misspelt header.
    const std::string hint = first ? " (a header line must be exactly x,y,z)" : "";
    if (fields.size() != 3) {
      fail_line(file, line_no, "expected 3 comma-separated values x,y,z, got " + std::to_string(fields.size()) + hint);
    }
    Eigen::Vector3d p_W_m;
    for (size_t a = 0; a < 3; ++a) {
      const std::string axis(kAxisNames[a]);
      if (fields[a].empty()) fail_line(file, line_no, axis + " (field " + std::to_string(a + 1) + ") is empty" + hint);
      std::string why;
      if (!parse_coordinate(fields[a], p_W_m[static_cast<Eigen::Index>(a)], why)) {
        fail_line(file, line_no, axis + " '" + io_detail::printable(fields[a]) + "' " + why + hint);
      }
    }
    if (points.size() >= kMaxControlPoints) {
      fail_line(file, line_no,
                "more than " + std::to_string(kMaxControlPoints) + " control points (kMaxControlPoints, the force " +
                    "query's limit)");
    }
    points.push_back(p_W_m);
  }
  if (points.empty()) {
    fail(ErrorCode::kDataset, file,
         header ? "no control points: the file has only a header"
                : "no control points: the file is empty (or has only blank and '#' comment lines)");
  }
  return points;
}

std::vector<Eigen::Vector3d> read_points_csv(const fs::path& file) {
  return parse_points_csv(io_detail::read_text_file(file, kMaxPointsCsvBytes), file);
}

}  // namespace forcefield
