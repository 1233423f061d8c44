// `fleetmap robot`'s live runtime (docs/robot.md): receiver threads decode
// UDP sensor traffic into the bounded input queue, the matcher thread feeds
// the Localizer (localizer/localizer_pipeline.hpp) the newest complete sweep
// with every IMU/wheel/GNSS message up to its end, and each pose goes out as
// a JSON line over UDP, on the HTTP endpoint and into the trajectory. Tiles
// come through the TileClient (memory and disk cache, offline mode), reports
// through the ReportUploader's outbox.
//
// Thread safety: run() once, from one thread; request_stop() from any.
#pragma once

#include <atomic>

#include "storage/status.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/robot/robot_options.hpp"

namespace fleetmap::tools::robot {

// What a finished run did, for the command's summary.
struct RobotRunSummary {
  std::uint64_t sweeps = 0, skipped = 0, poses = 0, bad_packets = 0;
  double latency_p50_s = 0.0, latency_p99_s = 0.0, latency_max_s = 0.0;
  double wall_s = 0.0;
};

// Runs until `stop` turns true or options.duration_s passes. `options`
// holds the rig and the file's [robot] tables already
// (robot_settings.hpp); `file` (may be null) gives the localizer's
// [localize] tables. `on_ready` (may be empty) gets a line naming the bound
// ports once every input and output is open.
Result<RobotRunSummary> run_robot(const RobotOptions& options, const SettingsFile* file, const std::atomic<bool>& stop,
                                  void (*on_ready)(const std::string& line));

}  // namespace fleetmap::tools::robot
