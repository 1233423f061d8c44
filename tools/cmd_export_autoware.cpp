// fleetmap export-autoware: a map (or a box of it) as Autoware's divided
// point-cloud map directory (tools/autoware/autoware_export.hpp, docs/autoware.md).
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "tools/autoware/autoware_export.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"

namespace fleetmap::tools {

namespace {

struct ExportAutowareOptions {
  std::string db;
  std::string out;
  std::string map = "default";
  std::string box;
  int grid_m = 20;
  bool json = false;
};

Status run_export_autoware(const ExportAutowareOptions& o) {
  autoware::ExportSettings s;
  s.map_name = o.map;
  s.grid_m = o.grid_m;
  if (!o.box.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(s.box_m, parse_box(o.box));
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto store, open_store_uri(o.db, /*create=*/false));
  FLEETMAP_ASSIGN_OR_RETURN(autoware::ExportReport r, autoware::export_autoware(*store, o.out, s));
  if (o.json) {
    nlohmann::json j = {{"map", r.map.name},        {"out", o.out},
                        {"grid_m", o.grid_m},       {"tiles", r.tiles_read},
                        {"cells", r.cells_written}, {"points", r.points_written},
                        {"bytes", r.bytes_written}, {"seconds", r.seconds}};
    std::cout << j.dump(2) << "\n";
    return Status::Ok();
  }
  std::printf("exported map '%s' to %s: %llu cells of %d m from %llu tiles, %llu points, %llu bytes, %.2f s\n",
              r.map.name.c_str(), o.out.c_str(), static_cast<unsigned long long>(r.cells_written), o.grid_m,
              static_cast<unsigned long long>(r.tiles_read), static_cast<unsigned long long>(r.points_written),
              static_cast<unsigned long long>(r.bytes_written), r.seconds);
  return Status::Ok();
}

}  // namespace

void add_export_autoware_command(CLI::App& app, CommandContext& ctx) {
  auto opts = std::make_shared<ExportAutowareOptions>();
  CLI::App* cmd = app.add_subcommand("export-autoware", "Export a map as Autoware's divided point-cloud map");
  cmd->footer(
      "Writes OUT/pointcloud_map.pcd/<cell>.pcd, OUT/pointcloud_map_metadata.yaml and OUT/map_projector_info.yaml\n"
      "(projector_type LocalCartesian at the map origin; z from height 0, as Autoware's frame). Streams one tile\n"
      "at a time; OUT is written as OUT.partial and renamed when complete. docs/autoware.md has the layout.");
  cmd->add_option("--db", opts->db, "Map database")->required();
  cmd->add_option("--out", opts->out, "Output directory (must not exist)")->required();
  cmd->add_option("--map", opts->map, "Map name")->capture_default_str();
  cmd->add_option("--box", opts->box, "Map-frame box MINX,MINY,MAXX,MAXY in metres");
  cmd->add_option("--grid", opts->grid_m, "Cell edge in whole metres: a multiple or a divisor of the tile size")
      ->capture_default_str();
  cmd->add_flag("--json", opts->json, "Print the report as JSON");
  cmd->callback([opts, &ctx] {
    const Status s = run_export_autoware(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("export-autoware", s);
  });
}

}  // namespace fleetmap::tools
