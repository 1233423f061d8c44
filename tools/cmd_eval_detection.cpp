// fleetmap eval-detection: scores the repair flags fused from a store's
// mismatch reports against a simulated dataset's truth (truth/regions.json):
// recall, precision, missed / false / borderline tiles and the latency from
// first sight to flag per truly broken tile. The rules are in
// mapserver/validity_detection_scoring.hpp and docs/validity.md.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "mapserver/pcd_stream_reader.hpp"
#include "mapserver/validity_detection_scoring.hpp"
#include "mapserver/validity_updater.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/progress_reporter.hpp"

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
  bool no_change_check = false;  // skip rule (c): overlap area alone
  bool no_sightings = false;     // skip the scan sightings
  DetectionTruthSettings truth;
  ValidityFusionSettings fusion;  // the rule replayed (defaults: the server's)
};

std::string key_text(TileKey k) { return std::to_string(k.ix) + "," + std::to_string(k.iy); }

nlohmann::json key_json(TileKey k) { return {k.ix, k.iy}; }

nlohmann::json opt(const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); }

nlohmann::json stats_json(const LatencyStats& s) {
  return {{"count", s.count}, {"median_s", opt(s.median_s)}, {"p90_s", opt(s.p90_s)}, {"max_s", opt(s.max_s)}};
}

nlohmann::json truth_json(const TruthTile& t) {
  return {{"key", key_json(t.key)},
          {"truth", to_string(t.truth)},
          {"overlap_m2", t.overlap_m2},
          {"min_distance_m", t.min_distance_m},
          {"first_seen_s", opt(t.first_seen_s)},
          {"seen_tile_s", opt(t.seen_tile_s)},
          {"seen_damage_s", opt(t.seen_damage_s)},
          {"seen_change_s", opt(t.seen_change_s)},
          {"changed_voxels", t.changed_voxels ? nlohmann::json(*t.changed_voxels) : nlohmann::json(nullptr)},
          {"regions", t.regions}};
}

std::string fmt(const std::optional<double>& v, int decimals = 3) {
  if (!v) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, *v);
  return buf;
}

// Packed voxel keys of a PCD's points inside any of the boxes (grown by a voxel).
Result<std::vector<std::uint64_t>> voxel_keys_in(const std::string& pcd_path, const std::vector<Box2d>& boxes,
                                                 double resolution_m) {
  FLEETMAP_ASSIGN_OR_RETURN(auto reader, PcdStreamReader::open(pcd_path));
  std::vector<std::uint64_t> keys;
  std::vector<SourcePoint> buffer(1 << 16);
  for (;;) {
    FLEETMAP_ASSIGN_OR_RETURN(std::size_t n, reader->read(buffer.data(), buffer.size()));
    if (n == 0) break;
    for (std::size_t i = 0; i < n; ++i) {
      const SourcePoint& p = buffer[i];
      for (const Box2d& b : boxes) {
        if (b.contains(p.x, p.y)) {
          keys.push_back(pack_voxel({p.x, p.y, p.z}, resolution_m));
          break;
        }
      }
    }
  }
  return keys;
}

// Rules (c), (d): where prior_map.pcd and truth/current_scene.pcd differ inside the boxes
// (grown by the spill margin, whose corners reach margin * sqrt 2 out).
Result<std::optional<std::vector<Eigen::Vector3d>>> changed_cells(const dataset::DatasetReader& reader,
                                                                  const std::vector<TruthRegion>& regions,
                                                                  double resolution_m, double spill_margin_m) {
  const double grow_m = resolution_m + std::sqrt(2.0) * spill_margin_m;
  const auto map_path = reader.prior_map_path();
  const auto scene_path = reader.truth_scene_path();
  if (!map_path || !scene_path) return std::optional<std::vector<Eigen::Vector3d>>();
  std::vector<Box2d> boxes;
  for (const TruthRegion& r : regions) {
    Box2d b{1e300, 1e300, -1e300, -1e300};
    for (const Eigen::Vector2d& c : r.corners_m) {
      b.min_x = std::min(b.min_x, c.x() - grow_m);
      b.min_y = std::min(b.min_y, c.y() - grow_m);
      b.max_x = std::max(b.max_x, c.x() + grow_m);
      b.max_y = std::max(b.max_y, c.y() + grow_m);
    }
    boxes.push_back(b);
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto map_keys, voxel_keys_in(*map_path, boxes, resolution_m));
  FLEETMAP_ASSIGN_OR_RETURN(auto scene_keys, voxel_keys_in(*scene_path, boxes, resolution_m));
  return std::optional<std::vector<Eigen::Vector3d>>(
      changed_voxel_centres(std::move(map_keys), std::move(scene_keys), resolution_m));
}

