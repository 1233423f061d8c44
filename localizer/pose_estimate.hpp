// PoseEstimate: one output of the localizer — what the trajectory file
// stores per row, and what `fleetmap eval` scores.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fleetmap {

// What the localizer is running on at this moment. Anything but kTracking
// is a degraded state the robot's planner should know about.
enum class LocalizerStatus {
  kInitializing,   // no pose yet (waiting for GNSS)
  kTracking,       // the method's full sensor set is working (NDT matched, or GNSS for gnss)
  kDeadReckoning,  // coasting: no usable scan match (no map here, failed match, dropped scans) or no GNSS
  kDiverged,       // the divergence detector's alarm is up
  kRelocalized,    // this output follows a reset from GNSS
};

inline const char* status_name(LocalizerStatus s) {
  switch (s) {
    case LocalizerStatus::kInitializing: return "initializing";
    case LocalizerStatus::kTracking: return "tracking";
    case LocalizerStatus::kDeadReckoning: return "dead_reckoning";
    case LocalizerStatus::kDiverged: return "diverged";
    case LocalizerStatus::kRelocalized: return "relocalized";
  }
  return "?";
}

inline std::optional<LocalizerStatus> parse_status(const std::string& text) {
  for (auto s : {LocalizerStatus::kInitializing, LocalizerStatus::kTracking, LocalizerStatus::kDeadReckoning,
                 LocalizerStatus::kDiverged, LocalizerStatus::kRelocalized}) {
    if (text == status_name(s)) return s;
  }
  return std::nullopt;
}

// Conditions behind a degraded status, as bits.
enum DegradationFlag : std::uint32_t {
  kFlagGnssOutage = 1u << 0,   // no GNSS fix for longer than the outage threshold
  kFlagNoMap = 1u << 1,        // the NDT target has too few cells around the robot
  kFlagScanGap = 1u << 2,      // scans missing before this one
  kFlagMatchFailed = 1u << 3,  // the NDT match of this scan was not used
  kFlagTileLoadFailed = 1u << 4,
  kFlagImuRejected = 1u << 5,  // IMU samples were refused since the previous output (imu_sample_gate.hpp)
};

struct PoseEstimate {
  double stamp_s = 0.0;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();  // base, map frame
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();
  // 1-sigma of x, y (map frame) and yaw, from the method's covariance; NaN
  // when the method has none.
  double std_x_m = 0.0, std_y_m = 0.0, std_yaw_rad = 0.0;
  LocalizerStatus status = LocalizerStatus::kInitializing;
  std::uint32_t flags = 0;
  bool divergence_alarm = false;
  double ndt_score = 0.0;          // per matched point; 0 without a match
  int ndt_iterations = 0;
  double ndt_inlier_fraction = 0.0;
  double processing_s = 0.0;       // wall time spent on the message that produced this output
};

}  // namespace fleetmap
