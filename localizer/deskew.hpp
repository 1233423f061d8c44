// De-skewing a lidar sweep: each point was measured at its own time while
// the sensor moved; re-express every point in the sensor frame at one
// reference time, so the sweep is a rigid snapshot the matcher can align.
// At 2 m/s a 0.1 s sweep otherwise smears the scene by up to 20 cm (about
// 7-10 cm on average), more than the localizer's error budget.
//
// Motion model: constant velocity over the sweep, i.e. a constant twist on
// SE(3): T_start_t = Exp(t / duration * Log(T_start_end)). Points use
// LidarPoint::time_offset_s (seconds since the sweep's stamp_s).
#pragma once

#include <functional>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "localizer/se3.hpp"
#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct SweepMotion {
  // Pose of the sensor at stamp_s + duration_s in the sensor frame at stamp_s.
  Eigen::Isometry3d T_start_end = Eigen::Isometry3d::Identity();
  double duration_s = 0.1;

  // From two poses of the sensor in any common frame (e.g. the filter's map
  // pose at the sweep's start and end).
  static SweepMotion from_poses(const Eigen::Isometry3d& T_world_start, const Eigen::Isometry3d& T_world_end,
                                double duration_s);
  // From the sensor's linear (m/s) and angular (rad/s) velocity, both in the
  // sensor frame, held constant over the sweep.
  static SweepMotion from_velocity(const Eigen::Vector3d& linear_mps, const Eigen::Vector3d& angular_radps,
                                   double duration_s);
};

// Pose of the sensor at time offset t (s since the sweep's stamp) in the
// sensor frame at the sweep's start: the general form for other motion models.
using SweepTrajectory = std::function<Eigen::Isometry3d(double time_offset_s)>;

// Points of `scan` re-expressed in the sensor frame at stamp_s +
// reference_offset_s (use motion.duration_s for the sweep's end, where a
// filter's latest pose is). Fields other than the coordinates are kept.
// kInvalidArgument for a non-positive duration or non-finite motion.
// Non-finite points stay non-finite (the matcher skips them).
Result<LidarScan> deskew_scan(const LidarScan& scan, const SweepMotion& motion, double reference_offset_s);
Result<LidarScan> deskew_scan(const LidarScan& scan, const SweepTrajectory& T_start_at, double reference_offset_s);

}  // namespace fleetmap
