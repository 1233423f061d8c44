// End-to-end latencies (last packet of a sweep -> its pose out) for
// /metrics: quantiles over the last kWindow sweeps, sum and count over the
// whole run, the Prometheus summary's fields.
//
// Thread safety: every method may be called from many threads.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <mutex>

namespace fleetmap::tools::robot {

class LatencyRecorder {
 public:
  static constexpr std::size_t kWindow = 4096;

  void record(double latency_s);
  // Over the window; 0 before any record. q in [0, 1].
  double quantile(double q) const;
  double sum_s() const;
  std::uint64_t count() const;
  double max_s() const;

 private:
  mutable std::mutex mutex_;
  std::array<double, kWindow> window_{};
  std::size_t next_ = 0, filled_ = 0;
  double sum_s_ = 0.0, max_s_ = 0.0;
  std::uint64_t count_ = 0;
};

}  // namespace fleetmap::tools::robot
