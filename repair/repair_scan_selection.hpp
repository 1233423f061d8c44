// Which sweeps a repair uses: those recorded while the flagged tiles were in
// view, plus a stretch before and after on valid map, where NDT against the
// intact neighbours gives the anchors that tie the rebuilt area to the rest
// of the map (issue 6: "anchored at both ends").
//
// The robot's poses come from the localizer's trajectory (the same run's
// `fleetmap localize` output, or a robot's upload); a sweep "sees" a tile
// when the robot was within view_radius_m of the tile's square. Runs of
// seeing sweeps closer in time than merge_gap_s form one stretch (a robot
// that glances away for a moment is still in the same pass); each stretch is
// then extended by anchor_margin_s on both sides, limited by the trajectory.
#pragma once

#include <cstddef>
#include <optional>
#include <vector>

#include <Eigen/Geometry>

#include "localizer/pose_estimate.hpp"
#include "mapserver/tile_grid.hpp"
#include "storage/status.hpp"
#include "storage/tile_key.hpp"

namespace fleetmap {

struct ScanSelectionSettings {
  double view_radius_m = 40.0;
  double merge_gap_s = 3.0;
  double anchor_margin_s = 8.0;
  // A trajectory gap longer than this around a sweep leaves it without a pose.
  double max_interpolation_gap_s = 0.5;
  Status validate() const;
};

struct RepairStretch {
  std::size_t first_scan = 0;  // inclusive, index into the scan stamps
  std::size_t last_scan = 0;   // inclusive
  std::size_t view_first_scan = 0;  // the part that saw the tiles
  std::size_t view_last_scan = 0;
  std::vector<TileKey> tiles_seen;  // of the requested tiles, sorted
  std::size_t size() const { return last_scan - first_scan + 1; }
};

// T_map_base at `stamp_s`, interpolated (slerp / lerp) between the two
// trajectory rows around it; nullopt outside the trajectory or across a gap
// longer than max_gap_s. `poses` must be sorted by stamp.
std::optional<Eigen::Isometry3d> interpolate_pose(const std::vector<PoseEstimate>& poses, double stamp_s,
                                                  double max_gap_s);

// The interpolated estimate itself (pose and its 1-sigmas), same rules.
std::optional<PoseEstimate> interpolate_estimate(const std::vector<PoseEstimate>& poses, double stamp_s,
                                                 double max_gap_s);

// Stretches in time order. kInvalidArgument for bad settings, no tiles or
// unsorted stamps; an empty result when no sweep saw any of the tiles.
Result<std::vector<RepairStretch>> select_repair_scans(const std::vector<double>& scan_stamps_s,
                                                       const std::vector<PoseEstimate>& trajectory,
                                                       const TileGrid& grid, const std::vector<TileKey>& tiles,
                                                       const ScanSelectionSettings& settings = {});

}  // namespace fleetmap
