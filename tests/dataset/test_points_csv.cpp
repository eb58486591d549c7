#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "dataset/points_csv.h"
#include "temp_dir.h"

namespace forcefield {
namespace {

using test::error_message;
using test::TempDir;
using test::write_text;

/// The name parse_points_csv reports for in-memory text.
const std::filesystem::path kName = "points.csv";

/// Expects the text to be refused with kDataset, the message naming the file and `line N` (0: no line).
std::string expect_refused(const std::string& text, size_t line, const std::string& also = "") {
  const std::string msg = error_message([&] { parse_points_csv(text, kName); }, ErrorCode::kDataset);
  EXPECT_HAS_SUBSTR(msg, kName.string());
  if (line > 0) {
    EXPECT_HAS_SUBSTR(msg, "line " + std::to_string(line) + ":");
  }
  EXPECT_HAS_SUBSTR(msg, also);
  return msg;
}

TEST(PointsCsv, HeaderIsRecognisedOnlyByItsNames) {
  for (const char* header : {"x,y,z", "X,Y,Z", " x , y ,\tz ", "x,Y,z\r"}) {
    const auto p = parse_points_csv(std::string(header) + "\n1,2,3\n", kName);
    ASSERT_EQ(p.size(), 1u) << header;
    EXPECT_EQ(p[0], Eigen::Vector3d(1, 2, 3)) << header;
  }
  // Not the names x,y,z: the first line is data, so it is an error, never dropped.
  expect_refused("a,b,c\n1,2,3\n", 1, "header line must be exactly x,y,z");
  expect_refused("x,y\n1,2,3\n", 1, "got 2");
  expect_refused("x,y,z,w\n1,2,3\n", 1, "got 4");
  expect_refused("px,py,pz\n1,2,3\n", 1, "'px'");
  // A header is only the first line.
  expect_refused("x,y,z\n1,2,3\nx,y,z\n", 3, "'x'");
}

TEST(PointsCsv, FirstRowWithAnEmptyFieldIsAnErrorNotAHeader) {
  expect_refused("1,,3\n4,5,6\n", 1, "y (field 2) is empty");
  expect_refused(",2,3\n", 1, "x (field 1) is empty");
  expect_refused("x,y,z\n1,2,\n", 2, "z (field 3) is empty");
}

TEST(PointsCsv, ByteOrderMarkIsSkippedAndTheFirstRowKept) {
  const auto data = parse_points_csv(
      "\xEF\xBB\xBF"
      "0.5,-1,2\n3,4,5\n",
      kName);
  ASSERT_EQ(data.size(), 2u);
  EXPECT_EQ(data[0], Eigen::Vector3d(0.5, -1, 2));
  const auto header = parse_points_csv("\xEF\xBB\xBFx,y,z\r\n7,8,9\r\n", kName);
  ASSERT_EQ(header.size(), 1u);
  EXPECT_EQ(header[0], Eigen::Vector3d(7, 8, 9));
  // Only at the very start.
  expect_refused(
      "1,2,3\n\xEF\xBB\xBF"
      "4,5,6\n",
      2, "x '\\xef\\xbb\\xbf4'");
}

TEST(PointsCsv, ZeroPointsIsAnError) {
  expect_refused("", 0, "the file is empty");
  expect_refused("\n  \r\n# only a comment\n", 0, "the file is empty");
  expect_refused("x,y,z\n", 0, "only a header");
  expect_refused("\xEF\xBB\xBFx,y,z\r\n# nothing\n", 0, "only a header");
}

TEST(PointsCsv, EveryFieldIsOneFiniteNumber) {
  expect_refused("1,2,3,4\n", 1, "got 4");
  expect_refused("1,2\n", 1, "got 2");
  expect_refused("1 2 3\n", 1, "got 1");
  expect_refused("1,2,3x\n", 1, "has 'x' after the number");
  expect_refused("1,2,3 # note\n", 1, "after the number");
  expect_refused("1,2.5.1,3\n", 1, "y '2.5.1'");
  expect_refused("nan,2,3\n", 1, "not finite");
  expect_refused("1,inf,3\n", 1, "not finite");
  expect_refused("1,2,-infinity\n", 1, "not finite");
  expect_refused("1e400,2,3\n", 1, "out of the range");
  expect_refused("0x10,2,3\n", 1, "after the number");
  expect_refused("one,2,3\n", 1, "not a number");
  expect_refused("++1,2,3\n", 1, "not a number");
  expect_refused("+-1,2,3\n", 1, "not a number");
  expect_refused("1;2;3\n", 1, "got 1");
  // Accepted spellings: a leading '+', exponents, blanks around the field, "5." and ".5".
  const auto p = parse_points_csv("+1.5, 2e-3 ,\t-.5\t\n5.,0,-0\n", kName);
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p[0], Eigen::Vector3d(1.5, 2e-3, -0.5));
  EXPECT_EQ(p[1], Eigen::Vector3d(5, 0, 0));
  EXPECT_TRUE(std::signbit(p[1].z()));
}

TEST(PointsCsv, AtMostKMaxControlPoints) {
  std::string text = "x,y,z\n";
  for (size_t i = 0; i < kMaxControlPoints; ++i) text += std::to_string(i) + ",0,0\n";
  EXPECT_EQ(parse_points_csv(text, kName).size(), kMaxControlPoints);
  text += "1,1,1\n";
  expect_refused(text, kMaxControlPoints + 2, "more than " + std::to_string(kMaxControlPoints));
}

TEST(PointsCsv, FilesThatAreNotCsvAreNamed) {
  TempDir dir;
  EXPECT_HAS_SUBSTR(error_message([&] { read_points_csv(dir / "absent.csv"); }, ErrorCode::kDataset),
                    (dir / "absent.csv").string() + ": file not found");
  std::filesystem::create_directories(dir / "folder.csv");
  EXPECT_HAS_SUBSTR(error_message([&] { read_points_csv(dir / "folder.csv"); }, ErrorCode::kDataset),
                    (dir / "folder.csv").string() + ": is a directory");
  write_text(dir / "empty.csv", "");
  EXPECT_HAS_SUBSTR(error_message([&] { read_points_csv(dir / "empty.csv"); }, ErrorCode::kDataset),
                    (dir / "empty.csv").string() + ": no control points");
  // Larger than any control-point file: refused by its size, before it is read (sparse file).
  write_text(dir / "huge.csv", "");
  std::filesystem::resize_file(dir / "huge.csv", kMaxPointsCsvBytes + 1);
  EXPECT_HAS_SUBSTR(error_message([&] { read_points_csv(dir / "huge.csv"); }, ErrorCode::kDataset),
                    std::to_string(kMaxPointsCsvBytes + 1) + " bytes");
  write_text(dir / "ok.csv", "x,y,z\n0.25,-0.5,1\n");
  const auto p = read_points_csv(dir / "ok.csv");
  ASSERT_EQ(p.size(), 1u);
  EXPECT_EQ(p[0], Eigen::Vector3d(0.25, -0.5, 1));
}

// --- Property test over generated files ---------------------------------------------------------

/// Fixed seed: every run checks the same files.
constexpr uint64_t kPropertySeed = 0x5eed'c5f0'2026'0013;
constexpr int kGeneratedFiles = 400;

/// A generated file: its text, the points it holds and the 1-based line of each point.
struct Generated {
  std::string text;
  std::vector<Eigen::Vector3d> points;
  std::vector<size_t> lines;
};

class CsvGenerator {
 public:
  explicit CsvGenerator(uint64_t seed) : rng_(seed) {}

