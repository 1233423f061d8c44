// fleetmap: one binary, one subcommand per task. See `fleetmap --help`.
#include <exception>
#include <iostream>
#include <string>

#include "tools/build_version.hpp"
#include "tools/commands.hpp"

int main(int argc, char** argv) {
  using namespace fleetmap::tools;
  CLI::App app{"fleetmap: a fleet-shared, versioned point-cloud map with localization and repair"};
  app.require_subcommand(1);
  app.set_version_flag("--version",
                       std::string("fleetmap ") + kFleetmapVersion + " (commit " + kFleetmapGitCommit + ")");

  CommandContext ctx;
  add_import_command(app, ctx);
  add_export_command(app, ctx);
  add_tiles_command(app, ctx);
  add_align_command(app, ctx);
  add_serve_command(app, ctx);
  add_token_command(app, ctx);
  add_sim_command(app, ctx);
  add_dataset_command(app, ctx);
  add_dataset_import_kitti_command(*app.get_subcommand("dataset"), ctx);
  add_dataset_rosbag_commands(*app.get_subcommand("dataset"), ctx);
  add_dataset_import_pcap_command(*app.get_subcommand("dataset"), ctx);
  add_localize_command(app, ctx);
  add_eval_command(app, ctx);
  add_eval_detection_command(app, ctx);
  add_repair_command(app, ctx);
  add_eval_tiles_command(app, ctx);
  add_repair_gaps_command(app, ctx);
  add_export_autoware_command(app, ctx);
  add_import_autoware_command(app, ctx);
  add_play_command(app, ctx);
  add_robot_command(app, ctx);
  add_bench_command(app, ctx);
  add_migrate_command(app, ctx);
  add_loadtest_command(app, ctx);
  add_city_command(app, ctx);
  add_config_command(app, ctx);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::cerr << "fleetmap: error: " << e.what() << "\n";
    return 1;
  }
  return ctx.exit_code;
}
