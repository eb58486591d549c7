#pragma once
// A small option parser: `--name VALUE`, `--name=VALUE` and boolean `--flag`. Unknown options
// and missing values are errors that name the option; `--help` prints the options.
#include <array>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace forcefield::cli {

class ArgParser {
 public:
  ArgParser(std::string command, std::string summary);
  void option(const std::string& name, const std::string& metavar, const std::string& help);
  void flag(const std::string& name, const std::string& help);
  /// Returns false when --help was given (help printed).
  bool parse(const std::vector<std::string>& args);

  bool has(const std::string& name) const;
  std::string get(const std::string& name, const std::string& fallback) const;
  std::optional<std::string> get(const std::string& name) const;
  std::string require(const std::string& name) const;
  std::optional<double> get_double(const std::string& name) const;
  std::optional<long long> get_int(const std::string& name) const;
  /// A comma-separated triple, e.g. "0.1,0.2,0.3".
  std::optional<std::array<double, 3>> get_triple(const std::string& name) const;

 private:
  struct Spec {
    std::string metavar, help;
    bool is_flag = false;
  };
  std::string command_, summary_;
  std::vector<std::string> order_;
  std::map<std::string, Spec> specs_;
  std::map<std::string, std::string> values_;
};

}  // namespace forcefield::cli
