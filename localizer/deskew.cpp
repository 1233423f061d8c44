#include "localizer/deskew.hpp"

#include <cmath>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace fleetmap {
namespace {

// Applies T_ref_start * T_start_t to each point; `pose_at` gives T_start_t.
template <typename PoseAt>
LidarScan transform_points(const LidarScan& scan, const PoseAt& pose_at, const Eigen::Isometry3d& T_ref_start) {
  LidarScan out = scan;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, scan.points.size(), 1024),
                    [&](const tbb::blocked_range<std::size_t>& range) {
                      for (std::size_t i = range.begin(); i != range.end(); ++i) {
                        LidarPoint& p = out.points[i];
                        const Eigen::Isometry3d T_ref_t = T_ref_start * pose_at(static_cast<double>(p.time_offset_s));
                        const Eigen::Vector3d q = T_ref_t * Eigen::Vector3d(p.x_m, p.y_m, p.z_m);
                        p.x_m = static_cast<float>(q.x());
                        p.y_m = static_cast<float>(q.y());
                        p.z_m = static_cast<float>(q.z());
                      }
                    });
  return out;
}

}  // namespace

SweepMotion SweepMotion::from_poses(const Eigen::Isometry3d& T_world_start, const Eigen::Isometry3d& T_world_end,
                                    double duration_s) {
  SweepMotion motion;
  motion.T_start_end = T_world_start.inverse() * T_world_end;
  motion.duration_s = duration_s;
  return motion;
}

SweepMotion SweepMotion::from_velocity(const Eigen::Vector3d& linear_mps, const Eigen::Vector3d& angular_radps,
                                       double duration_s) {
  Twist6d xi;
  xi.head<3>() = linear_mps * duration_s;
  xi.tail<3>() = angular_radps * duration_s;
  SweepMotion motion;
  motion.T_start_end = se3_exp(xi);
  motion.duration_s = duration_s;
  return motion;
}

Result<LidarScan> deskew_scan(const LidarScan& scan, const SweepMotion& motion, double reference_offset_s) {
  if (!(motion.duration_s > 0.0) || !std::isfinite(motion.duration_s)) {
    return InvalidArgument("deskew: sweep duration must be positive and finite");
  }
  if (!motion.T_start_end.matrix().allFinite() || !std::isfinite(reference_offset_s)) {
    return InvalidArgument("deskew: motion or reference time is not finite");
  }
  // Constant twist per second of the sweep; Exp of a scaled twist is the
  // constant-velocity pose at any time, including slightly outside the sweep.
  const Twist6d xi_per_s = se3_log(motion.T_start_end) / motion.duration_s;
  const auto pose_at = [&xi_per_s](double t) { return se3_exp(xi_per_s * t); };
  return transform_points(scan, pose_at, pose_at(reference_offset_s).inverse());
}

Result<LidarScan> deskew_scan(const LidarScan& scan, const SweepTrajectory& T_start_at, double reference_offset_s) {
  if (!T_start_at) return InvalidArgument("deskew: no trajectory given");
  if (!std::isfinite(reference_offset_s)) return InvalidArgument("deskew: reference time is not finite");
  const Eigen::Isometry3d T_start_ref = T_start_at(reference_offset_s);
  if (!T_start_ref.matrix().allFinite()) return InvalidArgument("deskew: trajectory is not finite at the reference");
  return transform_points(scan, T_start_at, T_start_ref.inverse());
}

}  // namespace fleetmap
