#include "tools/robot/latency_recorder.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace fleetmap::tools::robot {

void LatencyRecorder::record(double latency_s) {
  std::lock_guard<std::mutex> lock(mutex_);
  window_[next_] = latency_s;
  next_ = (next_ + 1) % kWindow;
  filled_ = std::min(filled_ + 1, kWindow);
  sum_s_ += latency_s;
  max_s_ = std::max(max_s_, latency_s);
  ++count_;
}

double LatencyRecorder::quantile(double q) const {
  std::vector<double> sorted;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    sorted.assign(window_.begin(), window_.begin() + static_cast<std::ptrdiff_t>(filled_));
  }
  if (sorted.empty()) return 0.0;
  // Nearest rank (the smallest value with at least q of the window at or below it).
  const std::size_t rank = static_cast<std::size_t>(std::ceil(std::clamp(q, 0.0, 1.0) * sorted.size()));
  const std::size_t index = rank == 0 ? 0 : rank - 1;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(index), sorted.end());
  return sorted[index];
}

double LatencyRecorder::sum_s() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return sum_s_;
}

std::uint64_t LatencyRecorder::count() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return count_;
}

double LatencyRecorder::max_s() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return max_s_;
}

}  // namespace fleetmap::tools::robot
