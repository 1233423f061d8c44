// fleetmap bench localize DATASET --db MAP.db: replays a recording through
// the localizer exactly as `fleetmap localize` does (same settings, same
// stream) and prints where the time goes, stage by stage, per scan: median,
// p99 and mean of decode, de-skew, downsample, match (per level), filter,
// mismatch monitor and tile window, with the whole replay's wall and CPU
// time, real-time factor and peak RSS (issue 18's targets).
//
// Stage times come from the localizer itself (ScanStageTimes) and from
// timing the stream's next() (decode) and the on_imu / on_gnss / on_wheel
// calls (the filter's prediction and GNSS updates) between two scans, all
// attributed to the scan that follows them.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "localizer/localizer_pipeline.hpp"
#include "mapserver/store_tile_source.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/localize_settings.hpp"
#include "tools/prefetched_stream.hpp"
#include "tools/sensor_replay.hpp"

namespace fleetmap::tools {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

struct BenchLocalizeOptions {
  std::string dataset;
  std::string db;
  std::string map = "default";
  std::string method = "ndt++w";
  double duration_s = 0.0;
  int threads = 2;
  bool detect_mismatch = false;
  bool no_overlap = false;
  bool json = false;
  std::string per_scan_csv;  // empty: none
  std::string config;        // settings file (TOML), as `localize --config`; empty: none
};

// The stages of the table, in print order.
enum Stage {
  kDecode,
  kDeskew,
  kDownsample,
  kTileWindow,
  kMatch,
  kMatchLevel0,
  kMatchLevel1,
  kMatchLevel2,
  kMatchLevel3,
  kRelocalize,
  kFilter,
  kMismatch,
  kMismatchWait,
  kScanOther,
  kScanTotal,
  kStageCount
};
constexpr const char* kStageNames[kStageCount] = {"decode",        "deskew",        "downsample",    "tile_window",
                                                  "match",         "match_level_0", "match_level_1", "match_level_2",
                                                  "match_level_3", "relocalize",    "filter",        "mismatch",
                                                  "mismatch_wait", "scan_other",    "scan_total"};

// Times the wrapped stream's next(): reading and decompressing the messages.
class TimedStream final : public dataset::SensorStream {
 public:
  explicit TimedStream(dataset::SensorStream& inner) : inner_(inner) {}
  Result<bool> next(dataset::SensorMessage* out) override {
    const auto start = Clock::now();
    auto more = inner_.next(out);
    pending_s += seconds_since(start);
    return more;
  }
  Status seek(double stamp_s) override { return inner_.seek(stamp_s); }
  double start_s() const override { return inner_.start_s(); }
  double end_s() const override { return inner_.end_s(); }

  double pending_s = 0.0;  // since the last scan was handed over

 private:
  dataset::SensorStream& inner_;
};

// Feeds the Localizer and records one row of stage times per scan.
class TimedLocalizer {
 public:
  TimedLocalizer(Localizer& localizer, TimedStream& stream) : localizer_(localizer), stream_(stream) {}
  Status on_imu(const ImuSample& s) {
    return timed_filter([&] { return localizer_.on_imu(s); });
  }
  Status on_gnss(const GnssFix& f) {
    return timed_filter([&] { return localizer_.on_gnss(f); });
  }
  Status on_wheel(const WheelSpeed& w) {
    return timed_filter([&] { return localizer_.on_wheel(w); });
  }
  Status on_scan(const LidarScan& scan) {
    const auto start = Clock::now();
    Status st = localizer_.on_scan(scan);
    const double total = seconds_since(start);
    const ScanStageTimes& t = localizer_.last_scan_stage_times();
    std::array<double, kStageCount> row{};
    row[kDecode] = stream_.pending_s;
    row[kDeskew] = t.deskew_s;
    row[kDownsample] = t.downsample_s;
    row[kTileWindow] = t.tile_window_s;
    row[kMatch] = t.match_s;
    for (std::size_t i = 0; i < 4; ++i) row[kMatchLevel0 + i] = t.match_level_s[i];
    row[kRelocalize] = t.relocalize_s;
    row[kFilter] = filter_pending_s_ + t.filter_update_s;
    row[kMismatch] = t.mismatch_s;
    row[kMismatchWait] = t.mismatch_wait_s;
    row[kScanTotal] = total;
    row[kScanOther] = std::max(0.0, total - t.deskew_s - t.downsample_s - t.tile_window_s - t.match_s - t.relocalize_s -
                                        t.filter_update_s - t.mismatch_wait_s);
    rows.push_back(row);
    stamps_s.push_back(scan.stamp_s);
    overlapped_scans += t.overlapped ? 1 : 0;
    retracked_scans += t.retracked ? 1 : 0;
    stream_.pending_s = 0.0;
    filter_pending_s_ = 0.0;
    return st;
  }
  std::vector<PoseEstimate> take_estimates() { return localizer_.take_estimates(); }

