// MismatchHooks: how a filtered map method (ndt++, ndt++w) drives the tile
// mismatch monitor (tile_mismatch_monitor.hpp): the monitor follows the map
// window's tile loads, judges each scan at the posterior pose against every
// resident tile, and its verdicts exclude broken tiles from the match (when
// exclude_broken_tiles) and go to the report sink.
//
// The monitor's per-tile structures are built by the window's tile listener
// after the window published its target (MapTargetManager::wait_target), so
// with `wait_for_tile_loads` (replays: deterministic) a judgement first waits
// for the listener to finish the latest re-plan (wait_idle), on the thread
// that judges, and only then takes the full target (built after the match
// target while tiles are excluded); without it (a live robot) it never
// waits for tiles.
//
// Overlapped (`overlap`): observe() copies the scan and judges it on a
// worker thread while the caller goes on with the next scan; settle() waits
// for that judgement and applies its verdicts on the caller's thread. The
// verdicts are the same as in order: the judgement reads only its copied
// inputs, the map window (which the caller keeps unchanged until it settles:
// no re-plan, no exclusion) and the monitor (whose tile loads come from
// those re-plans). A caller that used the window's trusted tiles before
// settling redoes that work when settle() says they changed.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <vector>

#include "localizer/background_job.hpp"
#include "localizer/map_target_manager.hpp"
#include "localizer/tile_mismatch_monitor.hpp"

namespace fleetmap {

using MismatchReportSink = std::function<void(const MismatchReport&)>;

// What settling an overlapped judgement did.
struct MismatchSettlement {
  // Tiles were excluded from or returned to the match (exclude_broken_tiles).
  bool trusted_tiles_changed = false;
  double judged_s = 0.0;  // wall time of the judgement on the worker
  double waited_s = 0.0;  // of it, the time settle() blocked
};

class MismatchHooks {
 public:
  // Attaches the monitor to `window`'s tile loads. `window` and `sink` (read
  // at each report, may be empty) must outlive the hooks; the window is
  // destroyed first, so its loader thread never sees a dead monitor.
  static Result<std::unique_ptr<MismatchHooks>> create(const TileMismatchSettings& settings, double tile_size_m,
                                                       MapTargetManager& window, bool exclude_broken_tiles,
                                                       const MismatchReportSink& sink, bool overlap = false,
                                                       bool wait_for_tile_loads = false);
  // Waits for an overlapped judgement (the window it reads must outlive it).
  ~MismatchHooks();

  // Tiles the monitor judged broken are left out of the match.
  bool excludes_broken_tiles() const { return exclude_broken_tiles_; }
  // One tracked scan (sensor frame points) at the posterior pose. Judged
  // and applied at once, or (overlapped) started on the worker after
  // settling the previous one.
  void observe(double stamp_s, const Eigen::Isometry3d& T_map_sensor, double pose_std_m,
               const std::vector<Eigen::Vector3f>& points, double disagreement_m);
  // An overlapped judgement is running or done but not yet applied.
  bool pending() const { return job_ && job_->started(); }
  // Waits for the pending judgement and applies it (nothing when none).
  MismatchSettlement settle();
  // Waits for a running judgement without applying it (teardown, before
  // the window goes).
  void wait_idle() {
    if (job_) job_->wait();
  }
  // Closes the open observation window (end of a run).
  void finish();
  // After settle() when overlapped.
  const TileMismatchMonitor& monitor() const { return *monitor_; }

 private:
  MismatchHooks(MapTargetManager& window, bool exclude_broken_tiles, const MismatchReportSink& sink,
                bool wait_for_tile_loads)
      : window_(window),
        exclude_broken_tiles_(exclude_broken_tiles),
        wait_for_tile_loads_(wait_for_tile_loads),
        sink_(sink) {}
  // Runs on the caller's thread or the worker; reads only scan_ and the window.
  void judge();
  // True when it changed which tiles the match trusts.
  bool apply(const MismatchUpdate& update);

  MapTargetManager& window_;
  bool exclude_broken_tiles_;
  bool wait_for_tile_loads_;
  const MismatchReportSink& sink_;
  std::unique_ptr<TileMismatchMonitor> monitor_;
  // The scan being judged: its own copy of the points and of the full target.
  MismatchScan scan_;
  std::vector<Eigen::Vector3f> points_;
  std::shared_ptr<const NdtTarget> full_target_;
  Result<MismatchUpdate> update_ = MismatchUpdate{};
  double judged_s_ = 0.0;
  std::unique_ptr<BackgroundJob> job_;  // null unless overlapped; last, so it stops first
};

}  // namespace fleetmap
