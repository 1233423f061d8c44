// ScanStageTimes: where one on_scan call spent its wall time, stage by stage,
// for benchmarks (`fleetmap bench localize`) and profiling. Measured with
// steady_clock around each stage; a stage that did not run stays 0.
#pragma once

#include <array>
#include <chrono>

namespace fleetmap {

struct ScanStageTimes {
  // Map window: re-plan, waiting for tile loads, taking the current target.
  double tile_window_s = 0.0;
  double deskew_s = 0.0;
  // Range filter and voxel-grid downsampling of the source.
  double downsample_s = 0.0;
  // The tracking match, all levels; per level coarsest first
  // (NdtResult::level_elapsed_s).
  double match_s = 0.0;
  std::array<double, 4> match_level_s{};
  // Recovery and start-up searches (relocalizer.hpp), when they ran.
  double relocalize_s = 0.0;
  // The filter's update with the match (the IMU and GNSS updates run in
  // on_imu / on_gnss and are timed by the caller).
  double filter_update_s = 0.0;
  // Mismatch monitor (tile_mismatch_monitor.hpp), when detection is on:
  // its judgement's time; overlapped (LocalizerSettings::overlap_mismatch),
  // the previous scan's judgement, run beside this scan and settled in it.
  double mismatch_s = 0.0;
  // The part of this scan's time the monitor took: all of mismatch_s in
  // order, the wait for the judgement when overlapped.
  double mismatch_wait_s = 0.0;
  // This scan was matched while the previous one was being judged, and was
  // tracked a second time because that judgement changed the trusted tiles.
  bool overlapped = false;
  bool retracked = false;
};

// Wall seconds from `start` to now, for the stage times above.
inline double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace fleetmap
