// Detection scoring: how well the fused validity flags (validity_fusion.hpp)
// find the map damage a simulated run really had (DATASET/truth/regions.json,
// docs/dataset-format.md). Pure data in, scores out; `fleetmap eval-detection`
// (tools/cmd_eval_detection.cpp) wires a dataset and a store to it.
//
// Truth. A tile of the map grid is truly broken when
//   (a) a corruption or change box overlaps it by at least
//       min(min_tile_fraction * tile area, min_region_fraction * box area)
//       — a box corner grazing a tile does not make it broken, while a thin
//       structure (a 3 m wide hoarding) that lies mostly in one tile does; and
//   (b) the route saw that overlap: some ground-truth position lies within
//       seen_range_m of the overlap polygon.
//   (c) when the dataset has both clouds (prior_map.pcd and
//       truth/current_scene.pcd): the map and the world really differ in
//       that overlap — at least min_changed_voxels voxels of
//       change_resolution_m occupied by exactly one of the two. A box
//       corner over empty ground the survey never had points on (both
//       clouds empty there) changes nothing a robot could see.
//   (d) damage spills past its box: a corruption's displaced points land
//       outside it (N(0, 0.6 m) per axis in the simulator) and the map's
//       tiles hold them where they land. A tile the box misses but whose map differs
//       from the world in >= min_changed_voxels voxels within
//       spill_margin_m of the box holds that damage in a band along its
//       edge: borderline (or unseen), never intact, never broken.
// Tiles that overlap a box by less than (a) asks but more than nothing, or
// that overlap but were never within range, or whose overlap holds no
// change (c), are *borderline* / *unseen* / *unchanged*: listed, and a flag
// on them counts neither as a hit nor as a false alarm. So are broken tiles
// whose damage no recorded scan returned from (*unsighted*, after the
// sightings below: damage inside a closed solid): no sensor can see it, and
// its latency from the first return on the damage is undefined.
//
// Sightings (from the recorded scans at the ground-truth poses, not from
// the detector): a tile is seen at the first scan with >= min_sight_returns
// returns within sight_range_m that fall in the tile, and its damage at the
// first scan with that many in the tile's part of a box — the earliest the
// lidar could know anything about the damage. With rule (c)'s clouds, the
// change is seen at the first scan with >= min_change_returns returns in
// the tile within one voxel (its 3x3x3 block) of a voxel where map and
// world differ: the first scan that puts enough returns on the changed
// surface itself to judge it. A box is drawn around the damage, but a
// hoarding in it is a 3 m strip that a robot 40 m away sees a few returns
// of, and displaced (noisy) points show only where a surface lies near
// them; the box part of a tile can be "seen" seconds before the change is.
//
// Prediction. A tile is predicted broken when its fused validity is flagged
// after all its reports. Its flag's whole path is kept too (every switch,
// replayed report by report): an intact tile flagged for a while and then
// unflagged is a *transient* false flag (a repair run then takes it), and a
// broken tile's first flag may be withdrawn before the flag that stays. Latencies per true tile, all from the dataset
// time at which the fused flag first switched on (replaying the reports in observed order; the report's detail_json
// "stamp_s", else (observed_unix_ms − start)/1000):
//  - latency_tile_s: minus the tile's first sighting in the scans (the
//    issue's "within 2 s of first seeing the tile");
//  - latency_damage_s: minus the first sighting of its damaged part;
//  - latency_change_s: minus the first scan with enough returns on the
//    changed voxels themselves (the fairest: the detector cannot know
//    earlier); the tile and damage measures are kept as the stricter ones;
//  - latency_s: minus the detector's own first_seen_s (detail_json), else
//    the geometric first sighting (b) — kept to compare with older runs.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "mapserver/tile_grid.hpp"
#include "mapserver/validity_fusion.hpp"
#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

struct TruthRegion {
  std::string set;   // "corruptions" or "changes"
  std::string kind;  // "corrupt_noise", "change_added", ...
  int id = 0;
  std::array<Eigen::Vector2d, 4> corners_m;  // map frame, in order around the box
};

// The corruption and change boxes of a regions.json text.
Result<std::vector<TruthRegion>> parse_truth_regions(const std::string& regions_json);

struct PathSample {
  double stamp_s = 0.0;
  double x_m = 0.0;
  double y_m = 0.0;
};

