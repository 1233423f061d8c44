#include "localizer/relocalizer.hpp"

#include <cmath>

#include "localizer/nav_state.hpp"

namespace fleetmap {

Status RelocalizationSettings::validate() const {
  if (!(position_radius_m >= 0.0) || !(position_step_m > 0.0) || !(yaw_range_rad >= 0.0) || !(yaw_step_rad > 0.0) ||
      !std::isfinite(position_radius_m) || !std::isfinite(yaw_range_rad)) {
    return InvalidArgument("relocalization: radius/range must be >= 0 and steps > 0");
  }
  if (position_radius_m / position_step_m > 20.0 || yaw_range_rad / yaw_step_rad > 36.0) {
    return InvalidArgument("relocalization: search grid too large (more than 41 x 41 x 73 candidates)");
  }
  return Status::Ok();
}

Result<RelocalizationResult> relocalize(NdtMatcher& matcher, const NdtTarget& target,
                                        const std::vector<Eigen::Vector3f>& points_sensor,
                                        const Eigen::Isometry3d& T_base_sensor,
                                        const Eigen::Isometry3d& rough_T_map_base,
                                        const RelocalizationSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (!rough_T_map_base.matrix().allFinite()) return InvalidArgument("relocalization: non-finite rough pose");

  const Eigen::Isometry3d T_target_map(Eigen::Translation3d(-target.origin_m()));
  const Eigen::Vector3d rough_p = rough_T_map_base.translation();
  const double rough_yaw = yaw_of(Eigen::Quaterniond(rough_T_map_base.linear()));
  const int np = static_cast<int>(std::floor(settings.position_radius_m / settings.position_step_m + 1e-9));
  const int ny = static_cast<int>(std::floor(settings.yaw_range_rad / settings.yaw_step_rad + 1e-9));

  RelocalizationResult out;
  std::vector<NdtResult> matches;
  for (int ix = -np; ix <= np; ++ix) {
    for (int iy = -np; iy <= np; ++iy) {
      const double dx = ix * settings.position_step_m, dy = iy * settings.position_step_m;
      if (std::hypot(dx, dy) > settings.position_radius_m + 1e-9) continue;
      for (int k = -ny; k <= ny; ++k) {
        // Level candidate at the rough height: GNSS gives no roll or pitch.
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.linear() = quaternion_from_rpy(0.0, 0.0, rough_yaw + k * settings.yaw_step_rad).toRotationMatrix();
        T.translation() = rough_p + Eigen::Vector3d(dx, dy, 0.0);
        const Eigen::Isometry3d guess = T_target_map * T * T_base_sensor;
        auto match = matcher.align(target, points_sensor, guess);
        if (!match.ok()) return match.status();
        ++out.candidates;
        if (match->converged && match->inlier_fraction >= settings.min_inlier_fraction) {
          ++out.converged;
          matches.push_back(*match);
        }
      }
    }
  }
  if (matches.empty()) return out;
  std::size_t best = 0;
  for (std::size_t i = 1; i < matches.size(); ++i) {
    if (matches[i].score > matches[best].score) best = i;
  }
  const Eigen::Isometry3d& T_best = matches[best].T_target_source;
  for (std::size_t i = 0; i < matches.size(); ++i) {
    const Eigen::Isometry3d delta = T_best.inverse() * matches[i].T_target_source;
    const bool distinct = delta.translation().norm() > settings.distinct_m ||
                          Eigen::AngleAxisd(delta.linear()).angle() > settings.distinct_rad;
    if (distinct && matches[i].score > out.runner_up_score) out.runner_up_score = matches[i].score;
  }
  out.success = true;
  out.match = matches[best];
  out.T_map_base = T_target_map.inverse() * T_best * T_base_sensor.inverse();
  return out;
}

}  // namespace fleetmap
