#include "tools/robot/pose_board.hpp"

#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>

namespace fleetmap::tools::robot {

namespace {
// JSON has no NaN: a missing variance is null.
nlohmann::json number_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
}  // namespace

std::string pose_json_line(const PoseEstimate& e, std::uint64_t seq, double latency_s) {
  const nlohmann::json j = {
      {"seq", seq},
      {"stamp_s", e.stamp_s},
      {"position_m", {e.position_m.x(), e.position_m.y(), e.position_m.z()}},
      {"orientation_xyzw", {e.orientation.x(), e.orientation.y(), e.orientation.z(), e.orientation.w()}},
      {"covariance_xy_yaw",
       {number_or_null(e.std_x_m * e.std_x_m), number_or_null(e.std_y_m * e.std_y_m),
        number_or_null(e.std_yaw_rad * e.std_yaw_rad)}},
      {"status", status_name(e.status)},
      {"flags", e.flags},
      {"divergence_alarm", e.divergence_alarm},
      {"ndt_score", number_or_null(e.ndt_score)},
      {"latency_ms", number_or_null(1e3 * latency_s)},
  };
  return j.dump();
}

std::string PoseBoard::publish(const PoseEstimate& e, double latency_s) {
  std::string line;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    line = pose_json_line(e, seq_ + 1, latency_s);
    latest_ = line;
    ++seq_;
  }
  cv_.notify_all();
  return line;
}

std::string PoseBoard::latest() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return latest_;
}

std::uint64_t PoseBoard::seq() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return seq_;
}

bool PoseBoard::wait_newer(std::uint64_t& after_seq, std::string& line, double timeout_s) {
  std::unique_lock<std::mutex> lock(mutex_);
  const bool ready =
      cv_.wait_for(lock, std::chrono::duration<double>(timeout_s), [&] { return closed_ || seq_ > after_seq; });
  if (!ready || closed_) return false;
  after_seq = seq_;
  line = latest_;
  return true;
}

void PoseBoard::close() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
  }
  cv_.notify_all();
}

}  // namespace fleetmap::tools::robot
