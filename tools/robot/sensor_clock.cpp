#include "tools/robot/sensor_clock.hpp"

#include <cmath>

namespace fleetmap::tools::robot {

namespace {
double seconds_between(SteadyTime from, SteadyTime to) { return std::chrono::duration<double>(to - from).count(); }
}  // namespace

const char* stream_name(SensorStreamId id) {
  switch (id) {
    case SensorStreamId::kLidar: return "lidar";
    case SensorStreamId::kImu: return "imu";
    case SensorStreamId::kWheel: return "wheel";
    case SensorStreamId::kGnss: return "gnss";
  }
  return "?";
}

SensorClock::SensorClock(const ClockSettings& settings, SteadyTime start) : settings_(settings), start_(start) {}

double SensorClock::estimate_locked(SteadyTime at) const {
  if (!anchored_) return seconds_between(start_, at);
  return newest_stamp_s_ + seconds_between(newest_arrival_, at);
}

double SensorClock::estimate_s(SteadyTime at) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return estimate_locked(at);
}

ClockVerdict SensorClock::check(SensorStreamId id, double stamp_s, SteadyTime arrival) {
  std::lock_guard<std::mutex> lock(mutex_);
  Stream& s = streams_[static_cast<int>(id)];
  auto accept = [&](ClockVerdict verdict) {
    s.has_last = true;
    s.last_stamp_s = stamp_s;
    s.in_offset_run = false;
    if (!anchored_ || stamp_s > newest_stamp_s_) {
      newest_stamp_s_ = stamp_s;
      newest_arrival_ = arrival;
    }
    anchored_ = true;
    last_accept_arrival_ = arrival;
    ++s.counters.accepted;
    return verdict;
  };
  if (!std::isfinite(stamp_s)) {
    ++s.counters.offset;
    return ClockVerdict::kOffset;
  }
  if (!anchored_) return accept(ClockVerdict::kAccepted);
  // Within the bound, a stamp going back is a reordered message; beyond it,
  // a clock that jumped (which may re-anchor below).
  if (std::abs(stamp_s - estimate_locked(arrival)) <= settings_.max_offset_s) {
    if (s.has_last && stamp_s <= s.last_stamp_s) {
      ++s.counters.stale;
      return ClockVerdict::kStale;
    }
    return accept(ClockVerdict::kAccepted);
  }
  if (!s.in_offset_run) {
    s.in_offset_run = true;
    s.offset_run_start = arrival;
  }
  const bool others_silent = last_accept_arrival_ <= s.offset_run_start;
  if (others_silent && seconds_between(s.offset_run_start, arrival) >= settings_.reanchor_after_s) {
    for (Stream& other : streams_) {
      other.has_last = false;
      other.in_offset_run = false;
    }
    anchored_ = false;
    ++reanchors_;
    ++s.counters.reanchors;
    return accept(ClockVerdict::kReanchored);
  }
  ++s.counters.offset;
  return ClockVerdict::kOffset;
}

std::uint64_t SensorClock::reanchors() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return reanchors_;
}

std::array<StreamClockCounters, kSensorStreamCount> SensorClock::counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::array<StreamClockCounters, kSensorStreamCount> out;
  for (int i = 0; i < kSensorStreamCount; ++i) out[i] = streams_[i].counters;
  return out;
}

double nearest_period_start_unix_s(double in_period_s, double period_s, double reference_unix_s) {
  return std::round((reference_unix_s - in_period_s) / period_s) * period_s;
}

}  // namespace fleetmap::tools::robot
