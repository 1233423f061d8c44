// Sensor messages as the localizer consumes them: plain data, no I/O.
// Produced by the dataset reader (tools/dataset) and the simulator; consumed
// by the localizer pipeline and the repair engine.
//
// Frames: `base` is the robot body (x forward, y left, z up) on the ground;
// `lidar` and `imu` are sensor frames related to base by the dataset's
// extrinsics. The map frame is east-north-up (mapserver/map_frame.hpp).
// Times are seconds since the dataset's start (`stamp_s`), double.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fleetmap {

struct LidarPoint {
  float x_m = 0.0f;  // in the lidar frame, at the moment the point was measured
  float y_m = 0.0f;
  float z_m = 0.0f;
  float intensity = 0.0f;
  std::uint16_t ring = 0;    // beam index, 0 = lowest elevation
  float time_offset_s = 0.0f; // since the sweep's stamp_s (>= 0)
};

struct LidarScan {
  double stamp_s = 0.0;  // time of the first point of the sweep
  std::vector<LidarPoint> points;
};

struct ImuSample {
  double stamp_s = 0.0;
  Eigen::Vector3d angular_velocity_radps = Eigen::Vector3d::Zero();  // imu frame
  Eigen::Vector3d linear_acceleration_mps2 = Eigen::Vector3d::Zero(); // specific force, imu frame
};

struct GnssFix {
  double stamp_s = 0.0;
  double lat_deg = 0.0;
  double lon_deg = 0.0;
  double alt_m = 0.0;
  double heading_rad = 0.0;  // from east, counter-clockwise (ENU yaw), as reported
  bool heading_valid = true;
  double position_std_m = 1.0;  // reported horizontal 1-sigma
  double heading_std_rad = 0.05;
};

struct WheelSpeed {
  double stamp_s = 0.0;
  double speed_mps = 0.0;  // forward speed of base, as measured (with scale error)
};

// A ground-truth pose of base in the map frame.
struct PoseStamped {
  double stamp_s = 0.0;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();
};

}  // namespace fleetmap
