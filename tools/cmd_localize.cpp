// fleetmap localize: replays a dataset through one localization method and
// writes the trajectory (CSV with status columns, or TUM).
//
// Settings: the method's defaults with what the dataset states, under a
// settings file (--config, docs/configuration.md), under the flags given.
//
// The tile source is chosen here and injected into the localizer: a local
// map database (--db), or a map server (--server) through the robot-side
// TileClient (api/tile_client.hpp: memory LRU, optional disk cache, ETag
// revalidation, prefetch along the motion, offline mode). Both give the same
// trajectory: the localizer sees the same tiles either way.
//
// Fault injection for robustness runs: --gnss-outage T,D hides GNSS fixes in
// [T, T+D); --drop-scans T,D hides scans there; --hide-tiles IX,IY[;IX,IY]
// makes those tiles missing from the map.
//
// Map-mismatch detection (--detect-mismatch, implied by --report): tiles in
// view are judged while localizing and tiles judged broken are left out of
// the match. --report stores the reports: straight into the --db store, or
// with --server through the robot's outbox (api/report_uploader.hpp, which
// survives server outages). --mismatch-log writes them as JSON lines too.
// Where the map was seen from comes with its tiles (TileCloud::viewpoints);
// --survey-viewpoints gives a map-wide list for tiles that carry none
// (mapserver/survey_viewpoints.hpp): by default the dataset's
// prior_map_viewpoints.csv when it has one; "none" turns both off.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <variant>

#include "api/json_io.hpp"
#include "api/report_uploader.hpp"
#include "api/tile_client.hpp"
#include "localizer/localizer_pipeline.hpp"
#include "localizer/trajectory_io.hpp"
#include "mapserver/store_tile_source.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/sensor_csv.hpp"
#include "tools/loam_replay.hpp"
#include "tools/localize_settings.hpp"
#include "tools/motion_prefetcher.hpp"
#include "tools/partial_output_file.hpp"
#include "tools/prefetched_stream.hpp"
#include "tools/progress_reporter.hpp"
#include "tools/sensor_replay.hpp"

namespace fleetmap::tools {
namespace {

struct LocalizeOptions {
  std::string dataset;
  std::string db;
  std::string server;     // http://HOST:PORT (instead of --db)
  std::string token;      // bearer secret; default: $FLEETMAP_TOKEN
  std::string cache_dir;  // the client's on-disk tile cache (optional)
  std::string map = "default";
  std::string method;  // empty: the settings file's, else ndt++
  std::string config;  // settings file (TOML)
  std::string out;
  std::string format = "csv";
  std::string gnss_outage;  // "T,D"
  std::string drop_scans;   // "T,D"
  std::string hide_tiles;   // "ix,iy;ix,iy"
  double duration_s = 0.0;  // 0: all
  int threads = 2;
  double ndt_covariance_scale = -1.0;
  double leaf_m = -1.0;
  bool no_deskew = false;
  bool scans_at_start = false;
  bool json = false;
  double loam_heading_distance_m = -1.0;  // loam: < 0 default, 0 receiver heading
  bool loam_no_imu = false;
  bool loam_no_motion_prior = false;
  std::string loam_sweep_log;
  bool detect_mismatch = false;
  bool no_overlap = false;
  bool report = false;
  std::string robot_id = "replay";
  std::string report_queue;            // --server: the outbox file (default OUT.reports.sqlite)
  std::string mismatch_log;            // JSON lines of every report
  std::string survey_viewpoints;       // "" the dataset's, "none" off
  double ok_report_interval_s = -1.0;  // < 0: the settings' own
};

// A TileSource that hides some tiles of another one (a missing-tile test).
class HidingTileSource final : public TileSource {
 public:
  HidingTileSource(TileSource& inner, std::set<TileKey> hidden) : inner_(inner), hidden_(std::move(hidden)) {}
  const MapInfo& map() const override { return inner_.map(); }
  Result<std::shared_ptr<const LoadedTile>> fetch(TileKey key) override {
    if (hidden_.count(key)) return NotFound("tile hidden by --hide-tiles");
    return inner_.fetch(key);
  }
  Result<std::vector<TileKey>> keys_in(const TileKeyRange& range) override {
    FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileKey> keys, inner_.keys_in(range));
    std::vector<TileKey> out;
    for (const TileKey& k : keys) {
      if (!hidden_.count(k)) out.push_back(k);
    }
    return out;
  }

