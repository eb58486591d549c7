#include "cli/args.h"

#include <cmath>
#include <cstdio>
#include <sstream>

#include "forcefield/error.h"

namespace forcefield::cli {

ArgParser::ArgParser(std::string command, std::string summary)
    : command_(std::move(command)), summary_(std::move(summary)) {}

void ArgParser::option(const std::string& name, const std::string& metavar, const std::string& help) {
  order_.push_back(name);
  specs_[name] = Spec{metavar, help, false};
}

void ArgParser::flag(const std::string& name, const std::string& help) {
  order_.push_back(name);
  specs_[name] = Spec{"", help, true};
}

bool ArgParser::parse(const std::vector<std::string>& args) {
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--help" || a == "-h") {
      std::printf("usage: forcefield %s [options]\n\n%s\n\noptions:\n", command_.c_str(), summary_.c_str());
      for (const auto& name : order_) {
        const Spec& s = specs_.at(name);
        const std::string left = "--" + name + (s.is_flag ? "" : " " + s.metavar);
        std::printf("  %-28s %s\n", left.c_str(), s.help.c_str());
      }
      return false;
    }
    if (a.rfind("--", 0) != 0) {
      throw Error(ErrorCode::kInvalidArgument, "forcefield " + command_ + ": unexpected argument '" + a + "'");
    }
    std::string name = a.substr(2);
    std::optional<std::string> value;
    if (const auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    const auto it = specs_.find(name);
    if (it == specs_.end()) {
      throw Error(ErrorCode::kInvalidArgument, "forcefield " + command_ + ": unknown option --" + name);
    }
    if (it->second.is_flag) {
      if (value) throw Error(ErrorCode::kInvalidArgument, "option --" + name + " takes no value");
      // A flag's value is "1". Built in `value` rather than assigned to values_[name] as a literal:
      // GCC 12 at -O3 reports a false -Wrestrict on std::string::operator=(const char*) here.
      value = "1";
    } else if (!value) {
      if (i + 1 >= args.size()) throw Error(ErrorCode::kInvalidArgument, "option --" + name + " needs a value");
      value = args[++i];
    }
    values_[name] = *value;
  }
  return true;
}

bool ArgParser::has(const std::string& name) const { return values_.count(name) > 0; }

std::optional<std::string> ArgParser::get(const std::string& name) const {
  const auto it = values_.find(name);
  if (it == values_.end()) return std::nullopt;
  return it->second;
}

std::string ArgParser::get(const std::string& name, const std::string& fallback) const {
  return get(name).value_or(fallback);
}

std::string ArgParser::require(const std::string& name) const {
  const auto v = get(name);
  if (!v) throw Error(ErrorCode::kInvalidArgument, "forcefield " + command_ + ": --" + name + " is required");
  return *v;
}

static double parse_number(const std::string& name, const std::string& text) {
  size_t used = 0;
  double v = 0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || text.empty()) {
    throw Error(ErrorCode::kInvalidArgument, "option --" + name + ": '" + text + "' is not a number");
  }
  return v;
}

std::optional<double> ArgParser::get_double(const std::string& name) const {
  const auto v = get(name);
  if (!v) return std::nullopt;
  return parse_number(name, *v);
}

std::optional<long long> ArgParser::get_int(const std::string& name) const {
  const auto v = get_double(name);
  if (!v) return std::nullopt;
  if (!std::isfinite(*v) || std::floor(*v) != *v) {
    throw Error(ErrorCode::kInvalidArgument, "option --" + name + " must be an integer");
  }
  return static_cast<long long>(*v);
}

std::optional<std::array<double, 3>> ArgParser::get_triple(const std::string& name) const {
  const auto v = get(name);
  if (!v) return std::nullopt;
  std::array<double, 3> out{};
  std::stringstream ss(*v);
  std::string part;
  int n = 0;
  while (std::getline(ss, part, ',')) {
    if (n >= 3) break;
    out[static_cast<size_t>(n++)] = parse_number(name, part);
  }
  if (n != 3 || ss.rdbuf()->in_avail() > 0) {
    throw Error(ErrorCode::kInvalidArgument,
                "option --" + name + " needs three comma-separated numbers, got '" + *v + "'");
  }
  return out;
}

}  // namespace forcefield::cli
