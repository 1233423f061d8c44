// What the receivers saw, by kind, for /metrics: every bad datagram is
// counted here and dropped. Relaxed atomics: written by one receiver
// thread each, read by the metrics page.
#pragma once

#include <atomic>
#include <cstdint>

namespace fleetmap::tools::robot {

struct InputCounters {
  std::atomic<std::uint64_t> lidar_packets{0};
  std::atomic<std::uint64_t> lidar_wrong_size{0};     // not 1206 bytes
  std::atomic<std::uint64_t> lidar_corrupt{0};        // bad block flag, azimuth, timestamp or return mode
  std::atomic<std::uint64_t> lidar_wrong_model{0};    // another product ID than --velodyne-model
  std::atomic<std::uint64_t> lidar_clock_dropped{0};  // refused by the clock policy
  std::atomic<std::uint64_t> sweeps{0};               // complete sweeps handed to the queue
  std::atomic<std::uint64_t> partial_sweeps{0};       // the leading sweep begun before the first packet
  std::atomic<std::uint64_t> nmea_datagrams{0};
  std::atomic<std::uint64_t> nmea_fixes{0};
  std::atomic<std::uint64_t> sensor_datagrams{0};
  std::atomic<std::uint64_t> sensor_malformed{0};  // wrong size, magic, version, kind or non-finite
  std::atomic<std::uint64_t> imu_samples{0};
  std::atomic<std::uint64_t> wheel_samples{0};
  std::atomic<std::uint64_t> aux_clock_dropped{0};  // IMU, wheel or GNSS refused by the clock policy
  std::atomic<std::uint64_t> oversized{0};          // a datagram larger than any expected one
};

}  // namespace fleetmap::tools::robot
