// forcefield command-line program: one subcommand per job. Catches forcefield::Error once here;
// every failure exits with status 1 (below 128, so never mistaken for a signal) and one message.
#include <csignal>
#include <cstdio>
#include <new>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "forcefield/error.h"

int main(int argc, char** argv) {
  // A file-size limit (ulimit -f) then fails the write with EFBIG, reported with the file's name
  // like a full disk, instead of killing the program half-way through an output.
  std::signal(SIGXFSZ, SIG_IGN);
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "-h" || args[0] == "--help" || args[0] == "help") {
    std::fputs(forcefield::cli::usage().c_str(), stdout);
    return args.empty() ? 2 : 0;
  }
  const std::string command = args[0];
  args.erase(args.begin());
  try {
    return forcefield::cli::run(command, args);
  } catch (const forcefield::Error& e) {
    std::fprintf(stderr, "forcefield %s: error (%s): %s\n", command.c_str(), forcefield::to_string(e.code()), e.what());
    return 1;
  } catch (const std::bad_alloc&) {
    // The engine and the readers check their sizes first; this is the last line of defence.
    std::fprintf(stderr, "forcefield %s: error: out of memory (an allocation failed; smaller sizes may fit)\n",
                 command.c_str());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "forcefield %s: error: %s\n", command.c_str(), e.what());
    return 1;
  }
}
