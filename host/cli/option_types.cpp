#include "cli/option_types.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <system_error>

#include "forcefield/error.h"

namespace forcefield::cli {
namespace {

[[noreturn]] void fail(std::string_view option, const std::string& what) {
  throw Error(ErrorCode::kInvalidArgument, std::string(option) + ": " + what);
}

std::string in_quotes(std::string_view text) { return "'" + std::string(text) + "'"; }

bool in_range(const IntRange& r, int64_t v) { return v >= r.min && v <= r.max && (!r.odd_only || v % 2 != 0); }

bool in_range(const RealRange& r, double v) {
  const bool above = r.min_open ? v > r.min : v >= r.min;
  const bool below = r.max_open ? v < r.max : v <= r.max;
  return std::isfinite(v) && above && below;
}

std::vector<std::string_view> split_commas(std::string_view text) {
  std::vector<std::string_view> parts;
  size_t start = 0;
  while (true) {
    const size_t comma = text.find(',', start);
    parts.push_back(text.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start));
    if (comma == std::string_view::npos) return parts;
    start = comma + 1;
  }
}

std::string join(std::span<const std::string_view> names, std::string_view separator) {
  std::string out;
  for (size_t i = 0; i < names.size(); ++i) out += (i ? std::string(separator) : "") + std::string(names[i]);
  return out;
}

// The single value of a CLI11 option (CLI11 gives the option's words as a vector).
const std::string& single(const CLI::results_t& results, const std::string& name) {
  if (results.size() != 1) fail(name, "expects exactly one value, got " + std::to_string(results.size()));
  return results.front();
}

// Adds a value option whose callback converts its text with `convert` into `target`.
template <typename Convert>
CLI::Option* add_value(CLI::App& app, const std::string& name, const std::string& value_name, const std::string& help,
                       const std::string& accepted, const std::string& default_text, Convert convert) {
  std::string description = help;
  if (!accepted.empty()) description += " [" + accepted + "]";
  CLI::Option* option = app.add_option(
      name,
      [name, convert](const CLI::results_t& results) {
        convert(single(results, name));
        return true;
      },
      description);
  option->type_name(value_name);
  option->multi_option_policy(CLI::MultiOptionPolicy::Throw);
  if (!default_text.empty()) option->default_str(default_text);
  return option;
}

}  // namespace

std::string format_int(int64_t value) { return std::to_string(value); }

std::string format_real(double value) {
  char buffer[64];
  const auto [end, ec] = std::to_chars(buffer, buffer + sizeof buffer, value);
  return ec == std::errc() ? std::string(buffer, end) : std::to_string(value);
}

std::string describe(const IntRange& r) {
  constexpr int64_t kLowest = std::numeric_limits<int64_t>::min();
  constexpr int64_t kHighest = std::numeric_limits<int64_t>::max();
  const std::string kind = r.odd_only ? "an odd integer" : "an integer";
  if (r.min == kLowest && r.max == kHighest) return kind;
  if (r.max == kHighest) return kind + " >= " + format_int(r.min);
  if (r.min == kLowest) return kind + " <= " + format_int(r.max);
  return kind + " in [" + format_int(r.min) + ", " + format_int(r.max) + "]";
}

std::string describe(const RealRange& r) {
  const bool lower = std::isfinite(r.min), upper = std::isfinite(r.max);
  if (!lower && !upper) return "a finite number";
  if (!upper) return std::string("a finite number ") + (r.min_open ? "> " : ">= ") + format_real(r.min);
  if (!lower) return std::string("a finite number ") + (r.max_open ? "< " : "<= ") + format_real(r.max);
  return std::string("a number in ") + (r.min_open ? "(" : "[") + format_real(r.min) + ", " + format_real(r.max) +
         (r.max_open ? ")" : "]");
}

