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
// Tiles that overlap a box by less than (a) asks but more than nothing, or
// that overlap but were never within range, are *borderline* / *unseen*:
// listed, and a flag on them counts neither as a hit nor as a false alarm.
//
// Prediction. A tile is predicted broken when its fused validity is flagged
// after all its reports. Latency per true tile = (dataset time at which the
// fused flag first switched on, replaying the reports in observed order) −
// (dataset time the robot first saw the tile). Dataset times come from the
// reports' detail_json {"stamp_s", "first_seen_s"} (the contract with the
// mismatch detector); without them, stamp = (observed_unix_ms − start)/1000
// and first-seen is the truth's geometric first sighting (b).
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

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
  double min_tile_fraction = 0.10;    // of the tile's area (40 m^2 for 20 m tiles)
  double min_region_fraction = 0.25;  // of the box's area
  Status validate() const;
};

enum class TruthClass { kBroken, kBorderline, kUnseen };
const char* to_string(TruthClass c);

struct TruthTile {
  TileKey key;
  TruthClass truth = TruthClass::kBroken;
  double overlap_m2 = 0.0;       // largest overlap with any one box
  double min_distance_m = 0.0;   // closest approach of the route to the overlap
  std::optional<double> first_seen_s;  // first path sample within seen_range_m
  std::vector<std::string> regions;    // "corruptions/0 corrupt_removed", ...
};

// Every tile a box touches, classified; sorted by key.
Result<std::vector<TruthTile>> classify_truth_tiles(const std::vector<TruthRegion>& regions, const TileGrid& grid,
                                                    const std::vector<PathSample>& path,
                                                    const DetectionTruthSettings& settings);

// Area of the intersection of a convex polygon with an axis-aligned box
// (Sutherland–Hodgman clipping, then the shoelace formula); exposed for tests.
std::vector<Eigen::Vector2d> clip_convex_to_box(const std::vector<Eigen::Vector2d>& polygon, const Box2d& box);
double polygon_area(const std::vector<Eigen::Vector2d>& polygon);
double distance_to_polygon(const Eigen::Vector2d& p, const std::vector<Eigen::Vector2d>& polygon);

// One tile's fused reports, replayed in observed order.
struct TilePrediction {
  TileKey key;
  bool flagged = false;              // after every report
  double score = 1.0;
  std::size_t reports = 0;
  std::optional<double> first_flag_s;        // dataset time the flag first switched on
  std::optional<double> first_seen_report_s; // earliest first_seen_s in the tile's reports
};

// `start_unix_ms`: the dataset's stamp 0 on the reports' clock, used for
// reports whose detail_json has no stamp_s.
TilePrediction predict_tile(TileKey key, std::vector<MismatchReport> reports, const TileHeadRef& head,
                            const ValidityFusionSettings& settings, std::optional<std::int64_t> start_unix_ms);

struct TrueTileOutcome {
  TruthTile truth;
  bool detected = false;
  std::optional<double> latency_s;        // first flag − first seen (report's first_seen_s, else truth's)
  std::optional<double> latency_truth_s;  // first flag − truth's geometric first sighting
};

struct DetectionScore {
  std::size_t true_tiles = 0;
  std::size_t detected = 0;
  std::size_t false_flags = 0;
  std::optional<double> recall;     // nullopt when there is nothing to find
  std::optional<double> precision;  // nullopt when nothing is flagged outside borderline tiles
  std::vector<TrueTileOutcome> true_outcomes;  // by key
  std::vector<TileKey> missed;
  std::vector<TileKey> false_tiles;
  std::vector<TruthTile> borderline_flagged;   // flags on borderline / unseen tiles (not scored)
  std::vector<TruthTile> borderline;           // every borderline / unseen tile
  std::optional<double> latency_median_s;
  std::optional<double> latency_max_s;
};

DetectionScore score_detection(const std::vector<TruthTile>& truth, const std::vector<TilePrediction>& predictions);

}  // namespace fleetmap
