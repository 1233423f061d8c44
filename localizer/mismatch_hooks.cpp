#include "localizer/mismatch_hooks.hpp"

namespace fleetmap {

Result<std::unique_ptr<MismatchHooks>> MismatchHooks::create(const TileMismatchSettings& settings, double tile_size_m,
                                                             MapTargetManager& window, bool exclude_broken_tiles,
                                                             const MismatchReportSink& sink) {
  std::unique_ptr<MismatchHooks> hooks(new MismatchHooks(window, exclude_broken_tiles, sink));
  FLEETMAP_ASSIGN_OR_RETURN(hooks->monitor_, TileMismatchMonitor::create(settings, tile_size_m));
  TileMismatchMonitor* monitor = hooks->monitor_.get();
  // Octrees are built on the loader thread, off the matcher's path. A
  // tile whose octree fails is only left out of the ray checks.
  window.set_tile_listener({[monitor](const LoadedTile& tile) { (void)monitor->on_tile_loaded(tile.cloud); },
                            [monitor](TileKey key) { monitor->on_tile_unloaded(key); }});
  return hooks;
}

void MismatchHooks::observe(double stamp_s, const Eigen::Isometry3d& T_map_sensor, double pose_std_m,
                            const std::vector<Eigen::Vector3f>& points, double disagreement_m) {
  // Judged against every resident tile (excluded ones too), at the posterior pose.
  const auto full = window_.full_target();
  MismatchScan scan;
  scan.stamp_s = stamp_s;
  scan.T_map_sensor = T_map_sensor;
  scan.points_sensor = &points;
  scan.target = full.get();
  scan.prediction_disagreement_m = disagreement_m;
  scan.pose_std_m = pose_std_m;
  auto lookup = [this](TileKey key) {
    const TileWindowState s = window_.tile_state(key);
    TileMapState m;
    m.version = s.version;
    m.presence = s.presence == TileWindowState::Presence::kResident ? TileMapState::Presence::kResident
                 : s.presence == TileWindowState::Presence::kAbsent ? TileMapState::Presence::kAbsent
                                                                    : TileMapState::Presence::kUnknown;
    return m;
  };
  auto update = monitor_->observe(scan, lookup);
  if (update.ok()) apply(*update);
}

void MismatchHooks::apply(const MismatchUpdate& update) {
  if (exclude_broken_tiles_) {
    for (const TileKey& key : update.became_broken) window_.exclude_tile(key);
    for (const TileKey& key : update.became_ok) window_.include_tile(key);
  }
  if (sink_) {
    for (const MismatchReport& r : update.reports) sink_(r);
  }
}

void MismatchHooks::finish() { apply(monitor_->finish()); }

}  // namespace fleetmap
