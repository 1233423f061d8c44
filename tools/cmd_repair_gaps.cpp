// fleetmap repair-gaps: where a rebuilt tile lacks structure a later pass
// sees, and what the repair's recording did there (issue 16, "the loop
// closes").
//
//   fleetmap repair-gaps --dataset REC --db MAP.db --trajectory REC.csv --tile IX,IY
//                        --probe PASS2 [--map NAME] [--config FILE] [--json]
//
// Rebuilds the tile exactly as `fleetmap repair --flagged` would (same
// stretch, same tiles rebuilt with it, same settings; nothing committed),
// then replays the probe dataset (a second pass over the same world, placed
// by its ground truth) through the tile and finds its *static unsupported*
// points as the mismatch detector counts them (localizer/
// tile_mismatch_monitor.hpp): no map point in the 3x3x3 block of 0.4 m
// voxels around them, their voxel hit in at least 3 sweeps of a 0.5 s
// window. For each 26-connected place of such voxels it reports what the
// recording did there: the returns of every sweep of the stretch (at the
// rebuild's poses), and per fine voxel of the octree the fused hits, the
// sweeps they came from and the final occupancy, so a gap reads as one of
//   not seen    no sweep of the stretch returned there
//   not fused   only sweeps that were held out or skipped returned there
//   min hits    fused hits, but no fine voxel reached the minimum hit count
//   carved      fine voxels with enough hits whose occupancy later rays
//               pulled below the threshold
//   dropped     occupied in the octree, yet not in the tile (clipped)
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "localizer/trajectory_evaluation.hpp"
#include "localizer/trajectory_io.hpp"
#include "localizer/voxel_key.hpp"
#include "repair/repair_commit.hpp"
#include "repair/repair_scan_selection.hpp"
#include "repair/tile_rebuild.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset_sweep_source.hpp"
#include "tools/loam_replay.hpp"

namespace fleetmap::tools {
namespace {

struct RepairGapsOptions {
  std::string dataset;
  std::string db;
  std::string map = "sim";
  std::string trajectory;
  std::string tile;
  std::string probe;
  std::string config;
  double support_voxel_m = 0.4;  // the detector's free-space voxel
  double max_range_m = 50.0;     // the detector judges nearer points only
  double window_s = 0.5;
  std::uint32_t min_static_scans = 3;
  bool json = false;
  bool with_stretch = false;  // rebuild every tile of the stretch with it, as the repair does
  // Fusion overrides for experiments (negative: the settings' own).
  double resolution_m = -1.0;
  int min_hits = -1;
  double free_stop_m = -1.0;
};

VoxelKey key_of(const Eigen::Vector3d& p, double voxel_m) {
  return {static_cast<std::int32_t>(std::floor(p.x() / voxel_m)),
          static_cast<std::int32_t>(std::floor(p.y() / voxel_m)),
          static_cast<std::int32_t>(std::floor(p.z() / voxel_m))};
}

// T_map_lidar of the probe at stamp_s from its ground truth.
std::optional<Eigen::Isometry3d> truth_lidar(const std::vector<PoseStamped>& truth, double stamp_s,
                                             const Eigen::Isometry3d& T_base_lidar) {
  PoseStamped p;
  if (!interpolate_truth(truth, stamp_s, 0.2, p)) return std::nullopt;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = p.orientation.normalized().toRotationMatrix();
  T.translation() = p.position_m;
  return Eigen::Isometry3d(T * T_base_lidar);
}

struct Place {
  std::vector<VoxelKey> voxels;
  std::size_t probe_points = 0;
  Eigen::Vector3d sum_m = Eigen::Vector3d::Zero();
  double min_probe_range_m = 1e9;
  // The recording (every sweep of the stretch, at the rebuild's poses).
  std::size_t rec_returns = 0;
  std::set<std::size_t> rec_sweeps, rec_fused_sweeps, rec_heldout_sweeps;
  double min_rec_range_m = 1e9;
  // The octree's fine voxels in the place.
  std::size_t fine_hit = 0, fine_occupied = 0, fine_below_min_hits = 0, fine_carved = 0;
  std::uint32_t max_hits = 0, max_sweeps = 0;
  float max_occupancy = 0.0f;
  std::string cause;
};

Status run_repair_gaps(const RepairGapsOptions& o) {
  RepairSettings repair_settings;
  if (!o.config.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(const SettingsFile file, SettingsFile::read(o.config));
    FLEETMAP_RETURN_IF_ERROR(file.apply_to(repair_settings));
  }
  FLEETMAP_ASSIGN_OR_RETURN(const TileKey tile, parse_tile_key(o.tile));
  FLEETMAP_ASSIGN_OR_RETURN(auto opened_store, open_store_uri(o.db, /*create=*/false));
  std::shared_ptr<TileStore> store = std::move(opened_store);
  FLEETMAP_ASSIGN_OR_RETURN(auto target, StoreRepairMap::open(store, o.map, o.db));
  TileSource& source = target->tiles();
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(target->info().tile_size_m));
  FLEETMAP_ASSIGN_OR_RETURN(auto reader, dataset::DatasetReader::open(o.dataset));
  FLEETMAP_ASSIGN_OR_RETURN(Trajectory trajectory, read_trajectory(o.trajectory));
  FLEETMAP_ASSIGN_OR_RETURN(auto probe, dataset::DatasetReader::open(o.probe));
  if (probe.ground_truth().empty()) return FailedPrecondition(o.probe + " has no ground truth");

