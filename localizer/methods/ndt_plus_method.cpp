#include "localizer/methods/ndt_plus_method.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "localizer/se3.hpp"

namespace fleetmap {
namespace {

double rotation_angle(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle(); }

}  // namespace

Result<bool> NdtPlusMethod::on_scan(const LidarScan& scan, PoseEstimate& out) {
  const LocalizerSettings& settings = parts_.settings;
  const std::optional<GnssMeasurement>& last_gnss = parts_.sensors.last_gnss;
  MapMatching& map = *parts_.map;
  out.status = LocalizerStatus::kDeadReckoning;
  if (!last_gnss) {
    out.status = LocalizerStatus::kInitializing;
    return true;
  }
  const Eigen::Isometry3d& T_bl = settings.T_base_lidar;
  const Eigen::Isometry3d gnss = gnss_base_pose(*last_gnss, settings.gnss_lever_arm_base_m, parts_.filter);
  auto emit_pose = [&](const Eigen::Isometry3d& T, double std_xy, double std_yaw) {
    out.position_m = T.translation();
    out.orientation = Eigen::Quaterniond(T.linear());
    out.std_x_m = out.std_y_m = std_xy;
    out.std_yaw_rad = std_yaw;
  };
  // Constant-velocity prediction from the last two matches.
  const double dt_prev = motion_dt_s_;
  const double dt = pose_ ? scan.stamp_s - stamp_s_ : 0.0;
  Eigen::Isometry3d T_pred = gnss;
  if (pose_) T_pred = *pose_ * se3_exp(se3_log(motion_) * std::clamp(dt / dt_prev, 0.0, 10.0));
  const auto target = map.current_target(T_pred.translation(), parts_.stage_times);
  if (target->size() < settings.min_target_cells) {
    out.flags |= kFlagNoMap;
    emit_pose(pose_ ? T_pred : gnss, last_gnss->horizontal_std_m, last_gnss->yaw_std_rad);
    return true;
  }
  // Sensor twist from the constant-velocity motion, for de-skewing.
  const Eigen::Isometry3d lidar_step = T_bl.inverse() * motion_ * T_bl;
  const Twist6d xi = se3_log(lidar_step) / dt_prev;
  const std::vector<Eigen::Vector3f> points =
      prepare_scan(scan, settings.scan, settings.sweep_period_s, xi.head<3>(), xi.tail<3>(), 0.0, parts_.stage_times);
  const Eigen::Isometry3d T_target_map(Eigen::Translation3d(-target->origin_m()));

  auto restart_at = [&](const Eigen::Isometry3d& T_map_base, const Matrix6d& covariance) {
    pose_ = T_map_base;
    motion_ = Eigen::Isometry3d::Identity();
    motion_dt_s_ = settings.sweep_period_s;
    stamp_s_ = scan.stamp_s;
    need_relocalization_ = false;
    out.status = LocalizerStatus::kRelocalized;
    emit_pose(T_map_base, std::sqrt(covariance(0, 0)), std::sqrt(covariance(5, 5)));
  };
  auto restart_from_gnss = [&]() {
    if (reference_score_ > 0.0) {
      auto quick = map.matcher().align(*target, points, T_target_map * gnss * T_bl);
      if (quick.ok() && quick->converged && quick->inlier_fraction >= settings.relocalization.min_inlier_fraction &&
          score_per_point(*quick) >= settings.ndt_plus_quick_reset_score_ratio * reference_score_) {
        restart_at(T_target_map.inverse() * quick->T_target_source * T_bl.inverse(), quick->covariance);
        return;
      }
    }
    auto reloc = map.relocalize(*target, points, T_bl, gnss, settings.relocalization, parts_.stage_times);
    if (reloc.ok() && reloc->success) {
      restart_at(reloc->T_map_base, reloc->match.covariance);
    } else {
      need_relocalization_ = true;
      pose_.reset();
      out.flags |= kFlagMatchFailed;
      emit_pose(gnss, last_gnss->horizontal_std_m, last_gnss->yaw_std_rad);
    }
  };
  if (need_relocalization_ || !pose_) {
    restart_from_gnss();
    return true;
  }
  auto match = map.align(*target, points, T_target_map * T_pred * T_bl, parts_.stage_times);
  if (!match.ok()) {
    out.flags |= kFlagMatchFailed;
    emit_pose(T_pred, last_gnss->horizontal_std_m, last_gnss->yaw_std_rad);
    return true;
  }
  const Eigen::Isometry3d T_match = T_target_map.inverse() * match->T_target_source * T_bl.inverse();
  out.ndt_score = score_per_point(*match);
  out.ndt_iterations = match->iterations;
  out.ndt_inlier_fraction = match->inlier_fraction;
  DivergenceEvidence evidence;
  evidence.stamp_s = scan.stamp_s;
  evidence.converged = match->converged;
  evidence.score_per_point = out.ndt_score;
  evidence.inlier_fraction = match->inlier_fraction;
  evidence.prediction_jump_m = (T_match.translation() - T_pred.translation()).norm();
  evidence.prediction_jump_rad = rotation_angle(T_pred.linear().transpose() * T_match.linear());
  evidence.gnss_disagreement_m =
      gnss_disagreement(parts_.sensors, settings.gnss_outage_s, T_match.translation(), scan.stamp_s, nullptr);
  evidence.gnss_std_m = last_gnss->horizontal_std_m;
  const DivergenceVerdict verdict = detector_.observe(evidence);
  // Not when GNSS is further off than any multipath jump: that is a wrong pose.
  const bool gnss_held_off =
      verdict.gnss_reason && scan.stamp_s < gnss_holdoff_until_s_ &&
      verdict.gnss_median_m.value_or(0.0) < settings.ndt_plus_divergence.immediate_gnss_disagreement_m;
  out.divergence_alarm = verdict.alarm && !gnss_held_off;
  if (verdict.alarm && gnss_held_off) detector_.reset();
  if (verdict.alarm && !gnss_held_off) {
    if (verdict.gnss_reason) gnss_holdoff_until_s_ = scan.stamp_s + settings.ndt_plus_gnss_holdoff_s;
    // The paper's NDT+: "resetting the NDT localization method when a
    // sudden change in position or orientation estimation is detected".
    ++resets_;
    detector_.reset();
    restart_from_gnss();
    return true;
  }
  motion_ = pose_->inverse() * T_match;
  motion_dt_s_ = std::max(dt, 1e-3);
  pose_ = T_match;
  stamp_s_ = scan.stamp_s;
  // Exponential mean over about 20 scans: the scene's typical fit.
  reference_score_ = reference_score_ > 0.0 ? 0.95 * reference_score_ + 0.05 * out.ndt_score : out.ndt_score;
  out.status = LocalizerStatus::kTracking;
  emit_pose(T_match, std::sqrt(match->covariance(0, 0)), std::sqrt(match->covariance(5, 5)));
  return true;
}

}  // namespace fleetmap
