// fleetmap city: generate a city-scale procedural map straight into a store,
// tile by tile in bounded memory (tools/sim/city_map.hpp; docs/scale.md).
#include <csignal>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "mapserver/map_frame.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/progress_reporter.hpp"
#include "tools/sim/city_map.hpp"

namespace fleetmap::tools {

namespace {

struct CityOptions {
  sim::CityMapSettings settings;
  std::string db;
  std::string origin;
  std::vector<int> shift_tiles;  // IX,IY
  bool no_viewpoints = false;
  bool json = false;
};

// SIGINT / SIGTERM end the run after the batch being written: what was
// committed stays, and the same command resumes. A second signal ends the
// process at once.
volatile std::sig_atomic_t g_city_stop = 0;

extern "C" void on_city_stop(int signal_number) {
  g_city_stop = signal_number;
  std::signal(signal_number, SIG_DFL);
}

Status run_city(CityOptions& o) {
  sim::CityMapSettings& s = o.settings;
  if (!o.origin.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(const Wgs84 origin, parse_lat_lon(o.origin));
    s.origin = GeoOrigin{origin.lat_deg, origin.lon_deg, origin.alt_m};
  }
  s.viewpoints = !o.no_viewpoints;
  if (!o.shift_tiles.empty()) {
    if (o.shift_tiles.size() != 2) return InvalidArgument("--shift-tiles takes IX,IY");
    s.shift_tiles_ix = o.shift_tiles[0];
    s.shift_tiles_iy = o.shift_tiles[1];
  }
  FLEETMAP_RETURN_IF_ERROR(sim::validate(s));
  FLEETMAP_ASSIGN_OR_RETURN(auto store, open_store_uri(o.db, /*create=*/true));
  const double total = static_cast<double>(s.tiles_per_side) * s.tiles_per_side;
  ProgressReporter progress("city", "tiles", total);
  sim::CityMapCallbacks callbacks;
  callbacks.progress = [&progress](const sim::CityMapProgress& p) {
    progress.update(static_cast<double>(p.tiles_done));
  };
  callbacks.stop_requested = [] { return g_city_stop != 0; };
  std::signal(SIGINT, on_city_stop);
  std::signal(SIGTERM, on_city_stop);
  auto written = sim::write_city_map(*store, s, callbacks);
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  progress.finish();
  if (!written.ok()) {
    if (written.status().code() == StatusCode::kAborted) {
      return written.status().with_context("the committed batches are kept; run the same command to resume");
    }
    return written.status();
  }
  const sim::CityMapReport& r = *written;
  const double side_m = s.tiles_per_side * s.tile_size_m;
  const double bytes_per_point =
      r.points_written ? static_cast<double>(r.blob_bytes) / static_cast<double>(r.points_written) : 0.0;
  if (o.json) {
    const nlohmann::json j = {
        {"map", r.map.name},
        {"description", r.map.description},
        {"side_m", side_m},
        {"area_km2", side_m * side_m * 1e-6},
        {"resumed", r.resumed},
        {"tiles_written", r.tiles_written},
        {"tiles_skipped", r.tiles_skipped},
        {"points_written", r.points_written},
        {"blob_bytes", r.blob_bytes},
        {"blob_bytes_per_point", bytes_per_point},
        {"batches", r.batches},
        {"max_points_in_flight", r.max_points_in_flight},
        {"seconds", r.seconds},
    };
    std::printf("%s\n", j.dump(2).c_str());
    return Status::Ok();
  }
  std::printf("city map '%s' in %s%s\n", r.map.name.c_str(), o.db.c_str(), r.resumed ? " (resumed)" : "");
  std::printf("  area           %.0f x %.0f m (%.2f km^2), %d x %d tiles of %.0f m\n", side_m, side_m,
              side_m * side_m * 1e-6, s.tiles_per_side, s.tiles_per_side, s.tile_size_m);
  std::printf("  tiles          %llu written, %llu already stored\n", static_cast<unsigned long long>(r.tiles_written),
              static_cast<unsigned long long>(r.tiles_skipped));
  std::printf("  points         %llu (%.2f blob bytes/point, %llu blob bytes)\n",
              static_cast<unsigned long long>(r.points_written), bytes_per_point,
              static_cast<unsigned long long>(r.blob_bytes));
  std::printf("  streaming      %llu transactions of <= %zu tiles, at most %llu points in memory\n",
              static_cast<unsigned long long>(r.batches), s.tiles_per_batch,
              static_cast<unsigned long long>(r.max_points_in_flight));
  std::printf("  time           %.1f s (%.0f points/s)\n", r.seconds,
              r.seconds > 0 ? static_cast<double>(r.points_written) / r.seconds : 0.0);
  return Status::Ok();
}

}  // namespace

void add_city_command(CLI::App& app, CommandContext& ctx) {
  auto o = std::make_shared<CityOptions>();
  CLI::App* cmd = app.add_subcommand("city", "Generate a city-scale procedural map into a store, tile by tile");
  cmd->footer(
      "A street grid of blocks with buildings, ground, street lights and trees, sampled at survey density per\n"
      "tile (not ray-cast), deterministic from --seed. Each batch of tiles is one transaction; memory holds one\n"
      "batch whatever the map's size. Interrupted (Ctrl-C), the same command resumes after the last batch.\n"
      "The default (100 x 100 tiles of 20 m, 35 points/m^2) is 4 km^2 and about 330 M points.");
  cmd->add_option("--db", o->db, "Store: a path (SQLite, created if missing) or a postgresql:// URI")->required();
  cmd->add_option("--map", o->settings.map_name, "Map name")->capture_default_str();
  cmd->add_option("--seed", o->settings.seed, "Generator seed")->capture_default_str();
  cmd->add_option("--tiles-per-side", o->settings.tiles_per_side, "The city is N x N tiles around the origin")
      ->capture_default_str()
      ->check(CLI::Range(1, sim::kMaxCityTilesPerSide));
  cmd->add_option("--shift-tiles", o->shift_tiles, "Move the city's tiles by IX,IY tiles (default: centred)")
      ->delimiter(',');
  cmd->add_flag("--into-existing-map", o->settings.into_existing_map,
                "Add the city to an existing map holding something else (its tiles are kept)");
  cmd->add_option("--tile-size", o->settings.tile_size_m, "Tile edge (m)")->capture_default_str();
  cmd->add_option("--block", o->settings.block_m, "Street grid period: block plus street (m)")->capture_default_str();
  cmd->add_option("--street", o->settings.street_m, "Street width, kerb to kerb plus sidewalks (m)")
      ->capture_default_str();
  cmd->add_option("--density", o->settings.density_per_m2, "Points per m^2 on ground, facades, poles and trees")
      ->capture_default_str();
  cmd->add_option("--roof-density", o->settings.roof_density_per_m2, "Points per m^2 on roofs")->capture_default_str();
  cmd->add_option("--origin", o->origin, "Map origin LAT,LON[,ALT] (default 48.1371,11.5754,519)");
  cmd->add_option("--batch-tiles", o->settings.tiles_per_batch, "Tiles per transaction (and held in memory)")
      ->capture_default_str();
  cmd->add_option("--survey-range", o->settings.survey_range_m, "Range of the survey viewpoints kept per tile (m)")
      ->capture_default_str();
  cmd->add_flag("--no-viewpoints", o->no_viewpoints, "Tiles carry no survey viewpoints");
  cmd->add_flag("--json", o->json, "Print the report as JSON");
  cmd->callback([o, &ctx] {
    const Status s = run_city(*o);
    if (!s.ok()) ctx.exit_code = report_failure("city", s);
  });
}

}  // namespace fleetmap::tools
