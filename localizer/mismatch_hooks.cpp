#include "localizer/mismatch_hooks.hpp"

#include <chrono>

#include "localizer/scan_stage_times.hpp"

namespace fleetmap {

Result<std::unique_ptr<MismatchHooks>> MismatchHooks::create(const TileMismatchSettings& settings, double tile_size_m,
                                                             MapTargetManager& window, bool exclude_broken_tiles,
                                                             const MismatchReportSink& sink, bool overlap,
                                                             bool wait_for_tile_loads) {
  std::unique_ptr<MismatchHooks> hooks(new MismatchHooks(window, exclude_broken_tiles, sink, wait_for_tile_loads));
  FLEETMAP_ASSIGN_OR_RETURN(hooks->monitor_, TileMismatchMonitor::create(settings, tile_size_m));
  TileMismatchMonitor* monitor = hooks->monitor_.get();
  // Octrees are built on the loader thread, off the matcher's path. A
  // tile whose octree fails is only left out of the ray checks.
  // Tiles loaded ahead get theirs built ahead too, so a re-plan's listener
  // (what a judgement waits for) mostly only puts them in place.
  // A version that is not the survey's holds a later recording's points
  // (a repair, an edit): the survey's lines of sight through it are unknown.
  auto rebuilt = [](const LoadedTile& tile) { return tile.info.source != VersionSource::kSurvey; };
  window.set_tile_listener(
      {[monitor, rebuilt](const LoadedTile& tile) { (void)monitor->on_tile_loaded(tile.cloud, rebuilt(tile)); },
       [monitor](TileKey key) { monitor->on_tile_unloaded(key); },
       [monitor, rebuilt](const LoadedTile& tile) { (void)monitor->on_tile_loaded_ahead(tile.cloud, rebuilt(tile)); },
       [monitor](TileKey key) { monitor->on_tile_dropped_ahead(key); }});
  if (overlap) hooks->job_ = std::make_unique<BackgroundJob>("fm-mismatch", [h = hooks.get()] { h->judge(); });
  return hooks;
}

MismatchHooks::~MismatchHooks() { job_.reset(); }

void MismatchHooks::observe(double stamp_s, const Eigen::Isometry3d& T_map_sensor, double pose_std_m,
                            const std::vector<Eigen::Vector3f>& points, double disagreement_m) {
  (void)settle();  // the caller settles first; a judgement never overlaps the next one
  scan_.stamp_s = stamp_s;
  scan_.T_map_sensor = T_map_sensor;
  scan_.prediction_disagreement_m = disagreement_m;
  scan_.pose_std_m = pose_std_m;
  if (!job_) {
    scan_.points_sensor = &points;
    judge();
    if (update_.ok()) apply(*update_);
    return;
  }
  points_.assign(points.begin(), points.end());  // capacity kept scan after scan
  scan_.points_sensor = &points_;
  job_->start();
}

void MismatchHooks::judge() {
  // The monitor must have seen every tile of the window it judges against.
  if (wait_for_tile_loads_) window_.wait_idle();
  const auto start = std::chrono::steady_clock::now();
  // Judged against every resident tile (excluded ones too), at the posterior
  // pose; taken after the wait, since a re-plan builds it after the match target.
  full_target_ = window_.full_target();
  scan_.target = full_target_.get();
  auto lookup = [this](TileKey key) {
    const TileWindowState s = window_.tile_state(key);
    TileMapState m;
    m.version = s.version;
    m.presence = s.presence == TileWindowState::Presence::kResident ? TileMapState::Presence::kResident
                 : s.presence == TileWindowState::Presence::kAbsent ? TileMapState::Presence::kAbsent
                                                                    : TileMapState::Presence::kUnknown;
    return m;
  };
  update_ = monitor_->observe(scan_, lookup);
  judged_s_ = seconds_since(start);
}

MismatchSettlement MismatchHooks::settle() {
  MismatchSettlement s;
  if (!pending()) return s;
  const auto start = std::chrono::steady_clock::now();
  job_->wait();
  s.waited_s = seconds_since(start);
  s.judged_s = judged_s_;
  if (update_.ok()) s.trusted_tiles_changed = apply(*update_);
  return s;
}

bool MismatchHooks::apply(const MismatchUpdate& update) {
  bool changed = false;
  if (exclude_broken_tiles_) {
    for (const TileKey& key : update.became_broken) window_.exclude_tile(key);
    for (const TileKey& key : update.became_ok) window_.include_tile(key);
    changed = !update.became_broken.empty() || !update.became_ok.empty();
  }
  if (sink_) {
    for (const MismatchReport& r : update.reports) sink_(r);
  }
  return changed;
}

void MismatchHooks::finish() {
  (void)settle();
  if (wait_for_tile_loads_) window_.wait_idle();
  (void)apply(monitor_->finish());
}

}  // namespace fleetmap