  std::vector<std::array<double, kStageCount>> rows;
  std::vector<double> stamps_s;  // parallel to rows
  // Matched beside the previous scan's mismatch judgement; of them, tracked again.
  std::size_t overlapped_scans = 0, retracked_scans = 0;

 private:
  template <class F>
  Status timed_filter(F&& f) {
    const auto start = Clock::now();
    Status st = f();
    filter_pending_s_ += seconds_since(start);
    return st;
  }
  Localizer& localizer_;
  TimedStream& stream_;
  double filter_pending_s_ = 0.0;
};

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const std::size_t k = std::min(
      v.size() - 1, static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size()))) - (q > 0.0 ? 1 : 0));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// One line per scan (its stamp, then every stage in ms), to find the slow scans.
Status write_per_scan_csv(const std::string& path, const TimedLocalizer& timed) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) return InvalidArgument("cannot write " + path);
  std::fprintf(f, "stamp_s");
  for (const char* name : kStageNames) std::fprintf(f, ",%s_ms", name);
  std::fprintf(f, "\n");
  for (std::size_t i = 0; i < timed.rows.size(); ++i) {
    std::fprintf(f, "%.6f", timed.stamps_s[i]);
    for (const double s : timed.rows[i]) std::fprintf(f, ",%.4f", 1e3 * s);
    std::fprintf(f, "\n");
  }
  if (std::fclose(f) != 0) return Unavailable("cannot finish writing " + path);
  return Status::Ok();
}

double cpu_seconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
}

double peak_rss_mib() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

Status run_bench_localize(const BenchLocalizeOptions& o) {
  const auto method = parse_method(o.method);
  if (!method || !method_uses_map(*method)) {
    return InvalidArgument("--method must be a map method (ndt+, ndt++, ndt++w), not '" + o.method + "'");
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto reader, dataset::DatasetReader::open(o.dataset));
  const dataset::DatasetMetadata& meta = reader.metadata();
  FLEETMAP_ASSIGN_OR_RETURN(std::shared_ptr<TileStore> store, open_store_uri(o.db, /*create=*/false));
  FLEETMAP_ASSIGN_OR_RETURN(auto tiles, StoreTileSource::open(store, o.map));
  FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(meta.origin));
  LocalizerSettings settings = localizer_settings_for_dataset(meta, *method, o.threads);
  if (!o.config.empty()) {  // a setting's cost, without a rebuild
    FLEETMAP_ASSIGN_OR_RETURN(SettingsFile file, SettingsFile::read(o.config));
    FLEETMAP_RETURN_IF_ERROR(file.apply_to(settings));
  }
  settings.detect_mismatch = o.detect_mismatch;
  if (o.no_overlap) settings.overlap_mismatch = false;
  if (settings.detect_mismatch) {
    FLEETMAP_RETURN_IF_ERROR(load_survey_viewpoints(o.dataset, "", settings.mismatch));
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto localizer, Localizer::create(settings, frame, tiles.get()));

  dataset::StreamOptions stream_options;
  stream_options.scans_at_sweep_end = true;  // as `fleetmap localize` replays
  auto inner = reader.stream(stream_options);
  // As `fleetmap localize`: decoding beside localizing; decode is then the wait for it.
  std::optional<dataset::PrefetchedStream> prefetched;
  if (!o.no_overlap) prefetched.emplace(*inner);
  TimedStream stream(prefetched ? static_cast<dataset::SensorStream&>(*prefetched) : *inner);
  TimedLocalizer timed(*localizer, stream);
  const double t0 = reader.start_s();
  const ReplayWindow window{t0, o.duration_s > 0.0 ? t0 + o.duration_s : reader.end_s() + 1.0, {}, {}};
  std::vector<double> processing_s;
  const double cpu_start = cpu_seconds();
  const auto wall_start = Clock::now();
  FLEETMAP_ASSIGN_OR_RETURN(const ReplayCounts counts, replay_stream(stream, window, timed, [&](const PoseEstimate& e) {
                              processing_s.push_back(e.processing_s);
                            }));
  localizer->finish_mismatch();
  const double wall_s = seconds_since(wall_start);
  const double cpu_s = cpu_seconds() - cpu_start;
  const double replayed_s = counts.last_stamp_s - t0;
  if (timed.rows.empty()) return FailedPrecondition("no scan was replayed from " + o.dataset);
  if (!o.per_scan_csv.empty()) FLEETMAP_RETURN_IF_ERROR(write_per_scan_csv(o.per_scan_csv, timed));

  nlohmann::json stages = nlohmann::json::object();
  for (int s = 0; s < kStageCount; ++s) {
    std::vector<double> v;
    v.reserve(timed.rows.size());
    double sum = 0.0;
    for (const auto& row : timed.rows) {
      v.push_back(row[static_cast<std::size_t>(s)]);
      sum += row[static_cast<std::size_t>(s)];
    }
    stages[kStageNames[s]] = {{"median_ms", 1e3 * quantile(v, 0.5)},
                              {"p99_ms", 1e3 * quantile(v, 0.99)},
                              {"mean_ms", 1e3 * sum / static_cast<double>(v.size())},
                              {"share_of_wall", wall_s > 0.0 ? sum / wall_s : 0.0}};
  }
  nlohmann::json summary = {
      {"dataset", o.dataset},
      {"method", o.method},
      {"detect_mismatch", o.detect_mismatch},
      {"threads", o.threads},
      {"scans", counts.scans},
      {"replayed_s", replayed_s},
      {"wall_s", wall_s},
      {"cpu_s", cpu_s},
      {"x_realtime", wall_s > 0.0 ? replayed_s / wall_s : 0.0},
      {"peak_rss_mib", peak_rss_mib()},
      {"per_scan_processing_median_ms", 1e3 * quantile(processing_s, 0.5)},
      {"per_scan_processing_p99_ms", 1e3 * quantile(processing_s, 0.99)},
      {"resets", localizer->resets()},
      {"overlapped_scans", timed.overlapped_scans},
      {"retracked_scans", timed.retracked_scans},
      {"stages", stages},
  };
  if (o.json) {
    std::printf("%s\n", summary.dump(2).c_str());
    return Status::Ok();
  }
  std::printf(
      "%s%s on %s: %zu scans, %.1f s replayed in %.2f s wall (%.1fx real time), %.2f s CPU, peak RSS %.0f MiB\n",
      o.method.c_str(), o.detect_mismatch ? " --detect-mismatch" : "", o.dataset.c_str(), counts.scans, replayed_s,
      wall_s, summary["x_realtime"].get<double>(), cpu_s, summary["peak_rss_mib"].get<double>());
  std::printf("per-scan processing (trajectory column): median %.2f ms, p99 %.2f ms\n",
              summary["per_scan_processing_median_ms"].get<double>(),
              summary["per_scan_processing_p99_ms"].get<double>());
  if (o.detect_mismatch) {
    std::printf("scans matched beside the previous judgement: %zu (tracked again: %zu)\n", timed.overlapped_scans,
                timed.retracked_scans);
  }
  std::printf("%-14s %10s %10s %10s %8s\n", "stage", "median_ms", "p99_ms", "mean_ms", "wall_%");
  for (int s = 0; s < kStageCount; ++s) {
    const auto& j = stages[kStageNames[s]];
    std::printf("%-14s %10.3f %10.3f %10.3f %8.1f\n", kStageNames[s], j["median_ms"].get<double>(),
                j["p99_ms"].get<double>(), j["mean_ms"].get<double>(), 100.0 * j["share_of_wall"].get<double>());
  }
  return Status::Ok();
}

}  // namespace

