#pragma once
// The engine options every subcommand that creates an Engine shares (fuse, query, demo, simulate):
// --device and --validate, and the check that turns validation messages into a failure.
#include <string>

#include <CLI/CLI.hpp>

#include "forcefield/engine.h"

namespace forcefield::cli {

/// What --device and --validate set, and the CLI11 options (to tell whether they were given).
/// Value type of one command line: owned and read by the thread that parses it.
struct EngineOptionValues {
  std::string device_substring;  // empty: the engine's own choice (or FORCEFIELD_DEVICE)
  bool validate = false;
  CLI::Option* device_option = nullptr;
  CLI::Option* validate_option = nullptr;
};

/// Declares --device SUBSTRING and --validate writing into `values` (the engine also reads
/// FORCEFIELD_DEVICE and FORCEFIELD_VALIDATION=1, engine/src/vk/engine.cpp).
void add_engine_options(CLI::App& app, EngineOptionValues& values);

/// The engine options from the parsed --device and --validate.
EngineOptions engine_options_from(const EngineOptionValues& values);

/// With validation on, any recorded validation message fails the command (Error{kVulkan}).
void fail_on_validation_messages(const Engine& engine);

}  // namespace forcefield::cli