 private:
  TileSource& inner_;
  std::set<TileKey> hidden_;
};

struct OpenedSource {
  std::shared_ptr<TileStore> store;
  std::unique_ptr<TileSource> source;
  api::TileClient* client = nullptr;  // == source when it came from --server
};

// The injection point for tile sources: the store itself (--db) or the map
// server through the robot-side client (--server).
Result<OpenedSource> open_tile_source(const LocalizeOptions& o, double prefetch_corridor_m) {
  OpenedSource s;
  if (!o.server.empty()) {
    api::TileClientSettings settings;
    settings.server_url = o.server;
    settings.map_name = o.map;
    settings.token = tools::token_or_environment(o.token);
    settings.disk_cache_dir = o.cache_dir;
    settings.prefetch_corridor_m = prefetch_corridor_m;
    FLEETMAP_ASSIGN_OR_RETURN(auto client, api::TileClient::connect(std::move(settings)));
    s.client = client.get();
    s.source = std::move(client);
    return s;
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto store, open_store_uri(o.db, /*create=*/false));
  s.store = std::move(store);
  FLEETMAP_ASSIGN_OR_RETURN(auto source, StoreTileSource::open(s.store, o.map));
  s.source = std::move(source);
  return s;
}

Result<std::pair<double, double>> parse_window(const std::string& text, const char* what) {
  FLEETMAP_ASSIGN_OR_RETURN(auto v, parse_number_list(text, 2, 2, what));
  if (!(v[1] >= 0.0)) return InvalidArgument(std::string(what) + ": duration must be >= 0");
  return std::make_pair(v[0], v[0] + v[1]);
}

// A sensor file with only its header is a sensor without data (the dataset
// format allows it): an error for a sensor the method cannot run without, a
// warning for one it can. Every method starts from the first GNSS fix.
Status check_method_sensors(const dataset::DatasetReader& reader, LocalizerMethod method, bool loam_uses_imu) {
  const std::string name = method_name(method);
  if (reader.gnss().empty()) {
    return FailedPrecondition(reader.path(dataset::files::kGnss) + " holds no fixes: method " + name +
                              " starts from the first GNSS fix");
  }
  const bool needs_imu = method == LocalizerMethod::kImu || method == LocalizerMethod::kNdtPlusPlus ||
                         method == LocalizerMethod::kNdtPlusPlusWheel;
  if (reader.imu().empty()) {
    if (needs_imu) {
      return FailedPrecondition(reader.path(dataset::files::kImu) + " holds no samples: method " + name +
                                " integrates the IMU (ndt+, gnss and loam --loam-no-imu run without it)");
    }
    if (method == LocalizerMethod::kLoam && loam_uses_imu) {
      std::fprintf(stderr, "fleetmap localize: warning: %s holds no samples: loam runs without the IMU\n",
                   reader.path(dataset::files::kImu).c_str());
    } else {
      std::fprintf(stderr, "fleetmap localize: warning: %s holds no samples (method %s does not use it)\n",
                   reader.path(dataset::files::kImu).c_str(), name.c_str());
    }
  }
  const bool needs_scans = method_uses_map(method) || method == LocalizerMethod::kLoam;
  if (needs_scans && reader.scans().size() == 0) {
    return FailedPrecondition(reader.path(dataset::files::kScans) + " holds no scans: method " + name +
                              " matches lidar scans");
  }
  if (method == LocalizerMethod::kNdtPlusPlusWheel && reader.wheel().empty()) {
    std::fprintf(stderr, "fleetmap localize: warning: %s holds no samples: ndt++w runs as ndt++ without wheel speed\n",
                 reader.path(dataset::files::kWheel).c_str());
  }
  return Status::Ok();
}

// The flags given on the command line, over the defaults and the settings file.
void apply_localize_flags(const LocalizeOptions& o, LocalizerSettings& settings) {
  if (o.ndt_covariance_scale > 0.0) settings.ndt_covariance_scale = o.ndt_covariance_scale;
  if (o.leaf_m > 0.0) settings.scan.leaf_size_m = o.leaf_m;
  if (o.no_deskew) settings.scan.deskew = false;
  if (o.detect_mismatch || o.report || !o.mismatch_log.empty()) settings.detect_mismatch = true;
  if (o.no_overlap) settings.overlap_mismatch = false;
  settings.mismatch.robot_id = o.robot_id;
  if (o.ok_report_interval_s >= 0.0) settings.mismatch.ok_report_interval_s = o.ok_report_interval_s;
}

Status run_localize(LocalizeOptions o) {
  std::optional<SettingsFile> file;
  if (!o.config.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(file, SettingsFile::read(o.config));
  }
  if (o.method.empty()) o.method = file ? file->localize_method().value_or("ndt++") : "ndt++";
  const auto method = parse_method(o.method);
  if (!method) return InvalidArgument("unknown method '" + o.method + "' (gnss, imu, ndt+, ndt++, ndt++w, loam)");
  TrajectoryFormat format;
  if (o.format == "csv") {
    format = TrajectoryFormat::kCsv;
  } else if (o.format == "tum") {
    format = TrajectoryFormat::kTum;
  } else {
    return InvalidArgument("--format must be csv or tum");
  }
  std::optional<std::pair<double, double>> gnss_outage, scan_drop;
  if (!o.gnss_outage.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(gnss_outage, parse_window(o.gnss_outage, "--gnss-outage"));
  }
  if (!o.drop_scans.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(scan_drop, parse_window(o.drop_scans, "--drop-scans"));
  }
  std::set<TileKey> hidden;
  if (!o.hide_tiles.empty()) {
    std::size_t start = 0;
    while (start <= o.hide_tiles.size()) {
      const std::size_t end = std::min(o.hide_tiles.find(';', start), o.hide_tiles.size());
      FLEETMAP_ASSIGN_OR_RETURN(TileKey key, parse_tile_key(o.hide_tiles.substr(start, end - start)));
      hidden.insert(key);
      start = end + 1;
    }
  }

  FLEETMAP_ASSIGN_OR_RETURN(auto reader, dataset::DatasetReader::open(o.dataset));
  const dataset::DatasetMetadata& meta = reader.metadata();
  FLEETMAP_RETURN_IF_ERROR(check_method_sensors(reader, *method, !o.loam_no_imu));
  // The defaults with what the recording states < the settings file < the
  // flags given. loam takes the file's [loam] tables (run_loam_replay).
  LocalizerSettings settings = localizer_settings_for_dataset(meta, *method, o.threads);
  if (file && *method != LocalizerMethod::kLoam) FLEETMAP_RETURN_IF_ERROR(file->apply_to(settings));
  settings.method = *method;
  apply_localize_flags(o, settings);

  OpenedSource opened;
  std::unique_ptr<HidingTileSource> hiding;
  TileSource* tiles = nullptr;
  GeoOrigin origin = meta.origin;
  std::optional<MotionPrefetcher> prefetcher;
  if (method_uses_map(*method)) {
    if (o.db.empty() == o.server.empty()) {
      return InvalidArgument(std::string("method ") + o.method + " needs a map: --db MAP.db or --server URL");
    }
    FLEETMAP_ASSIGN_OR_RETURN(opened, open_tile_source(o, settings.window.load_radius_m));
    tiles = opened.source.get();
    if (opened.client) {
      prefetcher.emplace(*opened.client, /*horizon_s=*/10.0, settings.window.replan_distance_m);
    }
    if (!hidden.empty()) {
      hiding = std::make_unique<HidingTileSource>(*tiles, hidden);
      tiles = hiding.get();
    }
    const GeoOrigin& mo = tiles->map().origin;
    if (std::abs(mo.lat_deg - origin.lat_deg) > 1e-8 || std::abs(mo.lon_deg - origin.lon_deg) > 1e-8 ||
        std::abs(mo.alt_m - origin.alt_m) > 1e-3) {
      return FailedPrecondition("map '" + o.map +
                                "' has another georeference than the dataset; import the "
                                "dataset's prior map with `fleetmap import --dataset` so both share one frame");
    }
  }
  FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(origin));
  if (*method == LocalizerMethod::kLoam) {
    // repair's LoamLocalizer, which the map localizer cannot depend on (tools/loam_replay.hpp).
    LoamReplayOptions lo;
    lo.out = o.out;
    lo.format = format;
    lo.duration_s = o.duration_s;
    lo.threads = o.threads;
    lo.scans_at_start = o.scans_at_start;
    lo.json = o.json;
    lo.gnss_outage = gnss_outage;
    lo.scan_drop = scan_drop;
    lo.heading_alignment_distance_m = o.loam_heading_distance_m;
    lo.use_imu = !o.loam_no_imu;
    lo.motion_prior = !o.loam_no_motion_prior;
    lo.sweep_log = o.loam_sweep_log;
    lo.settings_file = file ? &*file : nullptr;
    return run_loam_replay(reader, frame, lo);
  }

