// Property tests of the command line's strict option parsing (host/cli/option_types.h) over
// generated inputs, fixed seed: every valid value round-trips (what is parsed equals what was
// written, bit for bit for reals), every mutation of a valid value into an invalid one (overflow,
// trailing garbage, hex, octal, leading '+', exponent in an integer, NaN/inf, extra or missing
// list elements, empty values) is rejected with a message that names the option, and a rejected
// value leaves the option's target unchanged.
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "cli/option_types.h"
#include "forcefield/error.h"

namespace forcefield::cli {
namespace {

constexpr uint64_t kSeed = 20260413;  // fixed: the generated cases are the same on every run
constexpr int kCases = 2000;          // generated values per property

// The message of the Error that `f` throws ("" when it throws none or another type).
template <typename F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    return e.what();
  } catch (...) {
    return "<other exception>";
  }
  return "";
}

// Expects `f` to throw Error{kInvalidArgument} whose message starts with `option`.
template <typename F>
void expect_rejected(const std::string& option, const std::string& input, F&& f) {
  const std::string message = error_of(f);
  EXPECT_FALSE(message.empty()) << option << " accepted '" << input << "'";
  EXPECT_EQ(message.rfind(option, 0), 0u)
      << "message of '" << input << "' does not start with " << option << ": " << message;
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// A random int64 in [lo, hi], half the time near a bound (where off-by-one errors live).
int64_t random_int(std::mt19937_64& rng, int64_t lo, int64_t hi) {
  std::uniform_int_distribution<int64_t> any(lo, hi);
  switch (rng() % 4) {
    case 0: return std::min(hi, lo + static_cast<int64_t>(rng() % 3));
    case 1: return std::max(lo, hi - static_cast<int64_t>(rng() % 3));
    default: return any(rng);
  }
}

// A random finite double of any magnitude and sign (random exponent, random mantissa).
double random_real(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> mantissa(1.0, 2.0);
  std::uniform_int_distribution<int> exponent(-300, 300);
  const double v = std::ldexp(mantissa(rng), exponent(rng));
  return rng() % 2 ? v : -v;
}

std::string join(const std::vector<std::string>& parts) {
  std::string out;
  for (size_t i = 0; i < parts.size(); ++i) out += (i ? "," : "") + parts[i];
  return out;
}

const std::vector<IntRange> kIntRanges = {
    IntRange{},                      // any int64
    IntRange{1, kMaxVoxelsPerAxis},  // --resolution
    IntRange{1, kMaxCount},          // --max-frames
    IntRange{3, 15, true},           // --n
    IntRange{0, 2},                  // --opening
    IntRange{-1000, 1000},           // negative values
};

TEST(OptionTypes, ValidIntegersRoundTrip) {
  std::mt19937_64 rng(kSeed);
  for (const IntRange& range : kIntRanges) {
    for (int i = 0; i < kCases; ++i) {
      int64_t v = random_int(rng, range.min, range.max);
      if (range.odd_only && v % 2 == 0) v += v < range.max ? 1 : -1;
      const std::string text = std::to_string(v);
      EXPECT_EQ(parse_int("--x", text, range), v) << text;
    }
  }
}

TEST(OptionTypes, MutatedIntegersAreRejected) {
  std::mt19937_64 rng(kSeed + 1);
  const std::vector<std::string> suffixes = {"x", "xyz", " ", ".0", ".5", "e3", "e0", "k", ",", "0x", "\t", "-"};
  for (const IntRange& range : kIntRanges) {
    for (int i = 0; i < kCases / 4; ++i) {
      const int64_t v = random_int(rng, range.min, range.max);
      const std::string text = std::to_string(v);
      const auto rejected = [&](const std::string& bad) {
        expect_rejected("--x", bad, [&] { parse_int("--x", bad, range); });
      };
      rejected(text + suffixes[rng() % suffixes.size()]);
      rejected(" " + text);
      rejected("+" + text);
      if (v >= 0) rejected("0x" + text);             // hex prefix
      if (v > 0) rejected("0" + text);               // octal-looking leading zero
      rejected(text + "0000000000000000000");        // overflow of int64 (or of the range)
      const std::string nines(20 + rng() % 5, '9');  // beyond int64 either way
      rejected(nines);
      rejected(std::string("-").append(nines));
    }
    if (range.max < std::numeric_limits<int64_t>::max()) {
      expect_rejected("--x", "max+1", [&] { parse_int("--x", std::to_string(range.max + 1), range); });
    }
    if (range.min > std::numeric_limits<int64_t>::min()) {
      expect_rejected("--x", "min-1", [&] { parse_int("--x", std::to_string(range.min - 1), range); });
    }
  }
  for (const std::string bad : {"", "-", "0x40", "1e30", "1e3", "64.0", "nan", "inf", "4294967299x", "one", "٣"}) {
    expect_rejected("--x", bad, [&] { parse_int("--x", bad, IntRange{}); });
  }
  // The reported cases of issue 13 that used to wrap or round.
  expect_rejected("--n", "4294967299", [] { parse_int("--n", "4294967299", IntRange{3, 15, true}); });
  expect_rejected("--step", "4294967298", [] { parse_int("--step", "4294967298", IntRange{1, kMaxVoxelsPerAxis}); });
  expect_rejected("--n", "4", [] { parse_int("--n", "4", IntRange{3, 15, true}); });
  expect_rejected("--max-frames", "1e30", [] { parse_int("--max-frames", "1e30", IntRange{1, kMaxCount}); });
}

TEST(OptionTypes, ValidRealsRoundTripBitForBit) {
  std::mt19937_64 rng(kSeed + 2);
  for (int i = 0; i < kCases; ++i) {
    const double v = random_real(rng);
    const double parsed = parse_real("--x", format_real(v), RealRange::finite());
    EXPECT_TRUE(same_bits(parsed, v)) << format_real(v);
    // Also the way people write numbers: fixed notation with a few decimals.
    char fixed[64];
    std::snprintf(fixed, sizeof fixed, "%.4f", std::ldexp(v, -std::ilogb(v)));  // |x| in [1, 2)
    EXPECT_EQ(parse_real("--x", fixed, RealRange::finite()), std::strtod(fixed, nullptr)) << fixed;
  }
  EXPECT_EQ(parse_real("--x", "0", RealRange::non_negative()), 0.0);
  EXPECT_EQ(parse_real("--x", "1", RealRange::between(0.0, 1.0, true)), 1.0);
}

TEST(OptionTypes, MutatedRealsAreRejected) {
  std::mt19937_64 rng(kSeed + 3);
  const std::vector<std::string> suffixes = {"x", "xyz", " ", "m", ",", "e", "e+", "..", "f", "1xyz", "\n"};
  for (int i = 0; i < kCases; ++i) {
    const std::string text = format_real(random_real(rng));
    const auto rejected = [&](const std::string& bad) {
      expect_rejected("--x", bad, [&] { parse_real("--x", bad, RealRange::finite()); });
    };
    rejected(text + suffixes[rng() % suffixes.size()]);
    rejected(" " + text);
    rejected("+" + text);
    rejected("0x" + text);
  }
  for (const std::string bad :
       {"", "nan", "NaN", "-nan", "inf", "-inf", "infinity", "1e400", "-1e400", "0x1p3", "0x40", "1,5", "--1"}) {
    expect_rejected("--x", bad, [&] { parse_real("--x", bad, RealRange::finite()); });
  }
  // Ranges, open and closed bounds.
  expect_rejected("--x", "0", [] { parse_real("--x", "0", RealRange::positive()); });
  expect_rejected("--x", "-0.001", [] { parse_real("--x", "-0.001", RealRange::non_negative()); });
  expect_rejected("--x", "0", [] { parse_real("--x", "0", RealRange::between(0.0, 1.0, true)); });
  expect_rejected("--x", "1.0000001", [] { parse_real("--x", "1.0000001", RealRange::between(0.0, 1.0, true)); });
}

TEST(OptionTypes, ListsHaveExactlyTheirCount) {
  std::mt19937_64 rng(kSeed + 4);
  for (int i = 0; i < kCases / 4; ++i) {
    const size_t count = 1 + rng() % 7;
    std::vector<double> values;
    std::vector<std::string> parts;
    for (size_t k = 0; k < count; ++k) {
      values.push_back(random_real(rng));
      parts.push_back(format_real(values.back()));
    }
    const std::vector<double> parsed = parse_real_list("--x", join(parts), count, RealRange::finite());
    ASSERT_EQ(parsed.size(), count);
    for (size_t k = 0; k < count; ++k) EXPECT_TRUE(same_bits(parsed[k], values[k]));

    const auto rejected = [&](const std::vector<std::string>& bad_parts) {
      const std::string bad = join(bad_parts);
      expect_rejected("--x", bad, [&] { parse_real_list("--x", bad, count, RealRange::finite()); });
    };
    std::vector<std::string> extra = parts;
    extra.push_back(format_real(random_real(rng)));
    rejected(extra);  // one value too many (used to be dropped)
    if (count > 1) rejected(std::vector<std::string>(parts.begin(), parts.end() - 1));  // one too few
    std::vector<std::string> empty_element = parts;
    empty_element[rng() % count] = "";
    rejected(empty_element);
    std::vector<std::string> garbage = parts;
    garbage[rng() % count] += "xyz";
    rejected(garbage);
    std::vector<std::string> nan = parts;
    nan[rng() % count] = "nan";
    rejected(nan);
  }
  // Integer lists (--dims).
  EXPECT_EQ(parse_int_list("--dims", "32,33,34", 3, IntRange{1, kMaxVoxelsPerAxis}),
            (std::vector<int64_t>{32, 33, 34}));
  for (const std::string bad : {"32,32,32,999", "32,32", "32,,32", "32,32,32,", ",32,32,32", "32,32,0x20", "32,32,32.0",
                                "32,32,-1", "32,32,4294967328"}) {
    expect_rejected("--dims", bad, [&] { parse_int_list("--dims", bad, 3, IntRange{1, kMaxVoxelsPerAxis}); });
  }
}

TEST(OptionTypes, ChoicesAreExact) {
  const std::vector<std::string_view> schemes = {"average", "minimum", "exp"};
  for (const std::string_view s : schemes) EXPECT_EQ(parse_choice("--merge", s, schemes, "merge scheme"), s);
  for (const std::string bad : {"", "Exp", "exp ", " exp", "ex", "expp", "average,exp", "median"}) {
    expect_rejected("--merge", bad, [&] { parse_choice("--merge", bad, schemes, "merge scheme"); });
  }
  const std::vector<std::string_view> scenarios = {"reach", "packing"};
  EXPECT_EQ(parse_choice_list("--scenarios", "packing,reach", scenarios, "scenario"),
            (std::vector<std::string>{"packing", "reach"}));
  for (const std::string bad : {"", "reach,", ",reach", "reach,,packing", "reach,reach", "reach,walk"}) {
    expect_rejected("--scenarios", bad, [&] { parse_choice_list("--scenarios", bad, scenarios, "scenario"); });
  }
}

TEST(OptionTypes, DescriptionsStateTheRange) {
  EXPECT_EQ(describe(IntRange{3, 15, true}), "an odd integer in [3, 15]");
  EXPECT_EQ(describe(IntRange{1, 65536}), "an integer in [1, 65536]");
  EXPECT_EQ(describe(IntRange{}), "an integer");
  EXPECT_EQ(describe(RealRange::positive()), "a finite number > 0");
  EXPECT_EQ(describe(RealRange::non_negative()), "a finite number >= 0");
  EXPECT_EQ(describe(RealRange::between(0.0, 1.0, true)), "a number in (0, 1]");
  EXPECT_EQ(describe(RealRange::finite()), "a finite number");
}

// ---- Through CLI11: the same values, as `--name VALUE` and `--name=VALUE`.

struct Parsed {
  int64_t n = 3;
  std::optional<int64_t> frames;
  double sigma = 0.5;
  std::optional<std::vector<double>> corner;
  std::optional<std::array<int64_t, 3>> dims;
  std::string merge = "exp";
  bool mesh = false;
};

std::unique_ptr<CLI::App> make_app(Parsed& p) {
  auto app = make_command_app("test", "a test command");
  add_int(*app, "--n", p.n, IntRange{3, 15, true}, "N", "neighbourhood size");
  add_int(*app, "--frames", p.frames, IntRange{1, kMaxCount}, "N", "frames");
  add_real(*app, "--sigma", p.sigma, RealRange::positive(), "S", "sigma");
  add_real_list(*app, "--corner", p.corner, 3, RealRange::finite(), "X,Y,Z", "corner");
  add_int3(*app, "--dims", p.dims, IntRange{1, kMaxVoxelsPerAxis}, "NX,NY,NZ", "dims");
  add_choice(*app, "--merge", p.merge, {"average", "minimum", "exp"}, "merge scheme", "merge");
  add_flag(*app, "--mesh", p.mesh, "mesh");
  return app;
}

TEST(OptionTypes, CommandLineRoundTripsBothSpellings) {
  std::mt19937_64 rng(kSeed + 5);
  for (int i = 0; i < kCases / 10; ++i) {
    const int64_t n = 3 + 2 * static_cast<int64_t>(rng() % 7);
    const int64_t frames = random_int(rng, 1, kMaxCount);
    const double sigma = std::abs(random_real(rng));
    const std::vector<double> corner = {random_real(rng), random_real(rng), random_real(rng)};
    const bool equals = rng() % 2;
    const auto arg = [&](const std::string& name, const std::string& value) {
      return equals ? std::vector<std::string>{name + "=" + value} : std::vector<std::string>{name, value};
    };
    std::vector<std::string> args;
    for (auto part :
         {arg("--n", std::to_string(n)), arg("--frames", std::to_string(frames)), arg("--sigma", format_real(sigma)),
          arg("--corner", format_real(corner[0]) + "," + format_real(corner[1]) + "," + format_real(corner[2])),
          arg("--dims", "1,2,65536"), arg("--merge", "average"), std::vector<std::string>{"--mesh"}}) {
      args.insert(args.end(), part.begin(), part.end());
    }
    Parsed p;
    auto app = make_app(p);
    ASSERT_TRUE(parse_command_line(*app, args));
    EXPECT_EQ(p.n, n);
    EXPECT_EQ(p.frames, frames);
    EXPECT_TRUE(same_bits(p.sigma, sigma));
    ASSERT_TRUE(p.corner.has_value());
    for (size_t k = 0; k < 3; ++k) EXPECT_TRUE(same_bits((*p.corner)[k], corner[k]));
    EXPECT_EQ(p.dims, (std::array<int64_t, 3>{1, 2, 65536}));
    EXPECT_EQ(p.merge, "average");
    EXPECT_TRUE(p.mesh);
  }
  Parsed defaults;
  auto app = make_app(defaults);
  ASSERT_TRUE(parse_command_line(*app, {}));
  EXPECT_EQ(defaults.n, 3);
  EXPECT_FALSE(defaults.frames.has_value());
  EXPECT_FALSE(defaults.corner.has_value());
  EXPECT_EQ(defaults.merge, "exp");
  EXPECT_FALSE(defaults.mesh);
}

TEST(OptionTypes, CommandLineRejectsAndChangesNothing) {
  const std::vector<std::pair<std::string, std::vector<std::string>>> cases = {
      {"--n", {"--n", "4294967299"}},
      {"--n", {"--n=4294967299"}},
      {"--n", {"--n", "0x3"}},
      {"--n", {"--n", "4"}},
      {"--n", {"--n", "3", "--n", "5"}},  // given twice
      {"--n", {"--n"}},                   // no value
      {"--n", {"--n="}},                  // empty value
      {"--frames", {"--frames", "1e30"}},
      {"--frames", {"--frames", "-1"}},
      {"--frames", {"--frames", "4294967297"}},
      {"--sigma", {"--sigma", "nan"}},
      {"--sigma", {"--sigma", "1xyz"}},
      {"--sigma", {"--sigma", "0"}},
      {"--corner", {"--corner", "1,2,3,4"}},
      {"--corner", {"--corner", "1,2"}},
      {"--corner", {"--corner", "1,2,inf"}},
      {"--dims", {"--dims", "32,32,32,999"}},
      {"--merge", {"--merge", "median"}},
      {"--mesh", {"--mesh=0"}},
      {"--bogus", {"--bogus", "1"}},
      {"'stray'", {"stray"}},
  };
  for (const auto& [option, args] : cases) {
    Parsed p;
    auto app = make_app(p);
    const std::string message = error_of([&] { parse_command_line(*app, args); });
    EXPECT_NE(message.find(option), std::string::npos)
        << "message for " << args.front() << " lacks " << option << ": '" << message << "'";
    const Parsed defaults;
    EXPECT_EQ(p.n, defaults.n) << args.front();
    EXPECT_EQ(p.frames, defaults.frames) << args.front();
    EXPECT_EQ(p.sigma, defaults.sigma) << args.front();
    EXPECT_EQ(p.corner, defaults.corner) << args.front();
    EXPECT_EQ(p.dims, defaults.dims) << args.front();
    EXPECT_EQ(p.merge, defaults.merge) << args.front();
  }
}

TEST(OptionTypes, HelpShowsRangesAndDefaults) {
  Parsed p;
  auto app = make_app(p);
  const std::string help = app->help();
  EXPECT_NE(help.find("--n N=3"), std::string::npos) << help;
  EXPECT_NE(help.find("an odd integer in [3, 15]"), std::string::npos) << help;
  EXPECT_NE(help.find("--sigma S=0.5"), std::string::npos) << help;
  EXPECT_NE(help.find("--merge average|minimum|exp=exp"), std::string::npos) << help;
  EXPECT_NE(help.find("3 values, each a finite number"), std::string::npos) << help;
}

}  // namespace
}  // namespace forcefield::cli