struct DetectionTruthSettings {
  double seen_range_m = 30.0;
  double min_tile_fraction = 0.10;        // of the tile's area (40 m^2 for 20 m tiles)
  double min_region_fraction = 0.25;      // of the box's area
  double change_resolution_m = 0.4;       // voxels of the map-vs-world comparison (c)
  std::uint64_t min_changed_voxels = 25;  // ~4 m^2 of surface at 0.4 m
  // Rule (d): how far outside a box its damage may spill (5 sigma of the
  // simulator's 0.6 m displacement); 0 turns the rule off.
  double spill_margin_m = 3.0;
  double sight_range_m = 50.0;         // returns farther from the sensor do not sight (the detector's max_range_m)
  std::size_t min_sight_returns = 10;  // returns in one scan that sight a tile or its damage
  // Returns in one scan on a tile's changed voxels that let it be judged:
  // the detector needs about 20 a scan (90 static new points in a 0.5 s
  // window, or a quarter of its >= 40 points unexplained).
  std::size_t min_change_returns = 20;
  Status validate() const;
};

enum class TruthClass { kBroken, kBorderline, kUnseen, kUnchanged, kUnsighted };
const char* to_string(TruthClass c);

struct TruthTile {
  TileKey key;
  TruthClass truth = TruthClass::kBroken;
  double overlap_m2 = 0.0;                             // largest overlap with any one box
  double min_distance_m = 0.0;                         // closest approach of the route to the overlap
  std::optional<double> first_seen_s;                  // first path sample within seen_range_m
  std::vector<std::string> regions;                    // "corruptions/0 corrupt_removed", ...
  std::optional<std::uint64_t> changed_voxels;         // (c), largest over the boxes; unset without both clouds
  std::vector<std::vector<Eigen::Vector2d>> overlaps;  // each box's part of the tile
  std::optional<double> seen_tile_s;                   // first sighting of the tile in the scans
  std::optional<double> seen_damage_s;                 // ...of its overlaps
  // Packed keys (pack_voxel at change_resolution_m) of the changed voxels in
  // the tile's overlaps, sorted; empty without rule (c).
  std::vector<std::uint64_t> changed_keys;
  std::optional<double> seen_change_s;  // first scan with min_change_returns on them
};

// Packed voxel key of a point (21 bits per axis, +-4e5 voxels), and the
// centres of the voxels occupied by exactly one of two key sets (any order,
// duplicates allowed): where the map and the world differ.
std::uint64_t pack_voxel(const Eigen::Vector3d& p_m, double resolution_m);
std::vector<Eigen::Vector3d> changed_voxel_centres(std::vector<std::uint64_t> map_keys,
                                                   std::vector<std::uint64_t> scene_keys, double resolution_m);

// Every tile a box touches, classified; sorted by key. `changed` (the
// centres from changed_voxel_centres) enables rule (c).
Result<std::vector<TruthTile>> classify_truth_tiles(const std::vector<TruthRegion>& regions, const TileGrid& grid,
                                                    const std::vector<PathSample>& path,
                                                    const DetectionTruthSettings& settings,
                                                    const std::vector<Eigen::Vector3d>* changed = nullptr);

// One recorded scan (returns in the map frame at the ground-truth pose):
// sets seen_tile_s / seen_damage_s / seen_change_s of the tiles it is the
// first to sight.
void record_sightings(std::vector<TruthTile>& tiles, const TileGrid& grid, double stamp_s,
                      const Eigen::Vector3d& sensor_m, const std::vector<Eigen::Vector3d>& returns_m,
                      const DetectionTruthSettings& settings);

// After every scan's sightings: broken tiles whose damage no scan sighted
// become kUnsighted. Returns how many.
std::size_t mark_unsighted_damage(std::vector<TruthTile>& tiles);

// Area of the intersection of a convex polygon with an axis-aligned box
// (Sutherland–Hodgman clipping, then the shoelace formula); exposed for tests.
std::vector<Eigen::Vector2d> clip_convex_to_box(const std::vector<Eigen::Vector2d>& polygon, const Box2d& box);
double polygon_area(const std::vector<Eigen::Vector2d>& polygon);
double distance_to_polygon(const Eigen::Vector2d& p, const std::vector<Eigen::Vector2d>& polygon);

