// fleetmap eval-detection: scores the repair flags fused from a store's
// mismatch reports against a simulated dataset's truth (truth/regions.json):
// recall, precision, missed / false / borderline tiles and the latency from
// first sight to flag per truly broken tile. The rules are in
// mapserver/validity_detection_scoring.hpp and docs/validity.md.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mapserver/validity_detection_scoring.hpp"
#include "mapserver/validity_updater.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/dataset/dataset_reader.hpp"

namespace fleetmap::tools {
namespace {

struct EvalDetectionOptions {
  std::string dataset;
  std::string db;
  std::string map = "default";
  std::string robot;  // only this robot's reports, when set
  std::string out;
  bool json = false;
  double path_rate_hz = 10.0;
  DetectionTruthSettings truth;
};

std::string key_text(TileKey k) { return std::to_string(k.ix) + "," + std::to_string(k.iy); }

nlohmann::json key_json(TileKey k) { return {k.ix, k.iy}; }

nlohmann::json opt(const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); }

nlohmann::json truth_json(const TruthTile& t) {
  return {{"key", key_json(t.key)},
          {"truth", to_string(t.truth)},
          {"overlap_m2", t.overlap_m2},
          {"min_distance_m", t.min_distance_m},
          {"first_seen_s", opt(t.first_seen_s)},
          {"regions", t.regions}};
}

std::string fmt(const std::optional<double>& v, int decimals = 3) {
  if (!v) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, *v);
  return buf;
}

// Ground truth thinned to `rate_hz` (first sightings resolve to 1/rate).
std::vector<PathSample> thin_path(const std::vector<PoseStamped>& truth, double rate_hz) {
  std::vector<PathSample> path;
  double next = -1e300;
  for (const PoseStamped& p : truth) {
    if (p.stamp_s < next) continue;
    path.push_back({p.stamp_s, p.position_m.x(), p.position_m.y()});
    next = p.stamp_s + 1.0 / rate_hz;
  }
  return path;
}

