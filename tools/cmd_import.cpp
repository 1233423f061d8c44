// fleetmap import: a survey PCD/PLY file into a map's tiles (mapserver/map_importer.hpp).
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "mapserver/map_frame.hpp"
#include "mapserver/map_importer.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "mapserver/ply_reader.hpp"
#include "mapserver/survey_viewpoints.hpp"
#include "storage/tile_codec.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/sensor_csv.hpp"
#include "tools/progress_reporter.hpp"

namespace fleetmap::tools {

namespace {

struct ImportOptions {
  std::string input;
  std::string dataset_dir;  // --dataset: DIR/prior_map.pcd with the dataset's origin
  std::string db;
  std::string map = "default";
  std::string origin;
  double tile_size_m = std::numeric_limits<double>::quiet_NaN();  // NaN: not given
  double voxel_m = 0.0;                                           // 0: no downsampling
  std::string utm_zone;
  std::string offset;
  bool merge = false;
  std::size_t memory_mb = 256;
  std::string temp_dir;
  std::string author = "import";
  std::string message;
  std::string viewpoints;  // --viewpoints: "" the dataset's when it has them, "none" off
  std::size_t viewpoints_per_tile = kDefaultTileViewpoints;
  bool json = false;
};

// SIGINT / SIGTERM end the import at the next chunk or tile, through the
// normal error path: the transaction rolls back and the spill files go. The
// handler restores the default, so a second signal ends the process at once.
volatile std::sig_atomic_t g_stop_signal = 0;

extern "C" void on_stop_signal(int signal_number) {
  g_stop_signal = signal_number;
  std::signal(signal_number, SIG_DFL);
}

bool ends_with(const std::string& s, const std::string& suffix) {
  if (s.size() < suffix.size()) return false;
  for (std::size_t i = 0; i < suffix.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(s[s.size() - suffix.size() + i])) != suffix[i]) return false;
  }
  return true;
}

Result<std::unique_ptr<PointStream>> open_input(const std::string& path) {
  if (ends_with(path, ".ply")) return open_ply_point_stream(path);
  if (ends_with(path, ".pcd")) {
    FLEETMAP_ASSIGN_OR_RETURN(auto reader, PcdStreamReader::open(path));
    return std::unique_ptr<PointStream>(std::move(reader));
  }
  return InvalidArgument("'" + path + "': unknown point file type (expected .pcd or .ply)");
}

// The importer's progress on a terminal (tools/progress_reporter.hpp):
// points read of those the file declares, then tiles written (their total
// is known only when the merge ends).
class ImportProgressLine {
 public:
  void update(const ImportProgress& p) {
    if (p.phase == ImportProgress::Phase::kReading) {
      if (!reading_) reading_.emplace("import: reading", "M points", static_cast<double>(p.points_declared) * 1e-6);
      reading_->update(static_cast<double>(p.points_read) * 1e-6);
    } else {
      reading_.reset();
      if (!writing_) writing_.emplace("import: writing", "tiles", 0.0);
      writing_->update(static_cast<double>(p.tiles_written));
    }
  }
  void finish() {
    reading_.reset();
    writing_.reset();
  }

 private:
  std::optional<ProgressReporter> reading_, writing_;
};

// --dataset DIR: the dataset's prior map, georeferenced by its metadata.json
// (docs/dataset-format.md); an explicit --origin must agree with it.
Status resolve_dataset(ImportOptions& o) {
  if (o.dataset_dir.empty() == o.input.empty()) return InvalidArgument("give either a point file or --dataset DIR");
  if (o.dataset_dir.empty()) return Status::Ok();
  FLEETMAP_ASSIGN_OR_RETURN(const dataset::DatasetMetadata meta, dataset::read_dataset_metadata(o.dataset_dir));
  o.input = o.dataset_dir + "/" + dataset::files::kPriorMap;
  char origin[96];
  std::snprintf(origin, sizeof origin, "%.10f,%.10f,%.4f", meta.origin.lat_deg, meta.origin.lon_deg, meta.origin.alt_m);
  if (o.origin.empty()) o.origin = origin;
  if (o.message.empty()) o.message = "import dataset " + o.dataset_dir;
  return Status::Ok();
}