// One tile's fused reports, replayed in observed order.
struct TilePrediction {
  TileKey key;
  bool flagged = false;  // after every report
  double score = 1.0;
  std::size_t reports = 0;
  std::optional<double> first_flag_s;         // dataset time the flag first switched on
  std::optional<double> first_seen_report_s;  // earliest first_seen_s in the tile's reports
  // Every switch of the flag, in dataset time: on at flag_on_s[i], off at
  // flag_off_s[i] (one fewer off when the tile ends flagged). A repair acts
  // on the flags of the moment, so a flag later withdrawn still counts.
  std::vector<double> flag_on_s;
  std::vector<double> flag_off_s;
};

// Seconds a tile was flagged: its closed intervals, and an open one until
// run_end_s (not counted without it).
double flagged_seconds(const TilePrediction& p, std::optional<double> run_end_s);

// `start_unix_ms`: the dataset's stamp 0 on the reports' clock, used for
// reports whose detail_json has no stamp_s.
TilePrediction predict_tile(TileKey key, std::vector<MismatchReport> reports, const TileHeadRef& head,
                            const ValidityFusionSettings& settings, std::optional<std::int64_t> start_unix_ms);

struct TrueTileOutcome {
  TruthTile truth;
  bool detected = false;
  std::optional<double> latency_s;         // first flag − first seen (report's first_seen_s, else truth's)
  std::optional<double> latency_truth_s;   // first flag − truth's geometric first sighting
  std::optional<double> latency_tile_s;    // first flag − seen_tile_s
  std::optional<double> latency_damage_s;  // first flag − seen_damage_s
  std::optional<double> latency_change_s;  // first flag − seen_change_s
  // The first flag was withdrawn later (the tile may be flagged again, or
  // missed at the end), and the rise of the flag that stays (detected only).
  bool first_flag_withdrawn = false;
  std::optional<double> stay_flag_s;
  std::optional<double> latency_damage_stays_s;  // stay_flag_s − seen_damage_s
  std::optional<double> latency_change_stays_s;  // stay_flag_s − seen_change_s
};

// A tile the truth calls intact (no truth tile at all) that was flagged at
// some report time: at the end (a false flag) or for a while (transient).
struct FalseFlagHistory {
  TileKey key;
  bool flagged_at_end = false;
  double first_flag_s = 0.0;
  double flagged_s = 0.0;  // flagged_seconds (open interval to the run's end)
  std::size_t flags = 0;   // times the flag switched on
};

struct LatencyStats {
  std::size_t count = 0;
  std::optional<double> median_s, p90_s, max_s;  // p90: nearest rank
};
LatencyStats latency_stats(std::vector<double> latencies_s);

struct DetectionScore {
  std::size_t true_tiles = 0;
  std::size_t detected = 0;
  std::size_t false_flags = 0;
  std::optional<double> recall;                // nullopt when there is nothing to find
  std::optional<double> precision;             // nullopt when nothing is flagged outside borderline tiles
  std::vector<TrueTileOutcome> true_outcomes;  // by key
  std::vector<TileKey> missed;
  std::vector<TileKey> false_tiles;
  std::vector<TruthTile> borderline_flagged;  // flags on borderline / unseen tiles (not scored)
  std::vector<TruthTile> borderline;          // every borderline / unseen tile
  std::optional<double> latency_median_s;     // of latency_s
  std::optional<double> latency_max_s;
  LatencyStats latency_reported;  // latency_s
  LatencyStats latency_tile;      // latency_tile_s
  LatencyStats latency_damage;    // latency_damage_s
  LatencyStats latency_change;    // latency_change_s
  // Flags of the moment: intact tiles ever flagged (by key), those flagged
  // for a while but not at the end, and the longest such while.
  std::vector<FalseFlagHistory> ever_false;
  std::size_t transient_false_flags = 0;
  std::optional<double> transient_false_max_s;
  std::size_t withdrawn_first_flags = 0;  // truly broken tiles whose first flag was withdrawn
  LatencyStats latency_damage_stays;      // latency_damage_stays_s
  LatencyStats latency_change_stays;      // latency_change_stays_s
};

// run_end_s: the dataset's last stamp, closing the flags still on at the end.
DetectionScore score_detection(const std::vector<TruthTile>& truth, const std::vector<TilePrediction>& predictions,
                               std::optional<double> run_end_s = std::nullopt);

}  // namespace fleetmap