Status run_eval_detection(const EvalDetectionOptions& o) {
  FLEETMAP_RETURN_IF_ERROR(o.truth.validate());
  if (!(o.path_rate_hz > 0.0)) return InvalidArgument("--path-rate must be > 0");
  FLEETMAP_ASSIGN_OR_RETURN(auto reader, dataset::DatasetReader::open(o.dataset));
  if (!reader.truth_regions_json()) {
    return FailedPrecondition(o.dataset + " has no truth/regions.json (only simulated runs know their damage)");
  }
  if (reader.ground_truth().empty()) return FailedPrecondition(o.dataset + " has no ground truth path");
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TruthRegion> regions, parse_truth_regions(*reader.truth_regions_json()));
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<TileStore> store, open_store_uri(o.db, /*create=*/false));
  FLEETMAP_ASSIGN_OR_RETURN(MapInfo map, store->map_info(o.map));
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(map.tile_size_m));

  const std::vector<PathSample> path = thin_path(reader.ground_truth(), o.path_rate_hz);
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TruthTile> truth, classify_truth_tiles(regions, grid, path, o.truth));

  // Every report of the map, grouped by tile.
  std::map<TileKey, std::vector<MismatchReport>> by_tile;
  std::size_t report_count = 0;
  for (std::int64_t after = 0;;) {
    FLEETMAP_ASSIGN_OR_RETURN(auto page, store->list_reports(map.id, after, std::nullopt, 5000));
    if (page.empty()) break;
    after = page.back().id;
    for (MismatchReport& r : page) {
      if (!o.robot.empty() && r.robot_id != o.robot) continue;
      ++report_count;
      by_tile[r.key].push_back(std::move(r));
    }
  }
  const std::optional<std::int64_t> start_unix_ms =
      reader.metadata().start_unix_s > 0.0
          ? std::optional<std::int64_t>(static_cast<std::int64_t>(reader.metadata().start_unix_s * 1000.0 + 0.5))
          : std::nullopt;
  const ValidityFusionSettings fusion;
  std::vector<TilePrediction> predictions;
  for (auto& [key, reports] : by_tile) {
    TileHeadRef head;
    auto h = store->head(map.id, key);
    if (h.ok()) {
      head = {h->version, h->created_unix_ms};
    } else if (h.status().code() != StatusCode::kNotFound) {
      return h.status();
    }
    predictions.push_back(predict_tile(key, std::move(reports), head, fusion, start_unix_ms));
  }
  const DetectionScore score = score_detection(truth, predictions);

  nlohmann::json true_tiles = nlohmann::json::array();
  for (const TrueTileOutcome& t : score.true_outcomes) {
    nlohmann::json j = truth_json(t.truth);
    j["detected"] = t.detected;
    j["latency_s"] = opt(t.latency_s);
    j["latency_truth_s"] = opt(t.latency_truth_s);
    true_tiles.push_back(j);
  }
  nlohmann::json missed = nlohmann::json::array(), false_tiles = nlohmann::json::array();
  for (TileKey k : score.missed) missed.push_back(key_json(k));
  for (TileKey k : score.false_tiles) false_tiles.push_back(key_json(k));
  nlohmann::json borderline = nlohmann::json::array(), borderline_flagged = nlohmann::json::array();
  for (const TruthTile& t : score.borderline) borderline.push_back(truth_json(t));
  for (const TruthTile& t : score.borderline_flagged) borderline_flagged.push_back(key_json(t.key));
  const nlohmann::json report = {
      {"dataset", o.dataset},
      {"db", o.db},
      {"map", map.name},
      {"robot", o.robot},
      {"reports", report_count},
      {"tiles_reported", by_tile.size()},
      {"rules",
       {{"seen_range_m", o.truth.seen_range_m},
        {"min_tile_fraction", o.truth.min_tile_fraction},
        {"min_region_fraction", o.truth.min_region_fraction},
        {"flag_below", fusion.flag_below},
        {"unflag_above", fusion.unflag_above},
        {"fusion_rule", kValidityRuleVersion}}},
      {"true_tiles", score.true_tiles},
      {"detected", score.detected},
      {"false_flags", score.false_flags},
      {"recall", opt(score.recall)},
      {"precision", opt(score.precision)},
      {"latency_median_s", opt(score.latency_median_s)},
      {"latency_max_s", opt(score.latency_max_s)},
      {"true", true_tiles},
      {"missed", missed},
      {"false", false_tiles},
      {"borderline", borderline},
      {"borderline_flagged", borderline_flagged}};

  std::string text;
  char line[256];
  std::snprintf(line, sizeof line, "detection on '%s' (%zu reports over %zu tiles, %zu regions)\n", map.name.c_str(),
                report_count, by_tile.size(), regions.size());
  text += line;
  std::snprintf(line, sizeof line, "recall    %s (%zu of %zu truly broken tiles flagged)\n", fmt(score.recall).c_str(),
                score.detected, score.true_tiles);
  text += line;
  std::snprintf(line, sizeof line, "precision %s (%zu false flags)\n", fmt(score.precision).c_str(), score.false_flags);
  text += line;
  std::snprintf(line, sizeof line, "latency   median %s s, max %s s (first flag - first seen)\n",
                fmt(score.latency_median_s, 2).c_str(), fmt(score.latency_max_s, 2).c_str());
  text += line;
  std::snprintf(line, sizeof line, "%-12s %-8s %9s %8s %10s %9s %9s  %s\n", "tile", "flagged", "overlap", "dist_m",
                "seen_s", "lat_s", "lat_tr_s", "regions");
  text += line;
  for (const TrueTileOutcome& t : score.true_outcomes) {
    std::string regions_text;
    for (const std::string& r : t.truth.regions) regions_text += (regions_text.empty() ? "" : "; ") + r;
    std::snprintf(line, sizeof line, "%-12s %-8s %7.1fm2 %8.1f %10s %9s %9s  %s\n", key_text(t.truth.key).c_str(),
                  t.detected ? "yes" : "MISSED", t.truth.overlap_m2, t.truth.min_distance_m,
                  fmt(t.truth.first_seen_s, 2).c_str(), fmt(t.latency_s, 2).c_str(),
                  fmt(t.latency_truth_s, 2).c_str(), regions_text.c_str());
    text += line;
  }
  std::string false_text, border_text;
  for (TileKey k : score.false_tiles) false_text += " " + key_text(k);
  for (const TruthTile& t : score.borderline) {
    const bool f = std::any_of(score.borderline_flagged.begin(), score.borderline_flagged.end(),
                               [&](const TruthTile& b) { return b.key == t.key; });
    char b[96];
    std::snprintf(b, sizeof b, " %s(%s,%.0fm2%s)", key_text(t.key).c_str(), to_string(t.truth), t.overlap_m2,
                  f ? ",flagged" : "");
    border_text += b;
  }
  text += "false flags:" + (false_text.empty() ? std::string(" none") : false_text) + "\n";
  text += "borderline/unseen (not scored):" + (border_text.empty() ? std::string(" none") : border_text) + "\n";

  if (o.json) {
    std::printf("%s\n", report.dump(2).c_str());
  } else {
    std::fputs(text.c_str(), stdout);
  }
  if (!o.out.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.out, ec);
    if (ec) return InvalidArgument("cannot create " + o.out + ": " + ec.message());
    std::ofstream(o.out + "/detection.json") << report.dump(2) << "\n";
    std::ofstream md(o.out + "/detection.md");
    md << "```\n" << text << "```\n";
    if (!md) return Internal("cannot write " + o.out + "/detection.md");
  }
  return Status::Ok();
}

}  // namespace

void add_eval_detection_command(CLI::App& app, CommandContext& ctx) {
  auto o = std::make_shared<EvalDetectionOptions>();
  CLI::App* cmd = app.add_subcommand(
      "eval-detection", "Score repair flags fused from a store's mismatch reports against a dataset's truth regions");
  cmd->add_option("--dataset", o->dataset, "Simulated dataset directory (truth/regions.json, ground truth)")
      ->required();
  cmd->add_option("--db", o->db, "Map store holding the reports")->required();
  cmd->add_option("--map", o->map, "Map name")->capture_default_str();
  cmd->add_option("--robot", o->robot, "Only reports of this robot_id");
  cmd->add_option("--seen-range", o->truth.seen_range_m, "A tile is seen when the route passes within this (m)")
      ->capture_default_str();
  cmd->add_option("--min-tile-fraction", o->truth.min_tile_fraction,
                  "Overlap (fraction of the tile) that makes a tile broken")
      ->capture_default_str();
  cmd->add_option("--min-region-fraction", o->truth.min_region_fraction,
                  "... or overlap (fraction of the region) that does")
      ->capture_default_str();
  cmd->add_option("--path-rate", o->path_rate_hz, "Ground-truth samples per second used for sightings")
      ->capture_default_str();
  cmd->add_flag("--json", o->json, "Print JSON");
  cmd->add_option("--out", o->out, "Write detection.json and detection.md into this directory");
  cmd->callback([o, &ctx] {
    const Status s = run_eval_detection(*o);
    if (!s.ok()) ctx.exit_code = report_failure("eval-detection", s);
  });
}

}  // namespace fleetmap::tools