void add_bench_command(CLI::App& app, CommandContext& ctx) {
  CLI::App* bench = app.add_subcommand("bench", "Benchmarks that print where the time goes");
  bench->require_subcommand(1);
  auto o = std::make_shared<BenchLocalizeOptions>();
  CLI::App* cmd = bench->add_subcommand(
      "localize", "Replay a dataset through the localizer; print per-stage medians and p99 and the real-time factor");
  cmd->add_option("dataset", o->dataset, "Dataset directory")->required();
  cmd->add_option("--db", o->db, "Map database (the dataset's prior map, imported)")->required();
  cmd->add_option("--map", o->map, "Map name in the database");
  cmd->add_option("--method", o->method, "ndt+ | ndt++ | ndt++w");
  cmd->add_option("--duration", o->duration_s, "Replay only this many seconds (0: all)")->check(CLI::NonNegativeNumber);
  cmd->add_option("--threads", o->threads, "Matcher threads (0: all cores)")->check(CLI::NonNegativeNumber);
  cmd->add_flag("--detect-mismatch", o->detect_mismatch, "Run the mismatch monitor as `localize --detect-mismatch`");
  cmd->add_flag("--no-overlap", o->no_overlap, "Run the stages in order (`localize --no-overlap`)");
  cmd->add_flag("--json", o->json, "Print the summary as JSON");
  cmd->add_option("--config", o->config, "Settings file (TOML), as `localize --config`; flags win");
  cmd->add_option("--per-scan-csv", o->per_scan_csv, "Also write every scan's stage times (ms) to this CSV file");
  cmd->callback([o, &ctx] {
    const Status s = run_bench_localize(*o);
    if (!s.ok()) ctx.exit_code = report_failure("bench localize", s);
  });
}

}  // namespace fleetmap::tools
