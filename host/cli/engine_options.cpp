#include "cli/engine_options.h"

#include <string>

#include "forcefield/error.h"

namespace forcefield::cli {

void add_engine_options(ArgParser& args) {
  args.option("device", "SUBSTRING", "use the Vulkan device whose name contains SUBSTRING (or FORCEFIELD_DEVICE)");
  args.flag("validate", "enable the Khronos validation layer (or FORCEFIELD_VALIDATION=1)");
}

EngineOptions engine_options_from(const ArgParser& args) {
  EngineOptions o;
  o.device_substring = args.get("device", "");
  o.enable_validation = args.has("validate");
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