int64_t parse_int(std::string_view option, std::string_view text, const IntRange& range) {
  const std::string accepted = "; accepted: " + describe(range);
  if (text.empty()) fail(option, "the value is empty" + accepted);
  const std::string_view digits = text.front() == '-' ? text.substr(1) : text;
  bool decimal = !digits.empty();
  for (const char c : digits) decimal = decimal && c >= '0' && c <= '9';
  if (!decimal) fail(option, in_quotes(text) + " is not a decimal integer" + accepted);
  if (digits.size() > 1 && digits.front() == '0') {
    fail(option, in_quotes(text) + " has a leading zero (octal is not accepted)" + accepted);
  }
  int64_t value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value, 10);
  if (ec == std::errc::result_out_of_range) fail(option, in_quotes(text) + " is out of range" + accepted);
  if (ec != std::errc() || end != text.data() + text.size()) {
    fail(option, in_quotes(text) + " is not a decimal integer" + accepted);
  }
  if (!in_range(range, value)) fail(option, in_quotes(text) + " is out of range" + accepted);
  return value;
}

double parse_real(std::string_view option, std::string_view text, const RealRange& range) {
  const std::string accepted = "; accepted: " + describe(range);
  if (text.empty()) fail(option, "the value is empty" + accepted);
  double value = 0;
  // chars_format::general: decimal or exponent notation; no hex, no leading '+' or spaces.
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value, std::chars_format::general);
  if (ec == std::errc::result_out_of_range) fail(option, in_quotes(text) + " is out of range" + accepted);
  if (ec != std::errc() || end != text.data() + text.size())
    fail(option, in_quotes(text) + " is not a number" + accepted);
  if (!std::isfinite(value)) fail(option, in_quotes(text) + " is not a finite number" + accepted);
  if (!in_range(range, value)) fail(option, in_quotes(text) + " is out of range" + accepted);
  return value;
}

std::vector<int64_t> parse_int_list(std::string_view option, std::string_view text, size_t count,
                                    const IntRange& range) {
  const std::vector<std::string_view> parts = split_commas(text);
  if (parts.size() != count) {
    fail(option, in_quotes(text) + " has " + std::to_string(parts.size()) +
                     " comma-separated values, expected exactly " + std::to_string(count) + " (each " +
                     describe(range) + ")");
  }
  std::vector<int64_t> values;
  for (size_t i = 0; i < parts.size(); ++i) {
    values.push_back(parse_int(std::string(option) + " (value " + std::to_string(i + 1) + ")", parts[i], range));
  }
  return values;
}

std::vector<double> parse_real_list(std::string_view option, std::string_view text, size_t count,
                                    const RealRange& range) {
  const std::vector<std::string_view> parts = split_commas(text);
  if (parts.size() != count) {
    fail(option, in_quotes(text) + " has " + std::to_string(parts.size()) +
                     " comma-separated values, expected exactly " + std::to_string(count) + " (each " +
                     describe(range) + ")");
  }
  std::vector<double> values;
  for (size_t i = 0; i < parts.size(); ++i) {
    values.push_back(parse_real(std::string(option) + " (value " + std::to_string(i + 1) + ")", parts[i], range));
  }
  return values;
}

std::string parse_choice(std::string_view option, std::string_view text, std::span<const std::string_view> choices,
                         std::string_view what) {
  for (const std::string_view c : choices) {
    if (text == c) return std::string(c);
  }
  fail(option, "unknown " + std::string(what) + " " + in_quotes(text) + "; accepted: " + join(choices, ", "));
}

std::vector<std::string> parse_choice_list(std::string_view option, std::string_view text,
                                           std::span<const std::string_view> choices, std::string_view what) {
  std::vector<std::string> names;
  for (const std::string_view part : split_commas(text)) {
    if (part.empty()) {
      fail(option,
           in_quotes(text) + " has an empty element; accepted: a comma-separated list of " + join(choices, ", "));
    }
    std::string name = parse_choice(option, part, choices, what);
    for (const std::string& earlier : names) {
      if (earlier == name) fail(option, in_quotes(name) + " is given twice");
    }
    names.push_back(std::move(name));
  }
  return names;
}

