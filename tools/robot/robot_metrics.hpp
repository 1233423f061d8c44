// /metrics of `fleetmap robot` in the Prometheus text format (0.0.4): a
// snapshot the runtime fills, formatted here. Names and meanings are listed
// in docs/robot.md ("Metrics").
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "api/tile_client.hpp"
#include "localizer/map_target_manager.hpp"
#include "localizer/pose_estimate.hpp"
#include "sensors/nmea.hpp"
#include "tools/robot/input_queue.hpp"
#include "tools/robot/sensor_clock.hpp"

namespace fleetmap::tools::robot {

struct RobotMetricsSnapshot {
  // End-to-end latency quantiles over the recent window, sum and count over the run.
  double latency_p50_s = 0.0, latency_p90_s = 0.0, latency_p99_s = 0.0, latency_max_s = 0.0;
  double latency_sum_s = 0.0;
  std::uint64_t latency_count = 0;
  double processing_last_s = 0.0;  // the matcher's time on the last sweep
  std::size_t sweep_queue_depth = 0, aux_queue_depth = 0;
  InputQueueCounters queue;
  // Bad input by kind (label value -> count) and the inputs' good traffic.
  std::array<std::pair<const char*, std::uint64_t>, 12> bad_packets{};
  std::uint64_t lidar_packets = 0, sweeps_decoded = 0, gnss_fixes = 0, imu_samples = 0, wheel_samples = 0;
  std::array<StreamClockCounters, kSensorStreamCount> clock{};
  std::uint64_t localizer_restarts = 0, input_errors = 0;
  std::uint64_t poses = 0;
  std::array<std::uint64_t, 5> status_counts{};  // by LocalizerStatus
  bool have_pose = false;
  LocalizerStatus status = LocalizerStatus::kInitializing;
  bool divergence_alarm = false;
  MapWindowStatus map;
  bool server_online = false;
  api::TileClientStats tiles;
  std::uint64_t reports_enqueued = 0, reports_delivered = 0;
  double uptime_s = 0.0;
};

std::string format_prometheus(const RobotMetricsSnapshot& m);

}  // namespace fleetmap::tools::robot
