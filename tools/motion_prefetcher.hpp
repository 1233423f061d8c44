// Feeds a TileClient's prefetch from a localizer's own output: shared by
// `fleetmap localize --server` and the live `fleetmap robot`.
#pragma once

#include <Eigen/Core>

#include "api/tile_client.hpp"
#include "localizer/pose_estimate.hpp"

namespace fleetmap::tools {

// Feeds the client's prefetch from the localizer's own output: the velocity
// is the difference of the last two estimates (every method emits poses, not
// all of them have a filter state). The map window loads tiles within its
// load radius of the robot, so the prefetch corridor is that radius: the
// tiles fetched along the path ahead are the ones the window will ask for
// next, and the localizer's fetch() finds them in memory.
// Re-posted only after the robot moved a few metres, like the window's own
// re-plan, so the server sees one index query per few metres, not per scan.
class MotionPrefetcher {
 public:
  MotionPrefetcher(api::TileClient& client, double horizon_s, double repost_distance_m)
      : client_(client), horizon_s_(horizon_s), repost_distance_m_(repost_distance_m) {}

  void on_estimate(const PoseEstimate& e) {
    if (e.status == LocalizerStatus::kInitializing || !e.position_m.allFinite()) return;
    const Eigen::Vector2d p = e.position_m.head<2>();
    // A reset jumps the pose: the difference across it is no velocity.
    if (e.status == LocalizerStatus::kRelocalized) have_last_ = false;
    if (have_last_ && e.stamp_s > last_stamp_s_) {
      const Eigen::Vector2d v = (p - last_position_) / (e.stamp_s - last_stamp_s_);
      if (!have_posted_ || (p - posted_position_).norm() >= repost_distance_m_) {
        client_.prefetch_along(p, v, horizon_s_);
        posted_position_ = p;
        have_posted_ = true;
      }
    }
    last_position_ = p;
    last_stamp_s_ = e.stamp_s;
    have_last_ = true;
  }

 private:
  api::TileClient& client_;
  const double horizon_s_;
  const double repost_distance_m_;
  Eigen::Vector2d last_position_ = Eigen::Vector2d::Zero(), posted_position_ = Eigen::Vector2d::Zero();
  double last_stamp_s_ = 0.0;
  bool have_last_ = false, have_posted_ = false;
};

}  // namespace fleetmap::tools
