// Every subcommand's registration function (one file each under tools/).
#pragma once

#include "tools/command.hpp"

namespace fleetmap::tools {

void add_import_command(CLI::App& app, CommandContext& ctx);
void add_export_command(CLI::App& app, CommandContext& ctx);
void add_tiles_command(CLI::App& app, CommandContext& ctx);

}  // namespace fleetmap::tools