  /// A finite double of any magnitude a normal double has, or a short decimal, or ±0.
  double value() {
    switch (pick(4)) {
      case 0: return std::uniform_real_distribution<double>(-2.0, 2.0)(rng_);
      case 1: return static_cast<double>(std::uniform_int_distribution<int>(-1000, 1000)(rng_)) / 8.0;
      case 2: return pick(2) ? 0.0 : -0.0;
      default: {
        // Random bits with the exponent of a normal double (no subnormals, inf or NaN).
        uint64_t bits = rng_();
        const uint64_t exponent = std::uniform_int_distribution<uint64_t>(1, 2046)(rng_);
        bits = (bits & ~(uint64_t{0x7ff} << 52)) | (exponent << 52);
        return std::bit_cast<double>(bits);
      }
    }
  }

  /// The value as a round-trip decimal: shortest (to_chars) or %.17g, maybe with a '+'.
  std::string print(double v) {
    std::string s;
    if (pick(2)) {
      char buf[64];
      const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
      EXPECT_EQ(ec, std::errc());
      s.assign(buf, end);
    } else {
      char buf[64];
      std::snprintf(buf, sizeof buf, "%.17g", v);
      s = buf;
    }
    if (!std::signbit(v) && pick(4) == 0) s = "+" + s;
    return s;
  }

