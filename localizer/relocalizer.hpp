// Relocalization from a rough pose: for a robot that starts with only a GNSS
// fix, was moved, or lost track. Runs the NDT matcher from a grid of
// candidate poses around the rough one (positions on a square grid within a
// radius, yaws over a range) and keeps the best-scoring converged match.
// Candidates are spaced within the matcher's convergence basin, so one of
// them lies close enough to the truth to converge onto it.
//
// The result says how distinct the winner is: `runner_up_score` is the best
// score among matches that ended elsewhere (more than distinct_m / distinct_rad
// away); a winner barely above it is ambiguous (a long uniform street).
#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "localizer/ndt_matcher.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct RelocalizationSettings {
  double position_radius_m = 2.0;
  double position_step_m = 2.0;
  double yaw_range_rad = 0.5236;  // ±30°
  double yaw_step_rad = 0.2618;   // 15°
  double min_inlier_fraction = 0.4;
  double distinct_m = 0.5;
  double distinct_rad = 0.05;

  Status validate() const;
};

struct RelocalizationResult {
  bool success = false;
  Eigen::Isometry3d T_map_base = Eigen::Isometry3d::Identity();
  NdtResult match;               // the winner (T_target_source of the sensor)
  double runner_up_score = 0.0;  // best distinct alternative; 0 when none
  int candidates = 0;
  int converged = 0;
};

// Points are in the sensor frame (de-skewed, downsampled); T_base_sensor is
// the sensor's extrinsic. kInvalidArgument for bad settings or a non-finite
// rough pose; a failed search is success = false, not an error.
Result<RelocalizationResult> relocalize(NdtMatcher& matcher, const NdtTarget& target,
                                        const std::vector<Eigen::Vector3f>& points_sensor,
                                        const Eigen::Isometry3d& T_base_sensor,
                                        const Eigen::Isometry3d& rough_T_map_base,
                                        const RelocalizationSettings& settings);

}  // namespace fleetmap
