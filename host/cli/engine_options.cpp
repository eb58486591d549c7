#include "cli/engine_options.h"

#include <string>

#include "cli/option_types.h"
#include "forcefield/error.h"

namespace forcefield::cli {

void add_engine_options(CLI::App& app, EngineOptionValues& values) {
  values.device_option = add_text(app, "--device", values.device_substring, "SUBSTRING",
                                  "use the Vulkan device whose name contains SUBSTRING (or FORCEFIELD_DEVICE)");
  values.validate_option =
      add_flag(app, "--validate", values.validate, "enable the Khronos validation layer (or FORCEFIELD_VALIDATION=1)");
}

EngineOptions engine_options_from(const EngineOptionValues& values) {
  EngineOptions o;
  o.device_substring = values.device_substring;
  o.enable_validation = values.validate;
  return o;
}

void fail_on_validation_messages(const Engine& engine) {
  const auto messages = engine.validation_messages();
  if (messages.empty()) return;
  std::string text = std::to_string(messages.size()) + " Vulkan validation message(s):";
  for (const auto& m : messages) text += "\n  " + m;
  throw Error(ErrorCode::kVulkan, text);
}

}  // namespace forcefield::cli