  std::string blanks() {
    static const char* kBlanks[] = {"", "", "", " ", "  ", "\t", " \t"};
    return kBlanks[pick(7)];
  }

  std::string line_end() { return pick(3) == 0 ? "\r\n" : "\n"; }

  Generated file(size_t max_points) {
    Generated g;
    size_t line = 0;
    if (pick(4) == 0) g.text += "\xEF\xBB\xBF";
    auto add_line = [&](const std::string& content) {
      g.text += content + line_end();
      ++line;
    };
    auto maybe_filler = [&] {
      if (pick(8) == 0) add_line(pick(2) ? "# comment, 1,2,3" : blanks());
    };
    maybe_filler();
    if (pick(2)) {
      const char* names[2][3] = {{"x", "y", "z"}, {"X", "Y", "Z"}};
      std::string header;
      for (int a = 0; a < 3; ++a) header += (a ? "," : "") + blanks() + names[pick(2)][a] + blanks();
      add_line(header);
    }
    const size_t n = std::uniform_int_distribution<size_t>(1, max_points)(rng_);
    for (size_t i = 0; i < n; ++i) {
      maybe_filler();
      const Eigen::Vector3d p(value(), value(), value());
      add_line(blanks() + print(p.x()) + blanks() + "," + blanks() + print(p.y()) + blanks() + "," + blanks() +
               print(p.z()) + blanks());
      g.points.push_back(p);
      g.lines.push_back(line);
    }
    maybe_filler();
    if (pick(4) == 0 && !g.text.empty()) {  // no line end after the last line
      g.text.pop_back();
      if (g.text.back() == '\r') g.text.pop_back();
    }
    return g;
  }

  size_t pick(size_t n) { return std::uniform_int_distribution<size_t>(0, n - 1)(rng_); }