  // What `repair --flagged` rebuilds, and in which stretch this tile falls.
  std::vector<TileKey> requested;
  std::set<TileKey> excluded;
  FLEETMAP_ASSIGN_OR_RETURN(auto flagged, target->flagged());
  for (const TileValidity& v : flagged) requested.push_back(v.key);
  if (std::find(requested.begin(), requested.end(), tile) == requested.end()) requested.push_back(tile);
  excluded.insert(requested.begin(), requested.end());
  FLEETMAP_ASSIGN_OR_RETURN(const RepairSweepSource sweeps, dataset_sweep_source(reader));
  FLEETMAP_ASSIGN_OR_RETURN(auto stretches, select_repair_scans(sweeps.stamps_s, trajectory.poses, grid, requested));
  TileRebuildSettings rebuild_settings = repair_settings.rebuild;
  apply_lidar_description(lidar_description_from_metadata(reader.metadata()), rebuild_settings.loam);
  std::set<TileKey> done;
  const RepairStretch* stretch = nullptr;
  std::vector<TileKey> tiles;
  for (const RepairStretch& s : stretches) {
    tiles.clear();
    for (const TileKey& k : s.tiles_seen) {
      if (!done.count(k)) tiles.push_back(k);
    }
    if (std::find(tiles.begin(), tiles.end(), tile) != tiles.end()) {
      stretch = &s;
      break;
    }
    done.insert(tiles.begin(), tiles.end());
  }
  if (stretch == nullptr) return FailedPrecondition("no stretch of the recording saw tile " + o.tile);
  // The tile alone by default: inside it the octree is the same (every ray
  // is clipped to the region box), at a fraction of the cost.
  if (!o.with_stretch) tiles = {tile};
  if (o.resolution_m > 0.0) rebuild_settings.fusion.resolution_m = o.resolution_m;
  if (o.min_hits >= 0) rebuild_settings.fusion.min_hits = static_cast<std::uint32_t>(o.min_hits);
  if (o.free_stop_m >= 0.0) rebuild_settings.fusion.free_stop_m = o.free_stop_m;
  FLEETMAP_ASSIGN_OR_RETURN(TileRebuildResult rebuilt, rebuild_tiles(sweeps, trajectory.poses, source, grid, *stretch,
                                                                     tiles, excluded, rebuild_settings));
  const OccupancyFusion& fusion = *rebuilt.fusion;

  // The map after the repair around the tile: the rebuilt clouds, the heads elsewhere.
  const double v = o.support_voxel_m;
  std::unordered_set<VoxelKey, VoxelKeyHash> occupied;
  auto add_cloud = [&](const TileCloud& c, TileKey k) {
    const Eigen::Vector3d origin = grid.origin(k);
    for (const TilePoint& p : c.points) occupied.insert(key_of(origin + Eigen::Vector3d(p.x_m, p.y_m, p.z_m), v));
  };
  for (int dx = -1; dx <= 1; ++dx) {
    for (int dy = -1; dy <= 1; ++dy) {
      const TileKey k{tile.ix + dx, tile.iy + dy};
      if (auto it = rebuilt.clouds.find(k); it != rebuilt.clouds.end()) {
        add_cloud(it->second, k);
      } else if (auto head = source.fetch(k); head.ok()) {
        add_cloud((*head)->cloud, k);
      }
    }
  }
  auto supported = [&](const VoxelKey& k) {
    for (int a = -1; a <= 1; ++a)
      for (int b = -1; b <= 1; ++b)
        for (int c = -1; c <= 1; ++c)
          if (occupied.count({k.ix + a, k.iy + b, k.iz + c})) return true;
    return false;
  };

