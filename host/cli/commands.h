#pragma once
#include <string>
#include <vector>

namespace forcefield::cli {

std::string usage();
/// Runs a subcommand; returns the process exit code. Throws forcefield::Error on failure.
int run(const std::string& command, const std::vector<std::string>& args);

int cmd_devices(const std::vector<std::string>& args);
int cmd_fuse(const std::vector<std::string>& args);
int cmd_query(const std::vector<std::string>& args);
int cmd_demo(const std::vector<std::string>& args);
int cmd_render(const std::vector<std::string>& args);
int cmd_simulate(const std::vector<std::string>& args);
int cmd_serve(const std::vector<std::string>& args);
int cmd_client(const std::vector<std::string>& args);

}  // namespace forcefield::cli