  if (settings.detect_mismatch) {
    FLEETMAP_RETURN_IF_ERROR(load_survey_viewpoints(o.dataset, o.survey_viewpoints, settings.mismatch));
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto localizer, Localizer::create(settings, frame, tiles));

  // Where reports go: the store (--db), the outbox to the server (--server), a log.
  std::unique_ptr<api::ReportUploader> uploader;
  if (o.report && opened.client) {
    api::ReportUploaderSettings us;
    us.server_url = o.server;
    us.map_name = o.map;
    us.token = tools::token_or_environment(o.token);
    us.queue_path = o.report_queue.empty() ? o.out + ".reports.sqlite" : o.report_queue;
    FLEETMAP_ASSIGN_OR_RETURN(uploader, api::ReportUploader::open(std::move(us)));
    uploader->start();
  }
  // Like the trajectory, the log appears under its name only once the run completed.
  std::optional<PartialOutputFile> mismatch_log_file;
  std::ofstream* mismatch_log = nullptr;
  if (!o.mismatch_log.empty()) {
    mismatch_log_file.emplace(o.mismatch_log);
    FLEETMAP_RETURN_IF_ERROR(mismatch_log_file->status());
    mismatch_log = &mismatch_log_file->stream();
  }
  std::size_t reports_stored = 0, report_errors = 0;
  std::set<TileKey> broken_reported;
  if (settings.detect_mismatch) {
    localizer->set_report_sink([&](const MismatchReport& r) {
      if (r.detail_json.find("\"judgement\":\"broken\"") != std::string::npos) broken_reported.insert(r.key);
      if (mismatch_log != nullptr) {
        // The report as the server's API writes it, with its detail parsed.
        nlohmann::json j = api::to_json(r);
        j["detail"] = nlohmann::json::parse(r.detail_json);
        j.erase("detail_json");
        *mismatch_log << j.dump() << "\n";
      }
      if (!o.report) return;
      Status st;
      if (uploader) {
        st = uploader->enqueue(r).status();
      } else if (opened.store) {
        MismatchReport stored = r;
        stored.author = o.robot_id;
        st = opened.store->add_report(tiles->map().id, stored).status();
      }
      if (st.ok()) {
        ++reports_stored;
      } else if (report_errors++ < 5) {
        std::fprintf(stderr, "fleetmap localize: warning: report not stored: %s\n", st.to_string().c_str());
      }
    });
  }