  // The probe's static unsupported voxels of the tile, window by window.
  const Box2d bounds = grid.bounds(tile);
  const Eigen::Vector2d centre(0.5 * (bounds.min_x + bounds.max_x), 0.5 * (bounds.min_y + bounds.max_y));
  const Eigen::Isometry3d T_probe_base_lidar = probe.metadata().lidar_to_base.as_isometry();
  const double period = probe.metadata().lidar.sweep_period_s;
  std::unordered_map<VoxelKey, std::pair<std::size_t, double>, VoxelKeyHash> static_unsupported;  // points, min range
  std::size_t windows = 0, windows_with_gaps = 0, probe_points_total = 0, static_unsupported_total = 0;
  std::string scratch;
  LidarScan scan;
  const auto& index = probe.scans().index();
  double window_start = -1.0;
  // Per window: voxel -> (scans that hit it, points, min range).
  struct WindowVoxel {
    std::set<std::size_t> scans;
    std::size_t points = 0;
    double min_range_m = 1e9;
  };
  std::unordered_map<VoxelKey, WindowVoxel, VoxelKeyHash> window;
  std::size_t window_points = 0;
  auto close_window = [&] {
    if (window_points > 0) {
      ++windows;
      probe_points_total += window_points;
      std::size_t gaps = 0;
      for (const auto& [k, w] : window) {
        if (w.scans.size() < o.min_static_scans || supported(k)) continue;
        gaps += w.points;
        auto& s = static_unsupported[k];
        s.first += w.points;
        s.second = s.second == 0.0 ? w.min_range_m : std::min(s.second, w.min_range_m);
      }
      static_unsupported_total += gaps;
      windows_with_gaps += gaps > 0 ? 1 : 0;
    }
    window.clear();
    window_points = 0;
  };
  for (std::size_t i = 0; i < index.size(); ++i) {
    const double stamp = index[i].stamp_s;
    const auto T0 = truth_lidar(probe.ground_truth(), stamp, T_probe_base_lidar);
    const auto T1 = truth_lidar(probe.ground_truth(), stamp + period, T_probe_base_lidar);
    if (!T0 || !T1) continue;
    if ((T0->translation().head<2>() - centre).norm() > o.max_range_m + grid.tile_size_m()) continue;
    if (window_start < 0.0 || stamp >= window_start + o.window_s) {
      close_window();
      window_start = stamp;
    }
    FLEETMAP_RETURN_IF_ERROR(probe.scans().read(i, &scan, &scratch));
    for (const LidarPoint& p : scan.points) {
      const double u = std::clamp(static_cast<double>(p.time_offset_s) / period, 0.0, 1.0);
      const Eigen::Vector3d pl(p.x_m, p.y_m, p.z_m);
      const double range = pl.norm();
      if (!(range > 1.0 && range <= o.max_range_m)) continue;
      const Eigen::Vector3d a = *T0 * pl, b = *T1 * pl;  // motion within the sweep, linearly
      const Eigen::Vector3d pm = (1.0 - u) * a + u * b;
      const auto k = grid.key_of(pm.x(), pm.y());
      if (!k || !(*k == tile)) continue;
      WindowVoxel& w = window[key_of(pm, v)];
      w.scans.insert(i);
      ++w.points;
      w.min_range_m = std::min(w.min_range_m, range);
      ++window_points;
    }
  }
  close_window();

  // Places: 26-connected groups of the static unsupported voxels.
  std::vector<Place> places;
  std::unordered_map<VoxelKey, int, VoxelKeyHash> place_of;
  for (const auto& [seed, unused] : static_unsupported) {
    if (place_of.count(seed)) continue;
    Place place;
    std::vector<VoxelKey> stack{seed};
    place_of[seed] = static_cast<int>(places.size());
    while (!stack.empty()) {
      const VoxelKey k = stack.back();
      stack.pop_back();
      place.voxels.push_back(k);
      const auto& s = static_unsupported.at(k);
      place.probe_points += s.first;
      place.sum_m += s.first * (Eigen::Vector3d(k.ix, k.iy, k.iz) + Eigen::Vector3d::Constant(0.5)) * v;
      place.min_probe_range_m = std::min(place.min_probe_range_m, s.second);
      for (int a = -1; a <= 1; ++a)
        for (int b = -1; b <= 1; ++b)
          for (int c = -1; c <= 1; ++c) {
            const VoxelKey n{k.ix + a, k.iy + b, k.iz + c};
            if (static_unsupported.count(n) && !place_of.count(n)) {
              place_of[n] = static_cast<int>(places.size());
              stack.push_back(n);
            }
          }
    }
    places.push_back(std::move(place));
  }

