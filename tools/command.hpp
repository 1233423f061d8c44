// How a subcommand of the `fleetmap` binary plugs in: each lives in its own
// file and exposes one `add_<name>_command` that registers it on the app and
// sets `exit_code` when it runs. main.cpp lists them.
#pragma once

#include <iostream>

#include <CLI/CLI.hpp>

#include "storage/status.hpp"

namespace fleetmap::tools {

struct CommandContext {
  int exit_code = 0;
};

// Prints a failed status as "fleetmap <cmd>: error: ..." and maps it to an exit code.
inline int report_failure(const char* command, const Status& status) {
  std::cerr << "fleetmap " << command << ": error: " << status.to_string() << "\n";
  return status.code() == StatusCode::kInvalidArgument ? 2 : 1;
}

}  // namespace fleetmap::tools