  PartialOutputFile out_file(o.out);
  FLEETMAP_RETURN_IF_ERROR(out_file.status());
  std::ofstream& out = out_file.stream();
  write_trajectory_header(out, format, o.method);

  dataset::StreamOptions stream_options;
  stream_options.scans_at_sweep_end = !o.scans_at_start;  // causal: a sweep is delivered when complete
  auto recorded = reader.stream(stream_options);
  // Decoding the next sweep beside localizing this one (same messages).
  std::optional<dataset::PrefetchedStream> prefetched;
  if (!o.no_overlap) prefetched.emplace(*recorded);
  dataset::SensorStream* stream = prefetched ? &*prefetched : recorded.get();
  const double t0 = reader.start_s();
  const ReplayWindow window{t0, o.duration_s > 0.0 ? t0 + o.duration_s : reader.end_s() + 1.0, gnss_outage, scan_drop};
  double max_processing_s = 0.0, sum_processing_s = 0.0;
  const auto wall_start = std::chrono::steady_clock::now();
  ProgressReporter progress("localize", "s of data",
                            (o.duration_s > 0.0 ? std::min(t0 + o.duration_s, reader.end_s()) : reader.end_s()) - t0);
  FLEETMAP_ASSIGN_OR_RETURN(const ReplayCounts counts,
                            replay_stream(*stream, window, *localizer, [&](const PoseEstimate& e) {
                              progress.update(e.stamp_s - t0);
                              if (prefetcher) prefetcher->on_estimate(e);
                              write_trajectory_row(out, format, e);
                              max_processing_s = std::max(max_processing_s, e.processing_s);
                              sum_processing_s += e.processing_s;
                            }));
  progress.finish();
  const std::size_t outputs = counts.outputs;
  localizer->finish_mismatch();
  std::size_t reports_pending = 0;
  if (uploader) {
    (void)uploader->flush();  // what the server did not take stays queued on disk
    if (auto pending = uploader->pending(); pending.ok()) reports_pending = *pending;
    uploader->stop();
  }
  if (outputs == 0) {
    return FailedPrecondition("no pose was estimated over " + std::to_string(counts.last_stamp_s - t0) +
                              " s of the dataset (" + std::to_string(counts.scans) + " scans, " +
                              std::to_string(counts.input_errors) + " malformed messages); " + o.out + " not written");
  }
  FLEETMAP_RETURN_IF_ERROR(out_file.commit());
  if (mismatch_log_file) FLEETMAP_RETURN_IF_ERROR(mismatch_log_file->commit());
  const ImuGateCounts& imu_gate = localizer->imu_gate_counts();
  if (imu_gate.rejected() > 0) {
    std::fprintf(stderr,
                 "fleetmap localize: warning: %zu IMU samples refused (%zu beyond the physical limits, %zu "
                 "single-sample spikes); the trajectory's rows after them carry flag %u\n",
                 imu_gate.rejected(), imu_gate.beyond_limits, imu_gate.spikes, static_cast<unsigned>(kFlagImuRejected));
  }
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  const double replayed_s = counts.last_stamp_s - t0;