  // What the recording did at each place: every sweep of the stretch...
  const std::set<std::size_t> fused(rebuilt.fused_scans.begin(), rebuilt.fused_scans.end());
  std::set<std::size_t> heldout;
  for (const HeldOutSweep& h : rebuilt.heldout) heldout.insert(h.scan_index);
  LidarScan rec;
  for (const auto& [scan_index, T] : rebuilt.poses) {
    FLEETMAP_RETURN_IF_ERROR(sweeps.read(scan_index, rec));
    for (const LidarPoint& p : rec.points) {
      const Eigen::Vector3d pl(p.x_m, p.y_m, p.z_m);
      const auto it = place_of.find(key_of(T * pl, v));
      if (it == place_of.end()) continue;
      Place& place = places[static_cast<std::size_t>(it->second)];
      ++place.rec_returns;
      place.rec_sweeps.insert(scan_index);
      if (fused.count(scan_index)) place.rec_fused_sweeps.insert(scan_index);
      if (heldout.count(scan_index)) place.rec_heldout_sweeps.insert(scan_index);
      place.min_rec_range_m = std::min(place.min_rec_range_m, pl.norm());
    }
  }
  // ...and the octree's fine voxels inside the place's coarse ones.
  const double r = fusion.settings().resolution_m;
  const int fine = std::max(1, static_cast<int>(std::lround(v / r)));
  for (Place& place : places) {
    for (const VoxelKey& k : place.voxels) {
      for (int a = 0; a < fine; ++a)
        for (int b = 0; b < fine; ++b)
          for (int c = 0; c < fine; ++c) {
            const Eigen::Vector3d p =
                Eigen::Vector3d(k.ix, k.iy, k.iz) * v + (Eigen::Vector3d(a, b, c).array() + 0.5).matrix() * r;
            const VoxelEvidence e = fusion.evidence_at(p);
            if (e.hits == 0) continue;
            ++place.fine_hit;
            place.max_hits = std::max(place.max_hits, e.hits);
            place.max_sweeps = std::max(place.max_sweeps, e.sweeps);
            place.max_occupancy = std::max(place.max_occupancy, e.occupancy);
            if (e.occupied) {
              ++place.fine_occupied;
            } else if (e.hits < fusion.settings().min_hits) {
              ++place.fine_below_min_hits;
            } else {
              ++place.fine_carved;
            }
          }
    }
    if (place.rec_returns == 0) {
      place.cause = "not seen";
    } else if (place.fine_hit == 0) {
      place.cause = "not fused";
    } else if (place.fine_occupied > 0) {
      place.cause = "dropped";
    } else if (place.fine_carved > 0) {
      place.cause = "carved";
    } else {
      place.cause = "min hits";
    }
  }
  std::sort(places.begin(), places.end(),
            [](const Place& a, const Place& b) { return a.probe_points > b.probe_points; });