std::string parse_text(std::string_view option, std::string_view text) {
  if (text.empty()) fail(option, "the value is empty");
  return std::string(text);
}

CLI::Option* add_int(CLI::App& app, const std::string& name, int64_t& target, const IntRange& range,
                     const std::string& value_name, const std::string& help) {
  return add_value(app, name, value_name, help, describe(range), format_int(target),
                   [&target, name, range](const std::string& text) { target = parse_int(name, text, range); });
}

CLI::Option* add_int(CLI::App& app, const std::string& name, std::optional<int64_t>& target, const IntRange& range,
                     const std::string& value_name, const std::string& help) {
  return add_value(app, name, value_name, help, describe(range), "",
                   [&target, name, range](const std::string& text) { target = parse_int(name, text, range); });
}

CLI::Option* add_real(CLI::App& app, const std::string& name, double& target, const RealRange& range,
                      const std::string& value_name, const std::string& help) {
  return add_value(app, name, value_name, help, describe(range), format_real(target),
                   [&target, name, range](const std::string& text) { target = parse_real(name, text, range); });
}

CLI::Option* add_real(CLI::App& app, const std::string& name, std::optional<double>& target, const RealRange& range,
                      const std::string& value_name, const std::string& help) {
  return add_value(app, name, value_name, help, describe(range), "",
                   [&target, name, range](const std::string& text) { target = parse_real(name, text, range); });
}

CLI::Option* add_int3(CLI::App& app, const std::string& name, std::optional<std::array<int64_t, 3>>& target,
                      const IntRange& range, const std::string& value_name, const std::string& help) {
  return add_value(app, name, value_name, help, "3 values, each " + describe(range), "",
                   [&target, name, range](const std::string& text) {
                     const std::vector<int64_t> v = parse_int_list(name, text, 3, range);
                     target = std::array<int64_t, 3>{v[0], v[1], v[2]};
                   });
}

CLI::Option* add_real_list(CLI::App& app, const std::string& name, std::vector<double>& target, const RealRange& range,
                           const std::string& value_name, const std::string& help) {
  std::string default_text;
  for (size_t i = 0; i < target.size(); ++i) default_text += (i ? "," : "") + format_real(target[i]);
  const size_t count = target.size();
  return add_value(
      app, name, value_name, help, std::to_string(count) + " values, each " + describe(range), default_text,
      [&target, name, count, range](const std::string& text) { target = parse_real_list(name, text, count, range); });
}

CLI::Option* add_real_list(CLI::App& app, const std::string& name, std::optional<std::vector<double>>& target,
                           size_t count, const RealRange& range, const std::string& value_name,
                           const std::string& help) {
  return add_value(
      app, name, value_name, help, std::to_string(count) + " values, each " + describe(range), "",
      [&target, name, count, range](const std::string& text) { target = parse_real_list(name, text, count, range); });
}

CLI::Option* add_choice(CLI::App& app, const std::string& name, std::string& target,
                        std::vector<std::string_view> choices, const std::string& what, const std::string& help) {
  return add_value(
      app, name, join(choices, "|"), help, "", target,
      [&target, name, choices, what](const std::string& text) { target = parse_choice(name, text, choices, what); });
}

CLI::Option* add_text(CLI::App& app, const std::string& name, std::string& target, const std::string& value_name,
                      const std::string& help) {
  return add_value(app, name, value_name, help, "", target,
                   [&target, name](const std::string& text) { target = parse_text(name, text); });
}

CLI::Option* add_text(CLI::App& app, const std::string& name, std::optional<std::string>& target,
                      const std::string& value_name, const std::string& help) {
  return add_value(app, name, value_name, help, "", "",
                   [&target, name](const std::string& text) { target = parse_text(name, text); });
}

