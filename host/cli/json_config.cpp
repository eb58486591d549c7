#include "cli/json_config.h"

#include <memory>
#include <sstream>

#include <nlohmann/json.hpp>

namespace forcefield::cli {
namespace {

// CLI11's Config interface over nlohmann-json (CLI11 itself reads TOML and INI only).
class JsonConfig final : public CLI::Config {
 public:
  std::string to_config(const CLI::App*, bool, bool, std::string) const override { return {}; }

  std::vector<CLI::ConfigItem> from_config(std::istream& input) const override {
    const nlohmann::json j = nlohmann::json::parse(input, nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded() || !j.is_object()) {
      throw CLI::ConversionError("--config: the file is not a JSON object of option names and values");
    }
    std::vector<CLI::ConfigItem> out;
    for (const auto& [key, value] : j.items()) {
      CLI::ConfigItem item;
      item.name = key;
      if (value.is_array()) {
        // A list option (--min-corner-m X,Y,Z) takes one comma-separated word, as on the command line.
        std::string joined;
        for (const auto& element : value) {
          if (!(element.is_number() || element.is_string())) {
            throw CLI::ConversionError("--config: " + key + " must be an array of numbers or strings");
          }
          if (!joined.empty()) joined += ',';
          joined += element.is_string() ? element.get<std::string>() : element.dump();
        }
        item.inputs.push_back(joined);
      } else if (value.is_boolean()) {
        item.inputs.push_back(value.get<bool>() ? "true" : "false");
      } else if (value.is_string()) {
        item.inputs.push_back(value.get<std::string>());
      } else if (value.is_number()) {
        item.inputs.push_back(value.dump());
      } else {
        throw CLI::ConversionError("--config: " + key + " must be a number, string, boolean or array");
      }
      out.push_back(std::move(item));
    }
    return out;
  }
};

}  // namespace

CLI::Option* add_json_config(CLI::App& app) {
  app.config_formatter(std::make_shared<JsonConfig>());
  app.allow_config_extras(CLI::config_extras_mode::error);
  return app.set_config("--config", "",
                        "JSON file of option values (keys: option names without '--'); flags given "
                        "on the command line override it");
}

}  // namespace forcefield::cli