  std::map<std::string, std::size_t> by_cause;
  for (const Place& p : places) by_cause[p.cause] += p.probe_points;
  const TileCloud& cloud = rebuilt.clouds.at(tile);
  if (o.json) {
    nlohmann::json pj = nlohmann::json::array();
    for (const Place& p : places) {
      const Eigen::Vector3d c = p.sum_m / static_cast<double>(std::max<std::size_t>(p.probe_points, 1));
      pj.push_back({{"centre_m", {c.x(), c.y(), c.z()}},
                    {"voxels", p.voxels.size()},
                    {"probe_points", p.probe_points},
                    {"min_probe_range_m", p.min_probe_range_m},
                    {"recording",
                     {{"returns", p.rec_returns},
                      {"sweeps", p.rec_sweeps.size()},
                      {"fused_sweeps", p.rec_fused_sweeps.size()},
                      {"heldout_sweeps", p.rec_heldout_sweeps.size()},
                      {"min_range_m", p.rec_returns ? p.min_rec_range_m : 0.0}}},
                    {"octree",
                     {{"fine_voxels_hit", p.fine_hit},
                      {"occupied", p.fine_occupied},
                      {"below_min_hits", p.fine_below_min_hits},
                      {"carved", p.fine_carved},
                      {"max_hits", p.max_hits},
                      {"max_sweeps", p.max_sweeps},
                      {"max_occupancy", p.max_occupancy}}},
                    {"cause", p.cause}});
    }
    std::cout << nlohmann::json{{"tile", {tile.ix, tile.iy}},
                                {"rebuilt_points", cloud.points.size()},
                                {"kept_unobserved_points", rebuilt.stats.kept_unobserved_points},
                                {"fused_sweeps", rebuilt.fused_scans.size()},
                                {"probe",
                                 {{"windows", windows},
                                  {"windows_with_gaps", windows_with_gaps},
                                  {"points", probe_points_total},
                                  {"static_unsupported_points", static_unsupported_total}}},
                                {"by_cause", by_cause},
                                {"places", pj}}
                     .dump(2)
              << "\n";
    return Status::Ok();
  }
  std::printf("tile %s rebuilt: %zu points (%zu kept unobserved), %zu sweeps fused of %zu in the stretch\n",
              o.tile.c_str(), cloud.points.size(), rebuilt.stats.kept_unobserved_points, rebuilt.fused_scans.size(),
              rebuilt.poses.size());
  std::printf("probe: %zu windows in the tile, %zu with static unsupported points; %zu of %zu points\n", windows,
              windows_with_gaps, static_unsupported_total, probe_points_total);
  for (const auto& [cause, n] : by_cause) std::printf("  %-10s %6zu probe points\n", cause.c_str(), n);
  for (const Place& p : places) {
    const Eigen::Vector3d c = p.sum_m / static_cast<double>(std::max<std::size_t>(p.probe_points, 1));
    std::printf(
        "place (%.1f, %.1f, %.1f) %zu voxels, %zu probe points from >= %.1f m | recording: %zu returns in "
        "%zu sweeps (%zu fused, %zu held out) from >= %.1f m | octree: %zu fine voxels hit, %zu occupied, "
        "%zu below min hits, %zu carved, max %u hits / %u sweeps, max p %.2f -> %s\n",
        c.x(), c.y(), c.z(), p.voxels.size(), p.probe_points, p.min_probe_range_m, p.rec_returns, p.rec_sweeps.size(),
        p.rec_fused_sweeps.size(), p.rec_heldout_sweeps.size(), p.rec_returns ? p.min_rec_range_m : 0.0, p.fine_hit,
        p.fine_occupied, p.fine_below_min_hits, p.fine_carved, p.max_hits, p.max_sweeps,
        static_cast<double>(p.max_occupancy), p.cause.c_str());
  }
  return Status::Ok();
}

}  // namespace

void add_repair_gaps_command(CLI::App& app, CommandContext& ctx) {
  auto o = std::make_shared<RepairGapsOptions>();
  CLI::App* cmd = app.add_subcommand(
      "repair-gaps",
      "Rebuild one tile as `repair --flagged` would (nothing committed) and list where a second pass finds it "
      "without structure, with what the recording did there");
  cmd->add_option("--dataset", o->dataset, "The repair's recording (dataset directory)")->required();
  cmd->add_option("--db", o->db, "Map database in the state the repair starts from")->required();
  cmd->add_option("--map", o->map, "Map name")->capture_default_str();
  cmd->add_option("--trajectory", o->trajectory, "The localizer's trajectory of the recording")->required();
  cmd->add_option("--tile", o->tile, "Tile IX,IY")->required();
  cmd->add_option("--probe", o->probe, "A second pass over the same world (dataset with ground truth)")->required();
  cmd->add_option("--config", o->config, "Settings file (TOML) with repair settings");
  cmd->add_option("--max-range", o->max_range_m, "Probe points farther from the sensor are not judged")
      ->capture_default_str();
  cmd->add_flag("--with-stretch", o->with_stretch,
                "Rebuild every tile of the tile's stretch with it, as the repair does (slower; same octree inside "
                "the tile)");
  cmd->add_option("--resolution", o->resolution_m, "Override the fusion's voxel size (m)");
  cmd->add_option("--min-hits", o->min_hits, "Override the fusion's minimum hits per voxel");
  cmd->add_option("--free-stop", o->free_stop_m, "Override the fusion's free_stop_m");
  cmd->add_flag("--json", o->json, "Print JSON");
  cmd->callback([o, &ctx] {
    const Status s = run_repair_gaps(*o);
    if (!s.ok()) ctx.exit_code = report_failure("repair-gaps", s);
  });
}

}  // namespace fleetmap::tools
