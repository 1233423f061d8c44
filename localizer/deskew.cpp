#include "localizer/deskew.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <cmath>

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

// Exp(t * xi) applied to a point, in closed form (Barfoot, "State
// Estimation for Robotics", eq. 7.14 and 7.86 with a unit axis): the same
// pose se3_exp gives, without building two 3x3 matrices and composing
// transforms for every point of a sweep.
class ConstantTwistPose {
 public:
  explicit ConstantTwistPose(const Twist6d& xi_per_s) : v_(xi_per_s.head<3>()), rate_(xi_per_s.tail<3>().norm()) {
    axis_ = rate_ > 0.0 ? Eigen::Vector3d(xi_per_s.tail<3>() / rate_) : Eigen::Vector3d::UnitZ();
  }
  // Exp(t * xi) * p.
  Eigen::Vector3d apply(double t, const Eigen::Vector3d& p) const {
    const double alpha = rate_ * t;
    const Eigen::Vector3d rho = v_ * t;
    if (std::abs(alpha) < 1e-6) {
      // Second order in alpha (se3_exp's own small-angle branch).
      const Eigen::Vector3d phi = axis_ * alpha;
      return p + phi.cross(p) + 0.5 * phi.cross(phi.cross(p)) + rho + 0.5 * phi.cross(rho) +
             phi.cross(phi.cross(rho)) / 6.0;
    }
    const double s = std::sin(alpha), c = std::cos(alpha);
    // Rodrigues: R p = p cos a + (k x p) sin a + k (k . p)(1 - cos a).
    const Eigen::Vector3d Rp = p * c + axis_.cross(p) * s + axis_ * (axis_.dot(p) * (1.0 - c));
    // V rho = rho + (1 - cos a)/a (k x rho) + (a - sin a)/a (k (k . rho) - rho).
    const Eigen::Vector3d Vrho =
        rho + axis_.cross(rho) * ((1.0 - c) / alpha) + (axis_ * axis_.dot(rho) - rho) * ((alpha - s) / alpha);
    return Rp + Vrho;
  }

 private:
  Eigen::Vector3d v_;
  double rate_;
  Eigen::Vector3d axis_;
};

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
  const Eigen::Isometry3d T_ref_start = se3_exp(xi_per_s * reference_offset_s).inverse();
  const ConstantTwistPose pose(xi_per_s);
  LidarScan out = scan;
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, scan.points.size(), 1024), [&](const tbb::blocked_range<std::size_t>& range) {
        for (std::size_t i = range.begin(); i != range.end(); ++i) {
          LidarPoint& p = out.points[i];
          const Eigen::Vector3d q =
              T_ref_start * pose.apply(static_cast<double>(p.time_offset_s), Eigen::Vector3d(p.x_m, p.y_m, p.z_m));
          p.x_m = static_cast<float>(q.x());
          p.y_m = static_cast<float>(q.y());
          p.z_m = static_cast<float>(q.z());
        }
      });
  return out;
}

Result<LidarScan> deskew_scan(const LidarScan& scan, const SweepTrajectory& T_start_at, double reference_offset_s) {
  if (!T_start_at) return InvalidArgument("deskew: no trajectory given");
  if (!std::isfinite(reference_offset_s)) return InvalidArgument("deskew: reference time is not finite");
  const Eigen::Isometry3d T_start_ref = T_start_at(reference_offset_s);
  if (!T_start_ref.matrix().allFinite()) return InvalidArgument("deskew: trajectory is not finite at the reference");
  return transform_points(scan, T_start_at, T_start_ref.inverse());
}

}  // namespace fleetmap
