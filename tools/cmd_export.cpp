// fleetmap export: a map (or a box of it) into one binary PCD (mapserver/map_exporter.hpp).
#include <cstdio>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "mapserver/map_exporter.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"

namespace fleetmap::tools {

namespace {

struct ExportOptions {
  std::string db;
  std::string out;
  std::string map = "default";
  std::string box;
  std::string latlon_box;
  std::string frame = "enu";
  int utm_zone = 0;
  bool json = false;
};

Status run_export(const ExportOptions& o) {
  ExportSettings s;
  s.map_name = o.map;
  if (!o.box.empty() && !o.latlon_box.empty()) return InvalidArgument("give --box or --latlon-box, not both");
  if (!o.box.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(s.box_m, parse_box(o.box));
  }
  if (!o.latlon_box.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(auto v, parse_number_list(o.latlon_box, 4, 4, "--latlon-box LAT1,LON1,LAT2,LON2"));
    s.box_latlon = LatLonBox{v[0], v[1], v[2], v[3]};
  }
  if (o.frame == "enu") {
    s.frame = ExportFrame::kEnu;
  } else if (o.frame == "utm") {
    s.frame = ExportFrame::kUtm;
  } else {
    return InvalidArgument("--frame must be enu or utm, got '" + o.frame + "'");
  }
  if (o.utm_zone != 0) s.utm_zone = o.utm_zone;

  FLEETMAP_ASSIGN_OR_RETURN(auto store, open_store_uri(o.db, /*create=*/false));
  FLEETMAP_ASSIGN_OR_RETURN(ExportReport r, export_map(*store, o.out, s));
  const std::string frame = r.frame == ExportFrame::kUtm
                                ? "utm zone " + std::to_string(r.utm_zone) + (r.utm_northern ? "N" : "S")
                                : std::string("enu");
  if (o.json) {
    nlohmann::json j = {{"map", r.map.name},
                        {"out", o.out},
                        {"frame", frame},
                        {"xyz_type", r.double_xyz ? "F8" : "F4"},
                        {"tiles", r.tiles_read},
                        {"points", r.points_written},
                        {"bytes", r.bytes_written},
                        {"seconds", r.seconds}};
    std::cout << j.dump(2) << "\n";
    return Status::Ok();
  }
  std::printf("exported map '%s' to %s: %llu points from %llu tiles, %llu bytes, frame %s, x/y/z %s, %.2f s\n",
              r.map.name.c_str(), o.out.c_str(), static_cast<unsigned long long>(r.points_written),
              static_cast<unsigned long long>(r.tiles_read), static_cast<unsigned long long>(r.bytes_written),
              frame.c_str(), r.double_xyz ? "double" : "float", r.seconds);
  return Status::Ok();
}

}  // namespace

void add_export_command(CLI::App& app, CommandContext& ctx) {
  auto opts = std::make_shared<ExportOptions>();
  CLI::App* cmd = app.add_subcommand("export", "Export a map (or a box of it) to a binary PCD");
  cmd->footer(
      "Streams tile by tile into x y z intensity. frame enu: metres from the map origin, F4 when every tile\n"
      "lies within +-8192 m (rounding <= 0.5 mm), else F8. frame utm: easting, northing, height in one zone,\n"
      "always F8. The header's '# fleetmap' comment names the map, origin and frame.");
  cmd->add_option("--db", opts->db, "Map database")->required();
  cmd->add_option("--out", opts->out, "Output .pcd (written to OUT.partial, renamed when complete)")->required();
  cmd->add_option("--map", opts->map, "Map name")->capture_default_str();
  cmd->add_option("--box", opts->box, "Map-frame box MINX,MINY,MAXX,MAXY in metres");
  cmd->add_option("--latlon-box", opts->latlon_box, "WGS84 box LAT1,LON1,LAT2,LON2 (tested per point)");
  cmd->add_option("--frame", opts->frame, "Output coordinates: enu or utm")->capture_default_str();
  cmd->add_option("--utm-zone", opts->utm_zone, "UTM zone for --frame utm (default: the origin's zone)");
  cmd->add_flag("--json", opts->json, "Print the report as JSON");
  cmd->callback([opts, &ctx] {
    const Status s = run_export(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("export", s);
  });
}

}  // namespace fleetmap::tools
