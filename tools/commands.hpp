// Every subcommand's registration function (one file each under tools/).
#pragma once

#include "tools/command.hpp"

namespace fleetmap::tools {

void add_import_command(CLI::App& app, CommandContext& ctx);
void add_export_command(CLI::App& app, CommandContext& ctx);
void add_tiles_command(CLI::App& app, CommandContext& ctx);
void add_align_command(CLI::App& app, CommandContext& ctx);
void add_serve_command(CLI::App& app, CommandContext& ctx);
void add_token_command(CLI::App& app, CommandContext& ctx);
void add_sim_command(CLI::App& app, CommandContext& ctx);
void add_dataset_command(CLI::App& app, CommandContext& ctx);
// Adds `import-kitti` under the `dataset` command (tools/cmd_import_kitti.cpp).
void add_dataset_import_kitti_command(CLI::App& dataset, CommandContext& ctx);
// Adds `import-rosbag`, `inspect-bag`, `export-rosbag` under `dataset` (tools/cmd_rosbag.cpp).
void add_dataset_rosbag_commands(CLI::App& dataset, CommandContext& ctx);
// Adds `import-pcap` and `export-pcap` under the `dataset` command (tools/cmd_dataset_pcap.cpp).
void add_dataset_import_pcap_command(CLI::App& dataset, CommandContext& ctx);
void add_localize_command(CLI::App& app, CommandContext& ctx);
void add_eval_command(CLI::App& app, CommandContext& ctx);
void add_eval_detection_command(CLI::App& app, CommandContext& ctx);
// `repair` (tools/cmd_repair.cpp) and `eval-tiles` (tools/cmd_eval_tiles.cpp).
void add_repair_command(CLI::App& app, CommandContext& ctx);
void add_eval_tiles_command(CLI::App& app, CommandContext& ctx);
void add_repair_gaps_command(CLI::App& app, CommandContext& ctx);
void add_export_autoware_command(CLI::App& app, CommandContext& ctx);
void add_import_autoware_command(CLI::App& app, CommandContext& ctx);
void add_play_command(CLI::App& app, CommandContext& ctx);
void add_robot_command(CLI::App& app, CommandContext& ctx);
void add_bench_command(CLI::App& app, CommandContext& ctx);
void add_migrate_command(CLI::App& app, CommandContext& ctx);
void add_loadtest_command(CLI::App& app, CommandContext& ctx);
void add_city_command(CLI::App& app, CommandContext& ctx);
// `config dump` (tools/cmd_config.cpp).
void add_config_command(CLI::App& app, CommandContext& ctx);

}  // namespace fleetmap::tools