// The ground-truth pose at t (linear in position, nearest orientation: a
// tenth of a second at walking speed is centimetres, far below a tile).
Eigen::Isometry3d truth_pose_at(const std::vector<PoseStamped>& truth, double t) {
  auto it =
      std::lower_bound(truth.begin(), truth.end(), t, [](const PoseStamped& p, double s) { return p.stamp_s < s; });
  if (it == truth.end()) it = std::prev(truth.end());
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = it->orientation.normalized().toRotationMatrix();
  T.translation() = it->position_m;
  if (it != truth.begin()) {
    const PoseStamped& a = *std::prev(it);
    const double span = it->stamp_s - a.stamp_s;
    const double w = span > 0.0 ? std::clamp((t - a.stamp_s) / span, 0.0, 1.0) : 1.0;
    T.translation() = a.position_m + w * (it->position_m - a.position_m);
  }
  return T;
}

// First sightings of each truth tile and of its damage in the recorded
// scans (returns placed by the ground truth at the sweep's mid time). Only
// scans taken near a tile that still lacks a sighting are decoded.
Status record_scan_sightings(const dataset::DatasetReader& reader, const TileGrid& grid,
                             const DetectionTruthSettings& settings, std::vector<TruthTile>& tiles) {
  const auto& truth = reader.ground_truth();
  const Eigen::Isometry3d T_base_lidar = reader.metadata().lidar_to_base.as_isometry();
  const double reach = settings.sight_range_m + grid.tile_size_m() * 0.7072;
  LidarScan scan;
  std::string scratch;
  std::vector<Eigen::Vector3d> returns;
  const auto& scans = reader.scans();
  ProgressReporter progress("eval-detection", "scans", static_cast<double>(scans.size()));
  for (std::size_t i = 0; i < scans.size(); ++i) {
    progress.update(static_cast<double>(i));
    const double t = scans.index()[i].stamp_s;
    const Eigen::Isometry3d T_map_base = truth_pose_at(truth, t + 0.05);
    const Eigen::Vector3d base = T_map_base.translation();
    const bool wanted = std::any_of(tiles.begin(), tiles.end(), [&](const TruthTile& tile) {
      if (tile.seen_tile_s && tile.seen_damage_s && (tile.seen_change_s || tile.changed_keys.empty())) return false;
      const Eigen::Vector3d c = grid.origin(tile.key) + Eigen::Vector3d(0.5, 0.5, 0.0) * grid.tile_size_m();
      return (c.head<2>() - base.head<2>()).norm() <= reach;
    });
    if (!wanted) continue;
    FLEETMAP_RETURN_IF_ERROR(scans.read(i, &scan, &scratch));
    const Eigen::Isometry3d T_map_lidar = T_map_base * T_base_lidar;
    returns.clear();
    for (const LidarPoint& p : scan.points) returns.push_back(T_map_lidar * Eigen::Vector3d(p.x_m, p.y_m, p.z_m));
    record_sightings(tiles, grid, scan.stamp_s, T_map_lidar.translation(), returns, settings);
  }
  return Status::Ok();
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
  std::optional<std::vector<Eigen::Vector3d>> changed;
  if (!o.no_change_check) {
    FLEETMAP_ASSIGN_OR_RETURN(changed,
                              changed_cells(reader, regions, o.truth.change_resolution_m, o.truth.spill_margin_m));
  }
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TruthTile> truth,
                            classify_truth_tiles(regions, grid, path, o.truth, changed ? &*changed : nullptr));
  std::optional<std::size_t> unsighted;
  if (!o.no_sightings) {
    FLEETMAP_RETURN_IF_ERROR(record_scan_sightings(reader, grid, o.truth, truth));
    unsighted = mark_unsighted_damage(truth);
  }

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
  FLEETMAP_RETURN_IF_ERROR(o.fusion.validate());
  const ValidityFusionSettings& fusion = o.fusion;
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
  const double run_end_s = reader.ground_truth().back().stamp_s;
  const DetectionScore score = score_detection(truth, predictions, run_end_s);

  nlohmann::json true_tiles = nlohmann::json::array();
  for (const TrueTileOutcome& t : score.true_outcomes) {
    nlohmann::json j = truth_json(t.truth);
    j["detected"] = t.detected;
    j["latency_s"] = opt(t.latency_s);
    j["latency_truth_s"] = opt(t.latency_truth_s);
    j["latency_tile_s"] = opt(t.latency_tile_s);
    j["latency_damage_s"] = opt(t.latency_damage_s);
    j["latency_change_s"] = opt(t.latency_change_s);
    j["first_flag_withdrawn"] = t.first_flag_withdrawn;
    j["stay_flag_s"] = opt(t.stay_flag_s);
    j["latency_damage_stays_s"] = opt(t.latency_damage_stays_s);
    j["latency_change_stays_s"] = opt(t.latency_change_stays_s);
    true_tiles.push_back(j);
  }
  nlohmann::json missed = nlohmann::json::array(), false_tiles = nlohmann::json::array();
  for (TileKey k : score.missed) missed.push_back(key_json(k));
  for (TileKey k : score.false_tiles) false_tiles.push_back(key_json(k));
  nlohmann::json ever_false = nlohmann::json::array();
  for (const FalseFlagHistory& h : score.ever_false) {
    ever_false.push_back({{"key", key_json(h.key)},
                          {"flagged_at_end", h.flagged_at_end},
                          {"first_flag_s", h.first_flag_s},
                          {"flagged_s", h.flagged_s},
                          {"flags", h.flags}});
  }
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
        {"spill_margin_m", o.no_change_check ? 0.0 : o.truth.spill_margin_m},
        {"flag_below", fusion.flag_below},
        {"unflag_above", fusion.unflag_above},
        {"fusion_rule", kValidityRuleVersion},
        {"observations_condemn_on_thin_windows", fusion.observations_condemn_on_thin_windows},
        {"thin_crossings_withdrawn_by_ok_windows", fusion.thin_crossings_withdrawn_by_ok_windows}}},
      {"run_end_s", run_end_s},
      {"true_tiles", score.true_tiles},
      {"detected", score.detected},
      {"false_flags", score.false_flags},
      {"transient_false_flags", score.transient_false_flags},
      {"transient_false_max_s", opt(score.transient_false_max_s)},
      {"withdrawn_first_flags", score.withdrawn_first_flags},
      {"unsighted_tiles", unsighted ? nlohmann::json(*unsighted) : nlohmann::json(nullptr)},
      {"recall", opt(score.recall)},
      {"precision", opt(score.precision)},
      {"latency_median_s", opt(score.latency_median_s)},
      {"latency_max_s", opt(score.latency_max_s)},
      {"latency",
       {{"reported", stats_json(score.latency_reported)},
        {"tile_seen", stats_json(score.latency_tile)},
        {"damage_seen", stats_json(score.latency_damage)},
        {"change_seen", stats_json(score.latency_change)},
        {"damage_seen_stays", stats_json(score.latency_damage_stays)},
        {"change_seen_stays", stats_json(score.latency_change_stays)}}},
      {"change_check", changed.has_value()},
      {"true", true_tiles},
      {"missed", missed},
      {"false", false_tiles},
      {"false_ever", ever_false},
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
  auto latency_line = [&](const char* what, const LatencyStats& l) {
    std::snprintf(line, sizeof line, "latency   median %s s, p90 %s s, max %s s (first flag - %s, %zu tiles)\n",
                  fmt(l.median_s, 2).c_str(), fmt(l.p90_s, 2).c_str(), fmt(l.max_s, 2).c_str(), what, l.count);
    text += line;
  };
  latency_line("tile first seen in the scans", score.latency_tile);
  latency_line("damage first seen in the scans", score.latency_damage);
  latency_line("change first judgeable in the scans", score.latency_change);
  latency_line("detector's first_seen_s", score.latency_reported);
  std::snprintf(line, sizeof line,
                "latency   median %s s, p90 %s s, max %s s (flag that stays - damage seen, %zu tiles)\n",
                fmt(score.latency_damage_stays.median_s, 2).c_str(), fmt(score.latency_damage_stays.p90_s, 2).c_str(),
                fmt(score.latency_damage_stays.max_s, 2).c_str(), score.latency_damage_stays.count);
  text += line;
  std::snprintf(line, sizeof line,
                "transient false flags %zu (longest %s s); broken tiles whose first flag was withdrawn %zu\n",
                score.transient_false_flags, fmt(score.transient_false_max_s, 1).c_str(), score.withdrawn_first_flags);
  text += line;
  if (!changed) text += "(no change check: the dataset lacks prior_map.pcd or truth/current_scene.pcd)\n";
  std::snprintf(line, sizeof line, "%-10s %-7s %8s %7s %6s %8s %8s %8s %7s %7s %7s %7s  %s\n", "tile", "flagged",
                "overlap", "changed", "dist_m", "tile_s", "dmg_s", "chg_s", "lat_t", "lat_d", "lat_c", "lat_r",
                "regions");
  text += line;
  for (const TrueTileOutcome& t : score.true_outcomes) {
    std::string regions_text;
    for (const std::string& r : t.truth.regions) regions_text += (regions_text.empty() ? "" : "; ") + r;
    const std::string changed_text = t.truth.changed_voxels ? std::to_string(*t.truth.changed_voxels) : "n/a";
    std::snprintf(line, sizeof line, "%-10s %-7s %6.1fm2 %7s %6.1f %8s %8s %8s %7s %7s %7s %7s  %s\n",
                  key_text(t.truth.key).c_str(), t.detected ? "yes" : "MISSED", t.truth.overlap_m2,
                  changed_text.c_str(), t.truth.min_distance_m, fmt(t.truth.seen_tile_s, 1).c_str(),
                  fmt(t.truth.seen_damage_s, 1).c_str(), fmt(t.truth.seen_change_s, 1).c_str(),
                  fmt(t.latency_tile_s, 1).c_str(), fmt(t.latency_damage_s, 1).c_str(),
                  fmt(t.latency_change_s, 1).c_str(), fmt(t.latency_s, 1).c_str(), regions_text.c_str());
    text += line;
  }
  std::string false_text, border_text;
  for (TileKey k : score.false_tiles) false_text += " " + key_text(k);
  for (const TruthTile& t : score.borderline) {
    const bool f = std::any_of(score.borderline_flagged.begin(), score.borderline_flagged.end(),
                               [&](const TruthTile& b) { return b.key == t.key; });
    char b[96];
    const std::string changes = t.changed_voxels ? "," + std::to_string(*t.changed_voxels) + "vox" : "";
    std::snprintf(b, sizeof b, " %s(%s,%.0fm2%s%s)", key_text(t.key).c_str(), to_string(t.truth), t.overlap_m2,
                  changes.c_str(), f ? ",flagged" : "");
    border_text += b;
  }
  text += "false flags:" + (false_text.empty() ? std::string(" none") : false_text) + "\n";
  std::string transient_text;
  for (const FalseFlagHistory& h : score.ever_false) {
    if (h.flagged_at_end) continue;
    char b[96];
    std::snprintf(b, sizeof b, " %s(from %.1f s, %.1f s flagged, %zu flags)", key_text(h.key).c_str(), h.first_flag_s,
                  h.flagged_s, h.flags);
    transient_text += b;
  }
  text += "flagged for a while (intact):" + (transient_text.empty() ? std::string(" none") : transient_text) + "\n";
  text += "borderline/unseen/unchanged/unsighted (not scored):" +
          (border_text.empty() ? std::string(" none") : border_text) + "\n";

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
  cmd->add_option("--min-changed-voxels", o->truth.min_changed_voxels,
                  "Voxels where map and world differ that make an overlapping tile broken")
      ->capture_default_str();
  cmd->add_option("--spill-margin", o->truth.spill_margin_m,
                  "A tile no box overlaps whose map and world differ within this of a box is borderline (m; 0: off)")
      ->capture_default_str();
  cmd->add_option("--min-change-returns", o->truth.min_change_returns,
                  "Returns in one scan on a tile's changed voxels that make its change judgeable (lat_c)")
      ->capture_default_str();
  cmd->add_flag("--no-change-check", o->no_change_check,
                "Judge truth by overlap area alone (do not compare prior_map.pcd with truth/current_scene.pcd)");
  cmd->add_flag("--no-sightings", o->no_sightings, "Do not read the scans for first sightings (faster)");
  cmd->add_flag("--observations-condemn-on-thin-windows", o->fusion.observations_condemn_on_thin_windows,
                "Replay the fusion with thin crossings weighed at once (v7/v8, the default)");
  cmd->add_flag(
      "--thin-crossings-wait", [o](std::int64_t) { o->fusion.observations_condemn_on_thin_windows = false; },
      "Replay the fusion with thin crossings held until a judged window (the v6 rule)");
  cmd->add_flag(
      "--thin-crossings-stand", [o](std::int64_t) { o->fusion.thin_crossings_withdrawn_by_ok_windows = false; },
      "A thin crossing stands whatever follows (v7; the default v8 withdraws it)");
  cmd->add_flag("--json", o->json, "Print JSON");
  cmd->add_option("--out", o->out, "Write detection.json and detection.md into this directory");
  cmd->callback([o, &ctx] {
    const Status s = run_eval_detection(*o);
    if (!s.ok()) ctx.exit_code = report_failure("eval-detection", s);
  });
}

}  // namespace fleetmap::tools