  nlohmann::json summary = {
      {"method", o.method},
      {"out", o.out},
      {"replayed_s", replayed_s},
      {"wall_s", wall_s},
      {"x_realtime", wall_s > 0.0 ? replayed_s / wall_s : 0.0},
      {"scans", counts.scans},
      {"outputs", outputs},
      {"resets", localizer->resets()},
      {"input_errors", counts.input_errors},
      {"hidden_gnss_fixes", counts.hidden_gnss},
      {"hidden_scans", counts.hidden_scans},
      {"mean_processing_ms", outputs > 0 ? 1e3 * sum_processing_s / static_cast<double>(outputs) : 0.0},
      {"max_processing_ms", 1e3 * max_processing_s},
  };
  nlohmann::json statuses;
  for (int i = 0; i < 5; ++i) statuses[status_name(static_cast<LocalizerStatus>(i))] = counts.status_counts[i];
  summary["status_counts"] = statuses;
  summary["imu_gate"] = {{"accepted", imu_gate.accepted},
                         {"rejected", imu_gate.rejected()},
                         {"rejected_beyond_limits", imu_gate.beyond_limits},
                         {"rejected_spikes", imu_gate.spikes}};
  if (method_uses_map(*method)) {
    const MapWindowStatus ms = localizer->map_status();
    summary["map"] = {{"resident_tiles", ms.resident_tiles},
                      {"loads", ms.loads},
                      {"unloads", ms.unloads},
                      {"failed_tiles", ms.failed_tiles},
                      {"target_cells", ms.target_cells}};
  }
  if (const TileMismatchMonitor* monitor = localizer->mismatch_monitor()) {
    const MismatchTotals& t = monitor->totals();
    nlohmann::json broken = nlohmann::json::array();
    for (const TileKey& k : broken_reported) broken.push_back({k.ix, k.iy});
    summary["mismatch"] = {
        {"scans", t.scans},
        {"survey_viewpoints", settings.mismatch.survey_viewpoints ? settings.mismatch.survey_viewpoints->size() : 0},
        {"tile_windows_judged", t.windows_judged},
        {"tile_windows_unposed", t.windows_unposed},
        {"tile_windows_shift_explained", t.windows_shift_explained},
        {"reports", t.reports},
        {"reports_suspect", t.reports_suspect},
        {"reports_broken", t.reports_broken},
        {"broken_events", t.broken_events},
        {"cleared_events", t.cleared_events},
        {"tiles_reported_broken", broken},
        {"reports_stored", reports_stored},
        {"reports_pending_upload", reports_pending},
        {"report_errors", report_errors},
        {"mean_ms_per_scan", t.scans > 0 ? 1e3 * t.total_s / static_cast<double>(t.scans) : 0.0},
        {"mean_free_space_ms_per_scan", t.scans > 0 ? 1e3 * t.free_space_s / static_cast<double>(t.scans) : 0.0},
        {"mean_survey_view_ms_per_scan", t.scans > 0 ? 1e3 * t.survey_view_s / static_cast<double>(t.scans) : 0.0},
        {"max_ms", 1e3 * t.max_s}};
  }
  if (opened.client) {
    const api::TileClientStats cs = opened.client->stats();
    summary["tile_client"] = {{"server", o.server},
                              {"online", !opened.client->degraded()},
                              {"downloads", cs.downloads},
                              {"bytes_downloaded", cs.bytes_downloaded},
                              {"memory_hits", cs.memory_hits},
                              {"revalidated", cs.revalidated},
                              {"disk_hits", cs.disk_hits},
                              {"prefetched", cs.prefetched},
                              {"offline_served", cs.offline_served},
                              {"failures", cs.failures}};
  }
  if (o.json) {
    std::printf("%s\n", summary.dump(2).c_str());
  } else {
    std::printf("%s: %zu outputs over %.1f s in %.2f s wall (%.1fx real time), %d resets, mean %.2f ms per output\n",
                o.method.c_str(), outputs, replayed_s, wall_s, wall_s > 0.0 ? replayed_s / wall_s : 0.0,
                localizer->resets(), outputs > 0 ? 1e3 * sum_processing_s / static_cast<double>(outputs) : 0.0);
    std::printf("status:");
    for (int i = 0; i < 5; ++i)
      std::printf(" %s=%zu", status_name(static_cast<LocalizerStatus>(i)), counts.status_counts[i]);
    std::printf("\n");
    std::printf("imu: %zu samples accepted, %zu refused (%zu beyond the physical limits, %zu single-sample spikes)\n",
                imu_gate.accepted, imu_gate.rejected(), imu_gate.beyond_limits, imu_gate.spikes);
    if (summary.contains("mismatch")) {
      const auto& m = summary["mismatch"];
      std::printf(
          "mismatch: %zu reports (%zu suspect, %zu broken), %zu tiles judged broken %s, %zu cleared, "
          "%zu tile-windows not judged (pose disagreed), %zu (misfit explained by a shift along the heading); "
          "%zu stored, %zu pending upload; %.2f ms per scan (%.2f ms ray casting)\n",
          m["reports"].get<std::size_t>(), m["reports_suspect"].get<std::size_t>(),
          m["reports_broken"].get<std::size_t>(), broken_reported.size(), m["tiles_reported_broken"].dump().c_str(),
          m["cleared_events"].get<std::size_t>(), m["tile_windows_unposed"].get<std::size_t>(),
          m["tile_windows_shift_explained"].get<std::size_t>(), reports_stored, reports_pending,
          m["mean_ms_per_scan"].get<double>(), m["mean_free_space_ms_per_scan"].get<double>());
    }
    if (opened.client) {
      const api::TileClientStats cs = opened.client->stats();
      std::printf(
          "tiles from %s: %llu downloads (%.1f KiB), %llu prefetched, %llu memory hits, %llu revalidated, "
          "%llu from disk, %llu served offline, %llu failures\n",
          o.server.c_str(), static_cast<unsigned long long>(cs.downloads),
          static_cast<double>(cs.bytes_downloaded) / 1024.0, static_cast<unsigned long long>(cs.prefetched),
          static_cast<unsigned long long>(cs.memory_hits), static_cast<unsigned long long>(cs.revalidated),
          static_cast<unsigned long long>(cs.disk_hits), static_cast<unsigned long long>(cs.offline_served),
          static_cast<unsigned long long>(cs.failures));
    }
  }
  return Status::Ok();
}

}  // namespace