// --viewpoints FILE: where the survey saw from (map frame), kept per tile.
// With --dataset the dataset's prior_map_viewpoints.csv by default.
Result<std::shared_ptr<const SurveyViewpoints>> resolve_viewpoints(const ImportOptions& o) {
  if (o.viewpoints == "none") return std::shared_ptr<const SurveyViewpoints>();
  const bool by_default = o.viewpoints.empty();
  if (by_default && o.dataset_dir.empty()) return std::shared_ptr<const SurveyViewpoints>();
  const std::string path = by_default ? o.dataset_dir + "/" + dataset::files::kPriorMapViewpoints : o.viewpoints;
  Result<SurveyViewpoints> loaded = SurveyViewpoints::load_csv(path);
  if (!loaded.ok()) {
    if (by_default && loaded.status().code() == StatusCode::kNotFound) return std::shared_ptr<const SurveyViewpoints>();
    return loaded.status();
  }
  return std::make_shared<const SurveyViewpoints>(std::move(loaded).value());
}

Status run_import(ImportOptions o) {
  FLEETMAP_RETURN_IF_ERROR(resolve_dataset(o));
  ImportSettings s;
  s.map_name = o.map;
  FLEETMAP_ASSIGN_OR_RETURN(s.viewpoints, resolve_viewpoints(o));
  s.viewpoints_per_tile = o.viewpoints_per_tile;
  if (!o.origin.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(Wgs84 origin, parse_lat_lon(o.origin));
    s.origin = GeoOrigin{origin.lat_deg, origin.lon_deg, origin.alt_m};
  }
  if (!std::isnan(o.tile_size_m)) s.tile_size_m = o.tile_size_m;
  if (o.voxel_m != 0.0) s.voxel_m = o.voxel_m;
  if (!o.utm_zone.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(auto zone, parse_utm_zone(o.utm_zone));
    s.frame = InputFrame::kUtm;
    s.utm_zone = zone.first;
    s.utm_northern = zone.second;
  }
  if (!o.offset.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(auto v, parse_number_list(o.offset, 2, 3, "--offset E,N[,U]"));
    s.offset_m = Eigen::Vector3d(v[0], v[1], v.size() > 2 ? v[2] : 0.0);
  }
  s.merge_existing = o.merge;
  s.partition.memory_budget_bytes = o.memory_mb << 20;
  s.partition.temp_dir = o.temp_dir;
  s.author = o.author;
  s.message = o.message;
  ImportProgressLine progress;
  s.progress = [&progress](const ImportProgress& p) { progress.update(p); };

  s.stop_requested = [] { return g_stop_signal != 0; };

  FLEETMAP_ASSIGN_OR_RETURN(auto input, open_input(o.input));
  // A failed import into a database this run created removes it again, so a
  // typo does not leave an empty database that later commands take for a map.
  struct stat st {};
  const bool new_database = o.db.find("://") == std::string::npos && ::stat(o.db.c_str(), &st) != 0;
  FLEETMAP_ASSIGN_OR_RETURN(auto store, open_store_uri(o.db, /*create=*/true));
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  auto imported = import_points(*store, *input, s);
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (!imported.ok()) {
    if (!new_database) return imported.status().with_context("import " + o.input + " (database unchanged)");
    store.reset();
    for (const char* suffix : {"", "-wal", "-shm", "-journal"}) std::remove((o.db + suffix).c_str());
    return imported.status().with_context("import " + o.input + " (no database created)");
  }
  const ImportReport& r = imported.value();
  progress.finish();

  const double points_per_s = r.read_seconds + r.write_seconds > 0
                                  ? static_cast<double>(r.points_read) / (r.read_seconds + r.write_seconds)
                                  : 0.0;
  if (o.json) {
    nlohmann::json j = {
        {"map", r.map.name},
        {"map_created", r.map_created},
        {"origin", {r.map.origin.lat_deg, r.map.origin.lon_deg, r.map.origin.alt_m}},
        {"tile_size_m", r.map.tile_size_m},
        {"input", o.input},
        {"format", r.input_format},
        {"points_read", r.points_read},
        {"points_skipped_nan", r.points_skipped_nan},
        {"points_stored", r.points_stored},
        {"tiles_created", r.tiles_created},
        {"tiles_updated", r.tiles_updated},
        {"tiles_unchanged", r.tiles_unchanged},
        {"blob_bytes", r.blob_bytes},
        {"spilled_runs", r.partition.runs_spilled},
        {"spilled_bytes", r.partition.bytes_spilled},
        {"revision_before", r.revision_before},
        {"revision_after", r.revision_after},
        {"read_seconds", r.read_seconds},
        {"write_seconds", r.write_seconds},
        {"points_per_second", points_per_s},
    };
    std::cout << j.dump(2) << "\n";
    return Status::Ok();
  }
  std::printf("imported %s (%s) into map '%s'%s\n", o.input.c_str(), r.input_format.c_str(), r.map.name.c_str(),
              r.map_created ? " (new map)" : "");
  std::printf("  origin         %.9f, %.9f, %.3f  tile size %.1f m\n", r.map.origin.lat_deg, r.map.origin.lon_deg,
              r.map.origin.alt_m, r.map.tile_size_m);
  std::printf("  points         %llu read, %llu NaN skipped, %llu stored\n",
              static_cast<unsigned long long>(r.points_read), static_cast<unsigned long long>(r.points_skipped_nan),
              static_cast<unsigned long long>(r.points_stored));
  std::printf("  tiles          %llu created, %llu updated, %llu unchanged; %llu blob bytes (%.2f B/point)\n",
              static_cast<unsigned long long>(r.tiles_created), static_cast<unsigned long long>(r.tiles_updated),
              static_cast<unsigned long long>(r.tiles_unchanged), static_cast<unsigned long long>(r.blob_bytes),
              r.points_stored ? static_cast<double>(r.blob_bytes) / static_cast<double>(r.points_stored) : 0.0);
  std::printf("  revision       %lld -> %lld\n", static_cast<long long>(r.revision_before),
              static_cast<long long>(r.revision_after));
  std::printf("  spill          %llu runs, %llu bytes (budget %zu MiB)\n",
              static_cast<unsigned long long>(r.partition.runs_spilled),
              static_cast<unsigned long long>(r.partition.bytes_spilled), o.memory_mb);
  std::printf("  time           %.2f s read + %.2f s write = %.0f points/s\n", r.read_seconds, r.write_seconds,
              points_per_s);
  return Status::Ok();
}

}  // namespace

