// LOAM settings from a lidar's description (range limits, range noise,
// sweep period), shared by every caller that runs LOAM on a recording: the
// `loam` localizer (tools/loam_replay.cpp) and the repair engine
// (tools/cmd_repair.cpp -> repair/tile_rebuild.hpp). One function so that
// both feed LOAM the same way; repair/ does not know the dataset reader,
// hence the plain description struct.
#pragma once

#include <limits>

namespace fleetmap {

// Forward declared (repair/loam_odometry.hpp) so that tools headers can use
// the description without repair's SO(3) helpers clashing with the
// localizer's in one translation unit (see tools/loam_replay.hpp).
struct LoamOdometryConfig;

struct LidarDescription {
  double sweep_period_s = 0.1;
  double min_range_m = 0.0;
  double max_range_m = std::numeric_limits<double>::infinity();
  double range_noise_std_m = 0.0;  // <= 0: unknown (LOAM's default stays)
};

// Narrows LOAM's feature range to the sensor's (never widens the defaults),
// takes its range noise (feature curvature thresholds scale with it) and
// sweep period.
void apply_lidar_description(const LidarDescription& lidar, LoamOdometryConfig& config);

}  // namespace fleetmap
