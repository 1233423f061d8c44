#include "tools/robot/input_queue.hpp"

#include <algorithm>
#include <chrono>
#include <utility>

namespace fleetmap::tools::robot {

double aux_stamp(const AuxMessage& m) {
  return std::visit([](const auto& v) { return v.stamp_s; }, m);
}

InputQueue::InputQueue(std::size_t sweep_capacity, std::size_t aux_capacity)
    : sweep_capacity_(std::max<std::size_t>(1, sweep_capacity)),
      aux_capacity_(std::max<std::size_t>(1, aux_capacity)) {}

void InputQueue::push_sweep(TimedSweep sweep) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++counters_.sweeps_in;
    if (sweeps_.size() >= sweep_capacity_) {
      sweeps_.pop_front();
      ++counters_.sweeps_skipped;
    }
    sweeps_.push_back(std::move(sweep));
  }
  cv_.notify_all();
}

void InputQueue::push_aux(const AuxMessage& message) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const double stamp = aux_stamp(message);
    if (stamp <= delivered_until_s_) {
      // The filter integrates the IMU and wheel in order: a late one is lost.
      // A GNSS fix updates the filter's current state whenever it comes, so
      // a late one still goes, with the next sweep.
      if (message.index() != 2) {
        ++counters_.aux_late;
        return;
      }
      ++counters_.gnss_late;
    }
    if (aux_count_ >= aux_capacity_) {
      // The kind with the most waiting gives up its oldest.
      auto fullest =
          std::max_element(aux_.begin(), aux_.end(), [](const auto& a, const auto& b) { return a.size() < b.size(); });
      fullest->pop_front();
      --aux_count_;
      ++counters_.aux_dropped;
    }
    aux_[message.index()].push_back(message);
    ++aux_count_;
    if (message.index() == 0) {
      imu_heard_ = true;
      imu_watermark_s_ = std::max(imu_watermark_s_, stamp);
    }
  }
  cv_.notify_all();
}

void InputQueue::follow_timeline(std::uint64_t reanchors) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (reanchors == timeline_) return;
  timeline_ = reanchors;
  counters_.sweeps_skipped += sweeps_.size();
  sweeps_.clear();
  for (auto& kind : aux_) kind.clear();
  aux_count_ = 0;
  imu_watermark_s_ = -1e300;
  delivered_until_s_ = -1e300;
}

void InputQueue::close() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
  }
  cv_.notify_all();
}

void InputQueue::take_aux_until_locked(double end_s, std::vector<AuxMessage>& aux) {
  while (true) {
    int best = -1;
    double best_t = end_s;
    for (int k = 0; k < 3; ++k) {
      if (aux_[k].empty()) continue;
      const double t = aux_stamp(aux_[k].front());
      if (t < best_t || (t == best_t && best < 0)) {  // strict after the first: ties go to the lower kind
        best_t = t;
        best = k;
      }
    }
    if (best < 0) break;
    aux.push_back(std::move(aux_[best].front()));
    aux_[best].pop_front();
    --aux_count_;
  }
  delivered_until_s_ = std::max(delivered_until_s_, end_s);
}

bool InputQueue::take(double sweep_period_s, double aux_wait_s, TimedSweep& sweep, std::vector<AuxMessage>& aux) {
  aux.clear();
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait(lock, [&] { return closed_ || !sweeps_.empty(); });
  if (sweeps_.empty()) return false;
  counters_.sweeps_skipped += sweeps_.size() - 1;
  sweep = std::move(sweeps_.back());
  sweeps_.clear();
  const double end_s = sweep.scan.stamp_s + sweep_period_s;
  if (imu_heard_ && aux_wait_s > 0.0) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::nanoseconds>(
                                                                 std::chrono::duration<double>(aux_wait_s));
    // Past the end, not at it: a sender that sends in stamp order has then sent
    // every message of the sweep (a GNSS fix stamped at the IMU's last
    // sample before the end comes after that sample).
    cv_.wait_until(lock, deadline, [&] { return closed_ || imu_watermark_s_ > end_s; });
  }
  take_aux_until_locked(end_s, aux);
  return true;
}

void InputQueue::drain_aux(std::vector<AuxMessage>& aux) {
  aux.clear();
  std::lock_guard<std::mutex> lock(mutex_);
  take_aux_until_locked(1e300, aux);
}

std::size_t InputQueue::sweep_depth() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return sweeps_.size();
}

std::size_t InputQueue::aux_depth() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return aux_count_;
}

InputQueueCounters InputQueue::counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counters_;
}

}  // namespace fleetmap::tools::robot