void add_import_command(CLI::App& app, CommandContext& ctx) {
  auto opts = std::make_shared<ImportOptions>();
  CLI::App* cmd = app.add_subcommand("import", "Import a survey point cloud (PCD or PLY) into a map's tiles");
  cmd->footer(
      "Points are east-north-up metres from --origin, or UTM with --utm (plus --offset), converted point by\n"
      "point in double. PCD ascii/binary stream with bounded memory (--memory-mb); binary_compressed and PLY\n"
      "are held in memory. All tiles are committed in one transaction: a bad file (missing fields, inf values,\n"
      "a header that lies, a truncated file) leaves the database untouched. Points with NaN x/y/z are skipped\n"
      "and counted (PCL's 'not dense' convention). Re-importing replaces tiles; identical tiles are kept.");
  cmd->add_option("file", opts->input, "Point file: .pcd or .ply (or use --dataset)");
  cmd->add_option("--dataset", opts->dataset_dir,
                  "Import a dataset's prior_map.pcd with the origin from its metadata.json");
  cmd->add_option("--db", opts->db, "Map database (a path: SQLite, created if missing)")->required();
  cmd->add_option("--map", opts->map, "Map name")->capture_default_str();
  cmd->add_option("--origin", opts->origin,
                  "Map origin LAT,LON[,ALT] (WGS84, ellipsoidal m). Required by a map's first import; later imports "
                  "must match it");
  cmd->add_option("--tile-size", opts->tile_size_m, "Tile edge in metres for a new map (default 20)")
      ->check(CLI::Range(0.5, 10000.0));
  cmd->add_option("--voxel", opts->voxel_m, "Voxel-downsample every tile to this edge in metres");
  cmd->add_option("--utm", opts->utm_zone,
                  "Points are UTM easting,northing,height in this zone (e.g. 32N); converted point by point in double");
  cmd->add_option("--offset", opts->offset, "E,N[,U] metres added to every point first (e.g. a UTM offset)");
  cmd->add_flag("--merge", opts->merge, "Add points to existing tiles instead of replacing them");
  cmd->add_option("--memory-mb", opts->memory_mb, "Memory budget of the tile partitioner in MiB (1 to 1048576)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1 << 20));
  cmd->add_option("--temp-dir", opts->temp_dir, "Where spill runs go (default: the system temp dir)");
  cmd->add_option("--author", opts->author, "Author recorded in the tile versions")->capture_default_str();
  cmd->add_option("--message", opts->message, "Version message (default: 'import FILE')");
  cmd->add_option("--viewpoints", opts->viewpoints,
                  "Where the survey saw from: CSV x_m,y_m,z_m,max_range_m in the map frame, one line a sweep in path "
                  "order (default with --dataset: its prior_map_viewpoints.csv; none: no viewpoints). Each tile "
                  "keeps those in range, so change detection knows what the survey could not see");
  cmd->add_option("--viewpoints-per-tile", opts->viewpoints_per_tile, "Viewpoints a tile keeps, spread along the path")
      ->capture_default_str()
      ->check(CLI::Range(std::size_t{1}, std::size_t{kMaxTileViewpoints}));
  cmd->add_flag("--json", opts->json, "Print the report as JSON");
  cmd->callback([opts, &ctx] {
    const Status s = run_import(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("import", s);
  });
}

}  // namespace fleetmap::tools
