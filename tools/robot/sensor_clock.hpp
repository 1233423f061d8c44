// The robot's clock policy (docs/robot.md, "Clocks"): one time base for every
// sensor, seconds since an epoch (Unix time), taken from the sensors' own
// stamps when they are present and plausible.
//
// The first accepted stamp anchors the robot's sensor time; from then on
// the estimate is the newest accepted stamp plus the arrival time elapsed
// since it came. Per stream, a message is
//   - dropped as offset when its stamp is more than max_offset_s from the
//     estimate (an unsynchronised sensor, a clock that jumped);
//   - else dropped as stale when its stamp is not after the stream's
//     previous one (a reordered datagram, a clock stepping back a little);
//   - accepted after re-anchoring when one stream has stayed offset for
//     reanchor_after_s of arrival time while no other stream was accepted:
//     every sensor moved to a new timeline together (a clock step), so the
//     estimate follows and every stream's history restarts.
// Clocks that wrap (a Velodyne's µs past the hour, NMEA's time of day) are
// unwrapped to the period nearest the estimate (nearest_wrapped_unix_s).
//
// Thread safety: every method may be called from many threads.
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <mutex>

namespace fleetmap::tools::robot {

using SteadyTime = std::chrono::steady_clock::time_point;

enum class SensorStreamId { kLidar = 0, kImu, kWheel, kGnss };
inline constexpr int kSensorStreamCount = 4;
const char* stream_name(SensorStreamId id);

struct ClockSettings {
  double max_offset_s = 1.0;
  double reanchor_after_s = 2.0;
};

enum class ClockVerdict { kAccepted, kStale, kOffset, kReanchored };

struct StreamClockCounters {
  std::uint64_t accepted = 0, stale = 0, offset = 0, reanchors = 0;
};

class SensorClock {
 public:
  SensorClock(const ClockSettings& settings, SteadyTime start);

  ClockVerdict check(SensorStreamId stream, double stamp_s, SteadyTime arrival);
  // The robot's sensor time at `at` (seconds since the epoch).
  double estimate_s(SteadyTime at) const;
  // Times the timeline was re-anchored (the localizer restarts on it).
  std::uint64_t reanchors() const;
  std::array<StreamClockCounters, kSensorStreamCount> counters() const;

 private:
  double estimate_locked(SteadyTime at) const;

  struct Stream {
    bool has_last = false;
    double last_stamp_s = 0.0;
    bool in_offset_run = false;
    SteadyTime offset_run_start{};
    StreamClockCounters counters;
  };
  const ClockSettings settings_;
  const SteadyTime start_;
  mutable std::mutex mutex_;
  bool anchored_ = false;
  double newest_stamp_s_ = 0.0;
  SteadyTime newest_arrival_{};
  SteadyTime last_accept_arrival_{};
  std::uint64_t reanchors_ = 0;
  std::array<Stream, kSensorStreamCount> streams_;
};

// The period start k * period_s for which k * period_s + in_period_s is
// nearest to reference_unix_s (a wrapped clock's reading made absolute).
double nearest_period_start_unix_s(double in_period_s, double period_s, double reference_unix_s);

}  // namespace fleetmap::tools::robot
