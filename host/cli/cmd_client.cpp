// forcefield client: ask a running `forcefield serve` for its status, or to save, reset or stop
// (the control plane of docs/protocol.md, through host/client/service_client.h).
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>

#include "cli/commands.h"
#include "cli/option_types.h"
#include "client/endpoints.h"
#include "client/service_client.h"
#include "forcefield/error.h"

namespace forcefield::cli {

int cmd_client(const std::vector<std::string>& argv) {
  auto app = make_command_app("client",
                              "Ask a running `forcefield serve` (docs/protocol.md) for its statistics, or to save, "
                              "reset or stop:\n"
                              "  status      print the service's statistics (JSON)\n"
                              "  save DIR    write the volume into DIR (fuse's output format), atomically\n"
                              "  reset       empty the volume\n"
                              "  stop        shut the service down");
  std::string action;
  add_choice(*app, "action", action, {"status", "save", "reset", "stop"}, "action", "what to ask the service")
      ->required();
  std::optional<std::filesystem::path> dir;
  add_path(*app, "dir", dir, "DIR", "save: the folder the service writes the volume into");
  std::string name(client::kDefaultServiceName);
  CLI::Option* name_option = add_text(*app, "--name", name, "NAME",
                                      "the service's name ([A-Za-z0-9_.-], 1 to 31 bytes); it chooses the endpoint "
                                      "ipc://<runtime folder>/NAME.control");
  std::optional<std::string> endpoint;
  CLI::Option* endpoint_option =
      add_text(*app, "--endpoint", endpoint, "ENDPOINT", "the service's control endpoint instead (ipc://… or tcp://…)");
  int64_t timeout_ms = 2000;
  add_int(*app, "--timeout-ms", timeout_ms, IntRange{1, 600'000}, "MS",
          "how long to wait for the service's reply, milliseconds");
  if (!parse_command_line(*app, argv)) return 0;
  if (action == "save" && !dir) {
    throw Error(ErrorCode::kInvalidArgument, "save needs the folder to write: forcefield client save DIR");
  }
  if (action != "save" && dir) {
    throw Error(ErrorCode::kInvalidArgument, "unexpected argument '" + dir->string() +
                                                 "': only save takes a folder (see 'forcefield client --help')");
  }
  if (given(name_option) && given(endpoint_option)) {
    warn_ignored(*app, "--name", "does nothing with --endpoint (the endpoint names the service)");
  }
  try {
    client::validate_service_name(name);
  } catch (const Error& e) {
    throw Error(ErrorCode::kInvalidArgument, std::string("--name: ") + e.what());
  }

  client::ServiceClientOptions options;
  options.name = name;
  options.control_endpoint = endpoint;
  options.connect_ingest = false;  // requests only
  options.reply_timeout_ms = static_cast<int>(timeout_ms);
  client::ServiceClient service(options);
  if (action == "status") {
    // replace: a service name or path that is not UTF-8 is shown, not an exception.
    std::printf("%s\n", service.status().dump(2, ' ', false, nlohmann::json::error_handler_t::replace).c_str());
  } else if (action == "save") {
    const std::string written = service.save(*dir);
    std::printf("saved the volume into %s\n", written.c_str());
  } else if (action == "reset") {
    service.reset();
    std::printf("the volume is empty\n");
  } else {
    service.stop();
    std::printf("the service at %s is stopping\n", service.control_endpoint().c_str());
  }
  return 0;
}

}  // namespace forcefield::cli
