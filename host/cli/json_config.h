#pragma once
// `--config FILE.json` for a subcommand: a JSON object whose keys are the command's long option
// names without the dashes ({"resolution": 256, "merge": "exp", "n": 15, "min-corner-m": [0, 0, 0]}),
// read through CLI11's config mechanism so that every value passes the same strict parser as on
// the command line, and options given on the command line override the file. An unknown key, a
// nested object, null or a file that is not a JSON object is an error naming it.
#include <CLI/CLI.hpp>

namespace forcefield::cli {

/// Declares --config on `app` with the JSON reader above.
CLI::Option* add_json_config(CLI::App& app);

}  // namespace forcefield::cli
