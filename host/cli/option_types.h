#pragma once
// Strict typed option values for the command line, and the CLI11 options that use them.
//
// CLI11 2.1.2's own conversions are not strict enough for us: integers go through strtoll with
// base 0 (so "0x40" is 64 and "010" is 8) and its list options drop or pad elements silently
// under some policies. Every typed option of forcefield is therefore a CLI11 option whose value
// is converted here, by one small function per kind of value:
//   - integers are decimal digits with an optional leading '-', no leading zeros, no '+', no
//     spaces, no exponent, and inside the option's range (out-of-range is an error, never wraps);
//   - real numbers are what std::from_chars reads in full (no trailing characters, no hex) and
//     finite (NaN and ±inf are errors), inside the option's range;
//   - lists are comma-separated with exactly the documented count and no empty element;
//   - choices are one of a fixed set of names; text values are non-empty.
// Each failure throws Error{kInvalidArgument} whose message starts with the option ("--n: ...")
// and states the accepted values, so nothing a user typed is ever silently changed.
//
// Threading: the parse functions are pure and may run on any thread; a CLI::App and the targets
// its options write to belong to the thread that parses the command line.
#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <CLI/CLI.hpp>

namespace forcefield::cli {

/// Accepted integers: [min, max], optionally odd only. Value type.
struct IntRange {
  int64_t min = std::numeric_limits<int64_t>::min();
  int64_t max = std::numeric_limits<int64_t>::max();
  bool odd_only = false;
};

/// The largest voxel count per axis any command accepts (--resolution, --dims): 65536³ voxels
/// still fit int64 products, and the device limits reject far smaller volumes with a clear message.
inline constexpr int64_t kMaxVoxelsPerAxis = 65536;
/// The largest count (frames, strides) an option accepts: what fits an int32 everywhere downstream.
inline constexpr int64_t kMaxCount = std::numeric_limits<int32_t>::max();

/// Accepted real numbers: finite, and between min and max, each bound open or closed. Value type.
struct RealRange {
  double min = -std::numeric_limits<double>::infinity();
  double max = std::numeric_limits<double>::infinity();
  bool min_open = false;
  bool max_open = false;

