#include "cli/commands.h"

#include "forcefield/error.h"

namespace forcefield::cli {

std::string usage() {
  return "usage: forcefield <command> [options]\n"
         "\n"
         "commands:\n"
         "  devices   list Vulkan devices, their type, driver and the limits forcefield uses\n"
         "  fuse      fuse a TUM-layout depth dataset into a TSDF volume (tsdf.npy, weight.npy)\n"
         "  query     force vectors and their wrench at control points of a fused volume\n"
         "  demo      the paper's validation experiment: merging schemes vs analytic and twin, figures\n"
         "  render    ray-cast a scene file (JSON) into a depth dataset that 'fuse' reads\n"
         "  simulate  closed-loop arm + haptics simulation in a fused scene, forces off and on\n"
         "  serve     the long-running service: depth frames in, forces at 1 kHz out (docs/service.md)\n"
         "  client    ask a running 'forcefield serve': status | save DIR | reset | stop\n"
         "\n"
         "run 'forcefield <command> --help' for a command's options.\n";
}

int run(const std::string& command, const std::vector<std::string>& args) {
  if (command == "devices") return cmd_devices(args);
  if (command == "fuse") return cmd_fuse(args);
  if (command == "query") return cmd_query(args);
  if (command == "demo") return cmd_demo(args);
  if (command == "render") return cmd_render(args);
  if (command == "simulate") return cmd_simulate(args);
  if (command == "serve") return cmd_serve(args);
  if (command == "client") return cmd_client(args);
  throw Error(ErrorCode::kInvalidArgument, "unknown command '" + command + "'\n" + usage());
}

}  // namespace forcefield::cli
