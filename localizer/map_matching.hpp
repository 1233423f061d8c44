// MapMatching: the map side shared by the methods that match scans against
// the map (ndt+, ndt++, ndt++w): the NDT matcher, the window of tiles it
// matches against (map_target_manager.hpp), and the per-point tile lookups
// those methods judge a match with. Matches and searches made through it
// add their time to the scan's ScanStageTimes.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <vector>

#include "localizer/map_target_manager.hpp"
#include "localizer/ndt_matcher.hpp"
#include "localizer/relocalizer.hpp"
#include "localizer/scan_stage_times.hpp"
#include "mapserver/tile_source.hpp"

namespace fleetmap {

class MapMatching {
 public:
  // `tiles` must outlive the MapMatching. wait_for_tiles: block on tile
  // loads after a re-plan (replays: deterministic output).
  static Result<std::unique_ptr<MapMatching>> create(TileSource& tiles, const NdtMatcherSettings& ndt,
                                                     const NdtVoxelSettings& voxel, const MapWindowSettings& window,
                                                     bool wait_for_tiles);

  NdtMatcher& matcher() { return *matcher_; }
  MapTargetManager& window() { return *window_; }
  const MapTargetManager& window() const { return *window_; }

  // The matching target after posting the robot's position to the window.
  std::shared_ptr<const NdtTarget> current_target(const Eigen::Vector3d& position_m, ScanStageTimes& times);
  // current_target() in two halves, so that work that needs no map runs
  // beside the tile loads of a re-plan: post_position() returns whether it
  // re-planned, take_target() then waits for the loads (wait_for_tiles; the
  // target's, not the tile listener's: MapTargetManager::wait_target).
  bool post_position(const Eigen::Vector3d& position_m, ScanStageTimes& times);
  std::shared_ptr<const NdtTarget> take_target(bool replanned, ScanStageTimes& times);
  // The tracking match, timed into times.match_s and match_level_s;
  // fine_only: on the target's finest level alone, not its coarse levels.
  Result<NdtResult> align(const NdtTarget& target, const std::vector<Eigen::Vector3f>& points,
                          const Eigen::Isometry3d& T_target_sensor_guess, ScanStageTimes& times,
                          bool fine_only = false);
  // relocalize() (relocalizer.hpp), timed into times.relocalize_s.
  Result<RelocalizationResult> relocalize(const NdtTarget& target, const std::vector<Eigen::Vector3f>& points_sensor,
                                          const Eigen::Isometry3d& T_base_sensor,
                                          const Eigen::Isometry3d& rough_T_map_base,
                                          const RelocalizationSettings& settings, ScanStageTimes& times);

  // Fraction of the points (sensor frame, placed with T_map_sensor) over
  // tiles resident in the map window and not excluded.
  double coverage(const std::vector<Eigen::Vector3f>& points, const Eigen::Isometry3d& T_map_sensor) const;
  // The scan points that do not fall (placed with T_map_sensor) on a tile
  // left out as broken: at the border of an excluded tile its points found
  // the neighbour's edge cells and pulled the match along the street.
  // `points` itself when `exclusion_on` is false or nothing is excluded;
  // else a member buffer reused scan after scan.
  const std::vector<Eigen::Vector3f>& points_over_trusted_tiles(const std::vector<Eigen::Vector3f>& points,
                                                                const Eigen::Isometry3d& T_map_sensor,
                                                                bool exclusion_on);

 private:
  MapMatching(TileSource& tiles, bool wait_for_tiles) : tiles_(tiles), wait_for_tiles_(wait_for_tiles) {}
  // on_point(point, state) for each point (sensor frame, placed with
  // T_map_sensor) with the map window's state of the tile it falls on.
  template <typename OnPoint>
  void for_each_point_with_tile_state(const std::vector<Eigen::Vector3f>& points, const Eigen::Isometry3d& T_map_sensor,
                                      OnPoint&& on_point) const;

  TileSource& tiles_;
  bool wait_for_tiles_;
  std::unique_ptr<NdtMatcher> matcher_;
  std::unique_ptr<MapTargetManager> window_;
  std::vector<Eigen::Vector3f> trusted_points_;  // points_over_trusted_tiles' buffer
  std::vector<const NdtTarget*> fine_level_;     // align(fine_only)'s one-level list, reused
};

}  // namespace fleetmap
