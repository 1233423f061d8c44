// Trajectory files: what `fleetmap localize` writes and `fleetmap eval` reads.
//
// CSV (default), one row per PoseEstimate, with a header line naming the
// columns and a comment line with the method:
//   # fleetmap trajectory v1 method=ndt++
//   t,x,y,z,qx,qy,qz,qw,std_x,std_y,std_yaw,status,flags,alarm,ndt_score,ndt_iterations,ndt_inliers,processing_ms
// TUM (`t x y z qx qy qz qw`, space separated, map frame), which evo and other
// standard tools read; the dataset's ground truth uses the same format, so
// the reader accepts both (TUM rows get status "tracking").
#pragma once

#include <ostream>
#include <string>
#include <vector>

#include "localizer/pose_estimate.hpp"
#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap {

enum class TrajectoryFormat { kCsv, kTum };

struct Trajectory {
  std::string method;  // from the CSV comment line; empty for TUM
  std::vector<PoseEstimate> poses;
};

// Writers stream rows; call write_trajectory_header once first.
void write_trajectory_header(std::ostream& os, TrajectoryFormat format, const std::string& method);
void write_trajectory_row(std::ostream& os, TrajectoryFormat format, const PoseEstimate& e);

// Reads either format (detected from the first data line). Errors name the
// file and line: non-numeric fields, wrong column count, non-finite values,
// times that go backwards.
Result<Trajectory> read_trajectory(const std::string& path);
Result<Trajectory> parse_trajectory(const std::string& text, const std::string& source);

// Ground truth as poses.
std::vector<PoseStamped> to_pose_stamped(const std::vector<PoseEstimate>& poses);

}  // namespace fleetmap