 private:
  std::mt19937_64 rng_;
};

/// Bitwise equality: -0 and +0 differ, as a silent change would.
bool same_bits(double a, double b) { return std::bit_cast<uint64_t>(a) == std::bit_cast<uint64_t>(b); }

TEST(PointsCsvProperty, ValidFilesRoundTripExactly) {
  CsvGenerator gen(kPropertySeed);
  for (int f = 0; f < kGeneratedFiles; ++f) {
    const Generated g = gen.file(f % 50 == 0 ? kMaxControlPoints : 40);
    std::vector<Eigen::Vector3d> read;
    ASSERT_NO_THROW(read = parse_points_csv(g.text, kName)) << "file " << f << ":\n" << g.text;
    ASSERT_EQ(read.size(), g.points.size()) << "file " << f << ":\n" << g.text;
    for (size_t i = 0; i < read.size(); ++i) {
      for (int a = 0; a < 3; ++a) {
        ASSERT_TRUE(same_bits(read[i][a], g.points[i][a])) << "file " << f << ", point " << i << ", axis " << a
                                                           << ": read " << read[i][a] << ", wrote " << g.points[i][a];
      }
    }
  }
}

/// One way to break a valid data line; each must be refused at that line.
std::string mutate(const std::string& line, size_t kind, CsvGenerator& gen) {
  std::string content = line;
  const bool crlf = content.ends_with("\r\n");
  content.erase(content.size() - (crlf ? 2 : 1));
  const std::string end = crlf ? "\r\n" : "\n";
  // Field boundaries of the unmutated line.
  std::vector<size_t> commas;
  for (size_t i = 0; i < content.size(); ++i) {
    if (content[i] == ',') commas.push_back(i);
  }
  const size_t field = gen.pick(3);
  const size_t begin = field == 0 ? 0 : commas[field - 1] + 1;
  const size_t stop = field == 2 ? content.size() : commas[field];
  static const char* kNotNumbers[] = {"nan", "NaN", "inf", "-inf", "infinity", "abc", "1.2.3", "--1", "0x1p3", "1e999"};
  static const char* kGarbage[] = {"x", " x", "#", ";", "e", " 1", "%", "\xEF\xBB\xBF"};
  switch (kind) {
    case 0: content.replace(begin, stop - begin, gen.blanks()); break;               // empty field
    case 1: content += "," + gen.print(gen.value()); break;                          // extra field
    case 2: content.insert(stop, kGarbage[gen.pick(8)]); break;                      // trailing garbage
    case 3: content.replace(begin, stop - begin, kNotNumbers[gen.pick(10)]); break;  // not a finite number
    default: content.erase(field == 0 ? 0 : commas[field - 1], field == 0 ? commas[0] + 1 : stop - commas[field - 1]);
  }
  return content + end;
}

TEST(PointsCsvProperty, MutatedFilesAreRefusedAtTheMutatedLine) {
  CsvGenerator gen(kPropertySeed + 1);
  constexpr size_t kMutationKinds = 5;  // empty field, extra field, trailing garbage, non-number, missing field
  for (int f = 0; f < kGeneratedFiles; ++f) {
    Generated g = gen.file(20);
    if (g.text.back() != '\n') g.text += "\n";  // every line ends, so lines can be replaced whole
    // Split into lines (with their ends) and break one data line.
    std::vector<std::string> lines;
    for (size_t start = 0; start < g.text.size();) {
      const size_t nl = g.text.find('\n', start);
      lines.push_back(g.text.substr(start, nl + 1 - start));
      start = nl + 1;
    }
    const size_t victim = gen.pick(g.lines.size());
    const size_t line_no = g.lines[victim];
    const size_t kind = static_cast<size_t>(f) % kMutationKinds;
    std::string& target = lines[line_no - 1];
    const bool bom = line_no == 1 && target.starts_with("\xEF\xBB\xBF");
    if (bom) target.erase(0, 3);
    target = (bom ? "\xEF\xBB\xBF" : "") + mutate(target, kind, gen);
    std::string text;
    for (const std::string& l : lines) text += l;
    SCOPED_TRACE("file " + std::to_string(f) + ", mutation " + std::to_string(kind) + " on line " +
                 std::to_string(line_no) + ":\n" + text);
    expect_refused(text, line_no);
  }
}

TEST(PointsCsvProperty, OnePointTooManyIsRefused) {
  CsvGenerator gen(kPropertySeed + 2);
  for (int f = 0; f < 8; ++f) {
    Generated g = gen.file(1);
    if (g.text.back() != '\n') g.text += "\n";
    size_t line = static_cast<size_t>(std::count(g.text.begin(), g.text.end(), '\n'));  // lines so far
    std::string text = g.text;
    for (size_t i = g.points.size(); i < kMaxControlPoints + 1; ++i) {
      text += gen.print(gen.value()) + "," + gen.print(gen.value()) + "," + gen.print(gen.value()) + gen.line_end();
      ++line;
    }
    expect_refused(text, line, "more than " + std::to_string(kMaxControlPoints));
  }
}

}  // namespace
}  // namespace forcefield
