#pragma once
// The engine options every subcommand that creates an Engine shares (fuse, query, demo, simulate):
// --device and --validate, and the check that turns validation messages into a failure.
#include "cli/args.h"
#include "forcefield/engine.h"

namespace forcefield::cli {

/// Declares --device SUBSTRING and --validate (the engine also reads FORCEFIELD_DEVICE and
/// FORCEFIELD_VALIDATION=1, engine/src/vk/engine.cpp).
void add_engine_options(ArgParser& args);

/// The engine options from the parsed --device and --validate.
EngineOptions engine_options_from(const ArgParser& args);

/// With validation on, any recorded validation message fails the command (Error{kVulkan}).
void fail_on_validation_messages(const Engine& engine);

}  // namespace forcefield::cli
