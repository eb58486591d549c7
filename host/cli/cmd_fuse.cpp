#include "cli/commands.h"
#include "forcefield/error.h"
namespace forcefield::cli {
int cmd_fuse(const std::vector<std::string>&) { throw Error(ErrorCode::kInvalidArgument, "fuse: not built yet"); }
int cmd_demo(const std::vector<std::string>&) { throw Error(ErrorCode::kInvalidArgument, "demo: not built yet"); }
}
