// MismatchHooks: how a filtered map method (ndt++, ndt++w) drives the tile
// mismatch monitor (tile_mismatch_monitor.hpp): the monitor follows the map
// window's tile loads, judges each scan at the posterior pose against every
// resident tile, and its verdicts exclude broken tiles from the match (when
// exclude_broken_tiles) and go to the report sink.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <vector>

#include "localizer/map_target_manager.hpp"
#include "localizer/tile_mismatch_monitor.hpp"

namespace fleetmap {

using MismatchReportSink = std::function<void(const MismatchReport&)>;

class MismatchHooks {
 public:
  // Attaches the monitor to `window`'s tile loads. `window` and `sink` (read
  // at each report, may be empty) must outlive the hooks; the window is
  // destroyed first, so its loader thread never sees a dead monitor.
  static Result<std::unique_ptr<MismatchHooks>> create(const TileMismatchSettings& settings, double tile_size_m,
                                                       MapTargetManager& window, bool exclude_broken_tiles,
                                                       const MismatchReportSink& sink);

  // Tiles the monitor judged broken are left out of the match.
  bool excludes_broken_tiles() const { return exclude_broken_tiles_; }
  // One tracked scan (sensor frame points) at the posterior pose.
  void observe(double stamp_s, const Eigen::Isometry3d& T_map_sensor, double pose_std_m,
               const std::vector<Eigen::Vector3f>& points, double disagreement_m);
  // Closes the open observation window (end of a run).
  void finish();
  const TileMismatchMonitor& monitor() const { return *monitor_; }

 private:
  MismatchHooks(MapTargetManager& window, bool exclude_broken_tiles, const MismatchReportSink& sink)
      : window_(window), exclude_broken_tiles_(exclude_broken_tiles), sink_(sink) {}
  void apply(const MismatchUpdate& update);

  MapTargetManager& window_;
  bool exclude_broken_tiles_;
  const MismatchReportSink& sink_;
  std::unique_ptr<TileMismatchMonitor> monitor_;
};

}  // namespace fleetmap