CLI::Option* add_path(CLI::App& app, const std::string& name, std::filesystem::path& target,
                      const std::string& value_name, const std::string& help) {
  return add_value(app, name, value_name, help, "", target.string(),
                   [&target, name](const std::string& text) { target = parse_text(name, text); });
}

CLI::Option* add_path(CLI::App& app, const std::string& name, std::optional<std::filesystem::path>& target,
                      const std::string& value_name, const std::string& help) {
  return add_value(app, name, value_name, help, "", "",
                   [&target, name](const std::string& text) { target = parse_text(name, text); });
}

CLI::Option* add_path_list(CLI::App& app, const std::string& name, std::vector<std::filesystem::path>& target,
                           const std::string& value_name, const std::string& help) {
  CLI::Option* option = app.add_option(
      name,
      [&target, name](const CLI::results_t& results) {
        target.clear();
        for (const std::string& text : results) target.emplace_back(parse_text(name, text));
        return true;
      },
      help);
  option->type_name(value_name);
  option->multi_option_policy(CLI::MultiOptionPolicy::TakeAll);
  option->expected(1);
  option->allow_extra_args(false);
  return option;
}

CLI::Option* add_flag(CLI::App& app, const std::string& name, bool& target, const std::string& help) {
  CLI::Option* option = app.add_flag(name, target, help);
  option->disable_flag_override();
  option->multi_option_policy(CLI::MultiOptionPolicy::Throw);
  return option;
}

std::unique_ptr<CLI::App> make_command_app(const std::string& command, const std::string& summary) {
  auto app = std::make_unique<CLI::App>(summary, "forcefield " + command);
  app->allow_extras(true);  // unknown words are collected and reported by parse_command_line
  app->get_formatter()->column_width(36);
  return app;
}

bool parse_command_line(CLI::App& app, const std::vector<std::string>& args) {
  // A flag given a value (--mesh=1): CLI11's own message names the flag without its dashes.
  for (const std::string& word : args) {
    const size_t eq = word.find('=');
    if (word.rfind("--", 0) != 0 || eq == std::string::npos) continue;
    const CLI::Option* option = app.get_option_no_throw(word.substr(0, eq));
    if (option != nullptr && option->get_items_expected_max() == 0) {
      throw Error(ErrorCode::kInvalidArgument,
                  word.substr(0, eq) + " is a flag and takes no value, got '" + word + "'");
    }
  }
  std::vector<std::string> reversed(args.rbegin(), args.rend());  // CLI11 consumes from the back
  std::optional<std::string> parse_error;
  try {
    app.parse(reversed);
  } catch (const CLI::CallForHelp&) {
    std::fputs(app.help().c_str(), stdout);
    return false;
  } catch (const CLI::ParseError& e) {
    parse_error = e.what();
  }
  // An unknown option is reported before what it may have caused (a required option that looks
  // missing because its name was mistyped).
  const std::vector<std::string> extras = app.remaining();
  if (!extras.empty()) {
    const std::string& word = extras.front();
    if (word.rfind("-", 0) == 0) {
      throw Error(ErrorCode::kInvalidArgument,
                  "unknown option " + word.substr(0, word.find('=')) + " (see '" + app.get_name() + " --help')");
    }
    throw Error(ErrorCode::kInvalidArgument,
                "unexpected argument '" + word + "' (options are --name VALUE; see '" + app.get_name() + " --help')");
  }
  if (parse_error) throw Error(ErrorCode::kInvalidArgument, *parse_error);
  return true;
}

bool given(const CLI::Option* option) { return option != nullptr && option->count() > 0; }

void warn_ignored(const CLI::App& app, const std::string& option, const std::string& why) {
  std::fprintf(stderr, "%s: warning: %s %s; it is ignored\n", app.get_name().c_str(), option.c_str(), why.c_str());
}

}  // namespace forcefield::cli
