// The latest pose as a JSON line, with a sequence number that waiters
// (the Server-Sent-Events stream) follow. One line per sweep:
//   {"seq":N,"stamp_s":..,"position_m":[x,y,z],"orientation_xyzw":[..],
//    "covariance_xy_yaw":[var_x,var_y,var_yaw],"status":"tracking","flags":0,
//    "divergence_alarm":false,"ndt_score":..,"latency_ms":..}
// (map frame; the variances are the method's, NaN when it has none).
//
// Thread safety: every method may be called from many threads.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string>

#include "localizer/pose_estimate.hpp"

namespace fleetmap::tools::robot {

std::string pose_json_line(const PoseEstimate& e, std::uint64_t seq, double latency_s);

class PoseBoard {
 public:
  // Returns the line published.
  std::string publish(const PoseEstimate& e, double latency_s);
  // Empty before the first pose.
  std::string latest() const;
  // Waits up to timeout_s for a line newer than `after_seq`; true with it in
  // `line` and its seq in `after_seq`, false on timeout or close().
  bool wait_newer(std::uint64_t& after_seq, std::string& line, double timeout_s);
  void close();
  std::uint64_t seq() const;

 private:
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::string latest_;
  std::uint64_t seq_ = 0;
  bool closed_ = false;
};

}  // namespace fleetmap::tools::robot
