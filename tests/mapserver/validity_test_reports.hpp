// Scripted mismatch reports for the validity tests: a "bad" pass (the map
// does not match: few inliers, many unexplained points, free-space
// violations) and a "good" one, from a well-localized robot unless changed.
#pragma once

#include <cstdint>
#include <string>

#include "storage/tile_store.hpp"

namespace fleetmap::testing {

inline constexpr std::int64_t kDayMs = 86'400'000;
inline constexpr std::int64_t kT0Ms = 1'700'000'000'000;  // an arbitrary epoch for scripted reports

inline MismatchReport scripted_report(const std::string& uid, const std::string& robot, std::int64_t observed_ms,
                                      bool bad, TileKey key = {1, 1}, std::int64_t tile_version = 1) {
  MismatchReport r;
  static std::int64_t next_id = 1;
  r.id = next_id++;
  r.report_uid = uid;
  r.key = key;
  r.robot_id = robot;
  r.observed_unix_ms = observed_ms;
  r.received_unix_ms = observed_ms;
  r.tile_version = tile_version;
  r.points_in_tile = 1000;
  r.pose_std_m = 0.05;
  if (bad) {
    r.inlier_ratio = 0.2;
    r.unexplained_ratio = 0.5;
    r.free_space_violation_ratio = 0.3;
    r.pose_disagreement_m = 0.1;
  } else {
    r.inlier_ratio = 0.9;
    r.unexplained_ratio = 0.02;
    r.free_space_violation_ratio = 0.0;
    r.pose_disagreement_m = 0.05;
  }
  return r;
}

}  // namespace fleetmap::testing
