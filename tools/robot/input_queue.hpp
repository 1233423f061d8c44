// The bounded hand-over between the receiver threads and the matcher
// (docs/robot.md, "Real time").
//
// Sweeps: at most sweep_capacity complete sweeps wait; the matcher always
// takes the newest, and every older one still waiting is skipped (counted),
// as is the oldest when a push finds the queue full. IMU, wheel and GNSS
// messages wait in one queue per kind (each in stamp order: the clock policy
// drops stale stamps), at most aux_capacity in all, the oldest dropped
// beyond that. With a sweep the matcher takes every message up to the
// sweep's end (stamp + sweep period), merged in (stamp, kind) order, the
// order of a dataset replay (tools/dataset/sensor_stream.hpp): skipped
// sweeps lose their match, never the IMU. An IMU or wheel message older
// than what was already handed over is late: dropped, counted; a late GNSS
// fix is counted and goes with the next sweep.
//
// Thread safety: every method may be called from many threads.
#pragma once

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <variant>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "tools/robot/sensor_clock.hpp"

namespace fleetmap::tools::robot {

struct TimedSweep {
  LidarScan scan;
  SteadyTime completed_at{};  // arrival of the last packet holding its points
};

using AuxMessage = std::variant<ImuSample, WheelSpeed, GnssFix>;

struct InputQueueCounters {
  std::uint64_t sweeps_in = 0, sweeps_skipped = 0, aux_dropped = 0;
  std::uint64_t aux_late = 0;   // IMU or wheel older than what was handed over: dropped
  std::uint64_t gnss_late = 0;  // GNSS fixes older than that: handed over with the next sweep
};

class InputQueue {
 public:
  InputQueue(std::size_t sweep_capacity, std::size_t aux_capacity);

  void push_sweep(TimedSweep sweep);
  void push_aux(const AuxMessage& message);
  // Receivers call this with SensorClock::reanchors() before they push: on
  // a new count the clock moved to another timeline, so what waits is of
  // the old one (dropped; sweeps counted as skipped) and the IMU watermark
  // and the late-message bound restart, else every message of a timeline
  // that stepped back would be late.
  void follow_timeline(std::uint64_t reanchors);
  // Ends every wait.
  void close();

  // Blocks until a sweep waits (true) or close() (false). Waits up to
  // aux_wait_s more for an IMU sample stamped after the sweep's end, when
  // an IMU is heard at all. `aux` is cleared and filled.
  bool take(double sweep_period_s, double aux_wait_s, TimedSweep& sweep, std::vector<AuxMessage>& aux);
  // Every waiting aux message, for the end of a run.
  void drain_aux(std::vector<AuxMessage>& aux);

  std::size_t sweep_depth() const;
  std::size_t aux_depth() const;
  InputQueueCounters counters() const;

 private:
  void take_aux_until_locked(double end_s, std::vector<AuxMessage>& aux);

  const std::size_t sweep_capacity_, aux_capacity_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<TimedSweep> sweeps_;
  std::array<std::deque<AuxMessage>, 3> aux_;  // by variant index: IMU, wheel, GNSS
  std::size_t aux_count_ = 0;
  double imu_watermark_s_ = -1e300;
  bool imu_heard_ = false;
  double delivered_until_s_ = -1e300;
  bool closed_ = false;
  std::uint64_t timeline_ = 0;
  InputQueueCounters counters_;
};

double aux_stamp(const AuxMessage& m);

}  // namespace fleetmap::tools::robot