  static RealRange finite() { return {}; }
  static RealRange positive() { return {0.0, std::numeric_limits<double>::infinity(), true, false}; }
  static RealRange non_negative() { return {0.0, std::numeric_limits<double>::infinity(), false, false}; }
  /// [min, max], or (min, max] with min_open.
  static RealRange between(double lo, double hi, bool lo_open = false) { return {lo, hi, lo_open, false}; }
};

/// "an integer in [1, 65536]", "an odd integer in [3, 15]", "an integer >= 1".
std::string describe(const IntRange& range);
/// "a finite number", "a finite number > 0", "a number in (0, 1]".
std::string describe(const RealRange& range);

/// The shortest text that reads back as exactly `value` (std::to_chars), e.g. "0.15", "1e-05".
std::string format_real(double value);
/// std::to_string for integers, here for symmetry with format_real.
std::string format_int(int64_t value);

/// Strict conversions; each throws Error{kInvalidArgument} starting with `option` (e.g. "--n").
int64_t parse_int(std::string_view option, std::string_view text, const IntRange& range);
double parse_real(std::string_view option, std::string_view text, const RealRange& range);
/// Exactly `count` comma-separated integers, each in `range`.
std::vector<int64_t> parse_int_list(std::string_view option, std::string_view text, size_t count,
                                    const IntRange& range);
/// Exactly `count` comma-separated real numbers, each in `range`.
std::vector<double> parse_real_list(std::string_view option, std::string_view text, size_t count,
                                    const RealRange& range);
/// One of `choices`; `what` names the kind of value in the message ("merge scheme").
std::string parse_choice(std::string_view option, std::string_view text, std::span<const std::string_view> choices,
                         std::string_view what);
/// A non-empty comma-separated list of distinct names from `choices`, in the order given.
std::vector<std::string> parse_choice_list(std::string_view option, std::string_view text,
                                           std::span<const std::string_view> choices, std::string_view what);
/// Non-empty text (a path, a device name).
std::string parse_text(std::string_view option, std::string_view text);

// ---- CLI11 options. Each adds `name` ("--n") with a value name and help; the help line states
// the accepted values and, for a non-optional target, the default (the target's value when the
// option is added). The value is converted by the function above when the command line is parsed;
// an option given more than once is an error. `std::optional` targets stay empty unless given.

CLI::Option* add_int(CLI::App& app, const std::string& name, int64_t& target, const IntRange& range,
                     const std::string& value_name, const std::string& help);
CLI::Option* add_int(CLI::App& app, const std::string& name, std::optional<int64_t>& target, const IntRange& range,
                     const std::string& value_name, const std::string& help);
CLI::Option* add_real(CLI::App& app, const std::string& name, double& target, const RealRange& range,
                      const std::string& value_name, const std::string& help);
CLI::Option* add_real(CLI::App& app, const std::string& name, std::optional<double>& target, const RealRange& range,
                      const std::string& value_name, const std::string& help);
/// Exactly three comma-separated integers (--dims NX,NY,NZ).
CLI::Option* add_int3(CLI::App& app, const std::string& name, std::optional<std::array<int64_t, 3>>& target,
                      const IntRange& range, const std::string& value_name, const std::string& help);
/// Exactly target.size() comma-separated real numbers; the default shown is the target's value.
CLI::Option* add_real_list(CLI::App& app, const std::string& name, std::vector<double>& target, const RealRange& range,
                           const std::string& value_name, const std::string& help);
/// Exactly `count` comma-separated real numbers; empty unless given.
CLI::Option* add_real_list(CLI::App& app, const std::string& name, std::optional<std::vector<double>>& target,
                           size_t count, const RealRange& range, const std::string& value_name,
                           const std::string& help);
/// One of `choices` (the value name lists them: "average|minimum|exp").
CLI::Option* add_choice(CLI::App& app, const std::string& name, std::string& target,
                        std::vector<std::string_view> choices, const std::string& what, const std::string& help);
/// Non-empty text; `target` keeps its value (shown as the default when non-empty) unless given.
CLI::Option* add_text(CLI::App& app, const std::string& name, std::string& target, const std::string& value_name,
                      const std::string& help);
CLI::Option* add_text(CLI::App& app, const std::string& name, std::optional<std::string>& target,
                      const std::string& value_name, const std::string& help);
CLI::Option* add_path(CLI::App& app, const std::string& name, std::filesystem::path& target,
                      const std::string& value_name, const std::string& help);
CLI::Option* add_path(CLI::App& app, const std::string& name, std::optional<std::filesystem::path>& target,
                      const std::string& value_name, const std::string& help);
/// A path option that may be given several times (`--dataset A --dataset B`), in order; each
/// value is checked like add_path's.
CLI::Option* add_path_list(CLI::App& app, const std::string& name, std::vector<std::filesystem::path>& target,
                           const std::string& value_name, const std::string& help);
/// A flag without a value (`--mesh`; `--mesh=VALUE` is an error).
CLI::Option* add_flag(CLI::App& app, const std::string& name, bool& target, const std::string& help);

/// An App for `forcefield <command>`: `-h,--help`, the help layout, unknown options collected
/// (parse_command_line reports them).
std::unique_ptr<CLI::App> make_command_app(const std::string& command, const std::string& summary);

/// Parses `args` (the words after the command). Returns false when --help was given (the help is
/// printed on standard output). Throws Error{kInvalidArgument} naming the option for an unknown
/// option, a missing or repeated value, a missing required option or a bad value.
bool parse_command_line(CLI::App& app, const std::vector<std::string>& args);

/// Whether the option was given on the command line.
bool given(const CLI::Option* option);

/// Prints "forcefield <command>: warning: <option> <why>; it is ignored" on standard error —
/// for options that do nothing in the chosen mode (--exp-n with --merge average).
void warn_ignored(const CLI::App& app, const std::string& option, const std::string& why);

}  // namespace forcefield::cli
