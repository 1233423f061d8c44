// fleetmap import-autoware: an Autoware divided point-cloud map directory
// into a map's tiles (tools/autoware/autoware_import.hpp, docs/autoware.md).
#include <sys/stat.h>

#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "mapserver/map_frame.hpp"
#include "tools/autoware/autoware_import.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"

namespace fleetmap::tools {

namespace {

struct ImportAutowareOptions {
  std::string dir;
  std::string db;
  std::string map = "default";
  std::string origin;  // projector_type Local only
  double tile_size_m = 0.0;
  double voxel_m = 0.0;
  bool merge = false;
  std::size_t memory_mb = 256;
  bool json = false;
};

Status run_import_autoware(const ImportAutowareOptions& o) {
  autoware::ImportSettings s;
  s.map_name = o.map;
  if (!o.origin.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(const Wgs84 g, parse_lat_lon(o.origin));
    s.origin = GeoOrigin{g.lat_deg, g.lon_deg, g.alt_m};
  }
  if (o.tile_size_m > 0.0) s.tile_size_m = o.tile_size_m;
  if (o.voxel_m > 0.0) s.voxel_m = o.voxel_m;
  if (o.memory_mb < 1 || o.memory_mb > (std::size_t{1} << 20)) return InvalidArgument("--memory-mb must be 1..1048576");
  s.partition.memory_budget_bytes = o.memory_mb << 20;
  s.merge_existing = o.merge;

  // As `fleetmap import`: a failed import into a database this run created removes it again.
  struct stat st {};
  const bool new_database = o.db.find("://") == std::string::npos && ::stat(o.db.c_str(), &st) != 0;
  FLEETMAP_ASSIGN_OR_RETURN(auto store, open_store_uri(o.db, /*create=*/true));
  auto imported = autoware::import_autoware(*store, o.dir, s);
  if (!imported.ok()) {
    if (!new_database) return imported.status().with_context("import-autoware " + o.dir + " (database unchanged)");
    store.reset();
    for (const char* suffix : {"", "-wal", "-shm", "-journal"}) std::remove((o.db + suffix).c_str());
    return imported.status().with_context("import-autoware " + o.dir + " (no database created)");
  }
  const ImportReport& r = imported->import;
  if (o.json) {
    nlohmann::json j = {{"map", r.map.name},
                        {"map_created", r.map_created},
                        {"origin", {r.map.origin.lat_deg, r.map.origin.lon_deg, r.map.origin.alt_m}},
                        {"projector_type", imported->projector_type},
                        {"cells", imported->cells},
                        {"points_read", r.points_read},
                        {"points_stored", r.points_stored},
                        {"tiles_created", r.tiles_created},
                        {"tiles_updated", r.tiles_updated},
                        {"tiles_unchanged", r.tiles_unchanged},
                        {"revision_after", r.revision_after}};
    std::cout << j.dump(2) << "\n";
    return Status::Ok();
  }
  std::printf("imported %s (%s, %llu cells) into map '%s'%s: %llu points, %llu tiles created, %llu updated\n",
              o.dir.c_str(), imported->projector_type.c_str(), static_cast<unsigned long long>(imported->cells),
              r.map.name.c_str(), r.map_created ? " (new map)" : "", static_cast<unsigned long long>(r.points_stored),
              static_cast<unsigned long long>(r.tiles_created), static_cast<unsigned long long>(r.tiles_updated));
  return Status::Ok();
}

}  // namespace

void add_import_autoware_command(CLI::App& app, CommandContext& ctx) {
  auto opts = std::make_shared<ImportAutowareOptions>();
  CLI::App* cmd = app.add_subcommand("import-autoware", "Import an Autoware divided point-cloud map directory");
  cmd->footer(
      "Reads DIR/map_projector_info.yaml (LocalCartesian, LocalCartesianUTM, or Local with --origin),\n"
      "DIR/pointcloud_map_metadata.yaml and the PCDs it lists (in DIR/pointcloud_map.pcd/, DIR/pointcloud_map/\n"
      "or DIR). Every file is checked before a point is read; all tiles commit in one transaction.");
  cmd->add_option("dir", opts->dir, "The Autoware map directory")->required();
  cmd->add_option("--db", opts->db, "Map database (a path: SQLite, created if missing)")->required();
  cmd->add_option("--map", opts->map, "Map name")->capture_default_str();
  cmd->add_option("--origin", opts->origin, "LAT,LON[,ALT] of the frame for projector_type Local");
  cmd->add_option("--tile-size", opts->tile_size_m, "Tile edge in metres for a new map (default 20)");
  cmd->add_option("--voxel", opts->voxel_m, "Voxel-downsample every tile to this edge in metres");
  cmd->add_flag("--merge", opts->merge, "Add points to existing tiles instead of replacing them");
  cmd->add_option("--memory-mb", opts->memory_mb, "Memory budget of the tile partitioner in MiB")
      ->capture_default_str();
  cmd->add_flag("--json", opts->json, "Print the report as JSON");
  cmd->callback([opts, &ctx] {
    const Status s = run_import_autoware(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("import-autoware", s);
  });
}

}  // namespace fleetmap::tools