void add_localize_command(CLI::App& app, CommandContext& ctx) {
  auto o = std::make_shared<LocalizeOptions>();
  CLI::App* cmd =
      app.add_subcommand("localize", "Replay a dataset through a localization method; write the trajectory");
  cmd->add_option("--dataset", o->dataset, "Dataset directory")->required();
  CLI::Option* db = cmd->add_option("--db", o->db, "Map database (ndt+, ndt++, ndt++w need it or --server)");
  CLI::Option* server =
      cmd->add_option("--server", o->server, "Map server URL (http://HOST:PORT): fetch tiles through the client");
  db->excludes(server);
  cmd->add_option("--token", o->token, "Bearer token for --server (default: $FLEETMAP_TOKEN)")->needs(server);
  cmd->add_option("--cache-dir", o->cache_dir, "On-disk tile cache for --server (kept across runs)")->needs(server);
  cmd->add_option("--map", o->map, "Map name in the database or on the server");
  cmd->add_option("--method", o->method,
                  "gnss | imu | ndt+ | ndt++ | ndt++w | loam (default: the --config file's, else ndt++)");
  cmd->add_option("--config", o->config,
                  "Settings file (TOML, docs/configuration.md; `fleetmap config dump` prints one); flags win");
  cmd->add_option("--loam-heading-distance", o->loam_heading_distance_m,
                  "loam: metres of GNSS track the initial heading is fitted to (0: the receiver's heading)");
  cmd->add_flag("--loam-no-imu", o->loam_no_imu, "loam: no gyro prior or IMU de-skew (constant velocity)");
  cmd->add_flag("--loam-no-motion-prior", o->loam_no_motion_prior,
                "loam: no IMU velocity/bias prior in the registration's degenerate directions");
  cmd->add_option("--loam-sweep-log", o->loam_sweep_log,
                  "loam: write one CSV row per sweep (correspondences, degeneracy, gravity prior, stage times)");
  cmd->add_option("--out", o->out, "Trajectory file to write")->required();
  cmd->add_option("--format", o->format, "csv (with status columns) or tum");
  cmd->add_option("--duration", o->duration_s, "Replay only this many seconds (0: all)");
  cmd->add_option("--threads", o->threads, "Matcher threads (0: all cores)")->check(CLI::NonNegativeNumber);
  cmd->add_option("--ndt-covariance-scale", o->ndt_covariance_scale, "Scale of the NDT Hessian covariance");
  cmd->add_option("--leaf", o->leaf_m, "Scan downsampling leaf in metres");
  cmd->add_flag("--no-deskew", o->no_deskew, "Match sweeps as they come, without motion correction");
  cmd->add_flag("--scans-at-start", o->scans_at_start,
                "Deliver each sweep at its first point's stamp (non-causal) instead of when it is complete");
  cmd->add_option("--gnss-outage", o->gnss_outage, "Hide GNSS fixes in [T, T+D): T,D seconds");
  cmd->add_option("--drop-scans", o->drop_scans, "Hide scans in [T, T+D): T,D seconds");
  cmd->add_option("--hide-tiles", o->hide_tiles, "Tiles to treat as missing: IX,IY[;IX,IY...]");
  cmd->add_flag("--json", o->json, "Print the run summary as JSON");
  cmd->add_flag("--detect-mismatch", o->detect_mismatch,
                "Judge map tiles while localizing and leave broken ones out of the match (ndt++, ndt++w)");
  cmd->add_flag(
      "--no-overlap", o->no_overlap,
      "Run the stages in order: decode after localizing, judge tiles before the next match (same output, slower)");
  cmd->add_flag("--report", o->report,
                "Store mismatch reports: into the --db store, or through the outbox to --server");
  cmd->add_option("--robot-id", o->robot_id, "Robot name in mismatch reports");
  cmd->add_option("--report-queue", o->report_queue,
                  "Outbox file for --report with --server (default OUT.reports.sqlite)")
      ->needs(server);
  cmd->add_option("--mismatch-log", o->mismatch_log, "Write every mismatch report as a JSON line to this file");
  cmd->add_option("--survey-viewpoints", o->survey_viewpoints,
                  "Where the map's survey saw from, for tiles that carry no viewpoints of their own (CSV "
                  "x_m,y_m,z_m,max_range_m; default the dataset's prior_map_viewpoints.csv when present; none: "
                  "ignore all viewpoints)");
  cmd->add_option("--ok-report-interval", o->ok_report_interval_s,
                  "Report a tile judged ok at most every S seconds (0: every judged window, to study the detector; "
                  "default 5)")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([o, &ctx] {
    const Status s = run_localize(*o);
    if (!s.ok()) ctx.exit_code = report_failure("localize", s);
  });
}

}  // namespace fleetmap::tools
