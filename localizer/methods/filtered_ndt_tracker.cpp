#include "localizer/methods/filtered_ndt_tracker.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "localizer/ukf_measurements.hpp"

namespace fleetmap {
namespace {

double rotation_angle(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle(); }

}  // namespace

FilteredNdtTracker::FilteredNdtTracker(const MethodParts& parts, double degenerate_std_m, GnssMultipathGuard* guard)
    : parts_(parts),
      degenerate_std_m_(degenerate_std_m),
      recovery_(parts.settings, guard),
      detector_(parts.settings.divergence) {}

Eigen::Matrix<double, 6, 6> FilteredNdtTracker::measurement_covariance(const NdtResult& match,
                                                                       const NdtDegeneracy& weak) const {
  const LocalizerSettings& settings = parts_.settings;
  Eigen::Matrix<double, 6, 6> cov = settings.ndt_covariance_scale * match.covariance;
  cov = 0.5 * (cov + cov.transpose()).eval();
  cov = inflate_degenerate_translation(cov, weak, degenerate_std_m_);
  for (int k = 0; k < 3; ++k) {
    cov(k, k) = std::max(cov(k, k), settings.ndt_min_std_m * settings.ndt_min_std_m);
    cov(3 + k, 3 + k) = std::max(cov(3 + k, 3 + k), settings.ndt_min_std_rad * settings.ndt_min_std_rad);
  }
  return cov;
}

void FilteredNdtTracker::search_around_filter(const NdtTarget& target, const std::vector<Eigen::Vector3f>& points,
                                              const Eigen::Isometry3d& T_pred, PoseEstimate& out) {
  // At start-up the filter holds the GNSS pose; when lost it holds the
  // IMU-propagated one. Either way the search is centred on the filter and
  // sized by its covariance, so it needs no GNSS (a robot lost in an outage
  // finds the map again on its own).
  if (lost_attempt_countdown_ > 0) {
    --lost_attempt_countdown_;
    out.flags |= kFlagMatchFailed;
    if (detector_.alarm()) out.status = LocalizerStatus::kDiverged;
    return;
  }
  const Eigen::Isometry3d& T_bl = parts_.settings.T_base_lidar;
  auto reloc =
      parts_.map->relocalize(target, points, T_bl, T_pred, recovery_.search_around(parts_.filter), parts_.stage_times);
  if (!reloc.ok() || !reloc->success) {
    lost_attempt_countdown_ = parts_.settings.lost_retry_scans;
    out.flags |= kFlagMatchFailed;
    if (detector_.alarm()) out.status = LocalizerStatus::kDiverged;
    return;
  }
  if (recovery_.reset_filter_to(parts_.filter, *reloc, /*keep_filter_along_weak_directions=*/true)) {
    need_relocalization_ = false;
    unusable_scans_ = 0;
    detector_.reset();
    out.status = LocalizerStatus::kRelocalized;
    out.ndt_score = score_per_point(reloc->match);
    out.ndt_iterations = reloc->match.iterations;
    out.ndt_inlier_fraction = reloc->match.inlier_fraction;
  }
}

bool FilteredNdtTracker::settle_mismatch() {
  if (parts_.mismatch == nullptr || !parts_.mismatch->pending()) return false;
  const MismatchSettlement s = parts_.mismatch->settle();
  parts_.stage_times.mismatch_s += s.judged_s;
  parts_.stage_times.mismatch_wait_s += s.waited_s;
  return s.trusted_tiles_changed;
}

void FilteredNdtTracker::track(const LidarScan& scan, double reference_offset_s, PoseEstimate& out) {
  // Matching this scan while the monitor still judges the previous one
  // (MismatchHooks, overlapped) speculates that its verdicts leave the
  // trusted tiles alone, as they almost always do; when they did not, the
  // scan is tracked again with them applied, as an in-order run tracks it.
  const PoseEstimate entry = out;
  if (!track_once(scan, reference_offset_s, out)) {
    parts_.stage_times.retracked = true;
    out = entry;
    const bool tracked = track_once(scan, reference_offset_s, out);
    (void)tracked;  // nothing left to settle: always tracked
  }
}

bool FilteredNdtTracker::track_once(const LidarScan& scan, double reference_offset_s, PoseEstimate& out) {
  const LocalizerSettings& settings = parts_.settings;
  const SensorHistory& sensors = parts_.sensors;
  ErrorStateUkf& ukf = parts_.filter;
  MapMatching& map = *parts_.map;
  const NavState x = ukf.state();
  const Eigen::Isometry3d T_pred = x.T_map_base();
  const Eigen::Isometry3d& T_bl = settings.T_base_lidar;
  out.status = LocalizerStatus::kDeadReckoning;

  // A re-plan changes what the judgement reads (tile states, the monitor's
  // tiles): settle it first. Else it goes on beside this scan's match.
  if (map.window().replan_due(x.position_m)) (void)settle_mismatch();
  const bool speculating = parts_.mismatch != nullptr && parts_.mismatch->pending();
  if (speculating) parts_.stage_times.overlapped = true;
  const bool replanned = map.post_position(x.position_m, parts_.stage_times);
  // Sensor twist for de-skewing, from the filter's velocity and the gyro.
  // De-skewing needs no map, so it runs beside the tile loads of a re-plan.
  const Eigen::Matrix3d R_lb = T_bl.linear().transpose();
  const Eigen::Vector3d w_base = sensors.last_imu.angular_velocity_radps - x.gyro_bias_radps;
  const Eigen::Vector3d v_base = x.q_map_base.conjugate() * x.velocity_mps + w_base.cross(T_bl.translation());
  const std::vector<Eigen::Vector3f> all_points =
      prepare_scan(scan, settings.scan, settings.sweep_period_s, R_lb * v_base, R_lb * w_base, reference_offset_s,
                   parts_.stage_times);
  const auto target = map.take_target(replanned, parts_.stage_times);
  if (map.window().status().failed_tiles > 0) out.flags |= kFlagTileLoadFailed;
  if (target->size() < settings.min_target_cells) {
    if (settle_mismatch()) return false;
    out.flags |= kFlagNoMap;
    return true;
  }
  // The monitor judges every point (an excluded tile is judged until it
  // looks consistent again); the match uses those over tiles it trusts.
  const bool exclusion_on = parts_.mismatch != nullptr && parts_.mismatch->excludes_broken_tiles();
  const std::vector<Eigen::Vector3f>& points = map.points_over_trusted_tiles(all_points, T_pred * T_bl, exclusion_on);
  const Eigen::Isometry3d T_target_map(Eigen::Translation3d(-target->origin_m()));

  if (need_relocalization_) {
    if (settle_mismatch()) return false;
    search_around_filter(*target, points, T_pred, out);
    return true;
  }

  const ErrorCovariance& P_pred = ukf.covariance();
  const bool fine_only = std::sqrt(P_pred.block<3, 3>(ErrorIndex::kPosition, ErrorIndex::kPosition).trace()) <
                             settings.ndt_fine_only_max_std_m &&
                         std::sqrt(P_pred.block<3, 3>(ErrorIndex::kOrientation, ErrorIndex::kOrientation).trace()) <
                             settings.ndt_fine_only_max_std_rad;
  auto match = map.align(*target, points, T_target_map * T_pred * T_bl, parts_.stage_times, fine_only);
  // Everything below reads the trusted tiles or changes the filter.
  if (settle_mismatch()) return false;
  if (!match.ok()) {
    out.flags |= kFlagMatchFailed;
    return true;
  }
  const Eigen::Isometry3d T_map_lidar = T_target_map.inverse() * match->T_target_source;
  const Eigen::Isometry3d T_match = T_map_lidar * T_bl.inverse();
  const NdtDegeneracy weak = ndt_translation_degeneracy(match->hessian, settings.ndt_degenerate_eigen_ratio);
  const Eigen::Matrix<double, 6, 6> cov = measurement_covariance(*match, weak);
  out.ndt_score = score_per_point(*match);
  out.ndt_iterations = match->iterations;
  out.ndt_inlier_fraction = match->inlier_fraction;

  DivergenceEvidence evidence;
  evidence.stamp_s = scan.stamp_s;
  // Along a plain street the cost is flat along it, and Newton crawls there
  // until max_iterations long after the directions the street constrains
  // have settled. Such a match says what it knows (its covariance is
  // inflated along the weak direction, and the prediction test below still
  // judges it); leaving such matches unused raised false alarms.
  evidence.converged =
      match->converged || (match->termination == NdtTermination::kMaxIterations && weak.degenerate_dims > 0);
  evidence.score_per_point = out.ndt_score;
  // Inliers among the points that land where the map has a tile: a tile the
  // store does not have (or failed to load) leaves its points without cells,
  // which says nothing about whether the match is right.
  const double coverage = map.coverage(points, T_map_lidar);
  evidence.inlier_fraction = coverage > 0.0 ? std::min(1.0, match->inlier_fraction / coverage) : 0.0;
  const Eigen::Vector3d dp = T_match.translation() - T_pred.translation();
  const Eigen::Matrix3d S = ukf.covariance().topLeftCorner<3, 3>() + cov.topLeftCorner<3, 3>();
  evidence.prediction_mahalanobis = std::sqrt(std::max(0.0, dp.dot(S.ldlt().solve(dp))));
  evidence.prediction_jump_m = dp.norm();
  evidence.prediction_jump_rad = rotation_angle(T_pred.linear().transpose() * T_match.linear());
  evidence.gnss_disagreement_m =
      gnss_disagreement(sensors, settings.gnss_outage_s, T_match.translation(), scan.stamp_s, &ukf.state().gnss_bias_m);
  if (sensors.last_gnss) evidence.gnss_std_m = sensors.last_gnss->horizontal_std_m;
  const DivergenceVerdict verdict = detector_.observe(evidence);
  // GNSS disagreement alone never stops a good-looking match from being used:
  // GNSS is the one that jumps in a street canyon.
  const bool usable = evidence.converged && (verdict.reason.empty() || verdict.gnss_reason);
  out.divergence_alarm = verdict.alarm;

  // Recovery while the alarm is up: at the rising edge, then every
  // recovery_retry_scans until it clears (hysteresis: the detector is reset
  // only by a recovery that happened, so an alarm is one episode, not a
  // storm of re-raises).
  if (verdict.raised) alarm_scans_ = 0;
  const bool attempt = verdict.alarm && (alarm_scans_++ % std::max(1, settings.recovery_retry_scans) == 0);
  if (attempt) {
    const bool gnss_fresh = sensors.last_gnss && scan.stamp_s - sensors.last_gnss->stamp_s <= settings.gnss_outage_s;
    const double current = usable ? match->score : 0.0;
    bool recovered = false, lost = false;
    if (verdict.gnss_reason && gnss_fresh) {
      // GNSS has disagreed for most of its window while the match looks
      // fine: the matcher slid, typically along a uniform street where a
      // shifted pose scores as well as the true one. Search around GNSS; a
      // winner that explains the scan about as well is the better bet, since
      // GNSS (median of a window) is unbiased to within its bias, the slide is not.
      // The search starts from the fix corrected by the bias the filter learnt,
      // and its winner is taken whole: along the street is what it corrects.
      GnssMeasurement corrected = *sensors.last_gnss;
      corrected.antenna_map_m.head<2>() -= ukf.state().gnss_bias_m;
      auto reloc = map.relocalize(*target, points, T_bl, gnss_base_pose(corrected, settings.gnss_lever_arm_base_m, ukf),
                                  settings.relocalization, parts_.stage_times);
      if (reloc.ok() && reloc->success && reloc->match.score >= settings.gnss_reset_score_ratio * current) {
        recovered = recovery_.reset_filter_to(ukf, *reloc, /*keep_filter_along_weak_directions=*/false);
      }
    } else if (!verdict.gnss_reason) {
      // The match itself is suspect (jump, low inliers, no convergence):
      // search around the IMU prediction, GNSS-free, and take a distinct
      // winner only if it explains the scan better than the current match.
      // A match that only ran out of iterations near the prediction is still
      // the pose to beat (in a damaged part of the map most matches stop
      // short, and taking any winner over them took worse poses).
      const bool near_prediction = evidence.prediction_jump_m <= settings.divergence.min_prediction_disagreement_m;
      const double to_beat = near_prediction ? match->score : current;
      auto reloc = map.relocalize(*target, points, T_bl, T_pred, recovery_.search_around(ukf), parts_.stage_times);
      if (reloc.ok() && reloc->success && reloc->match.score > settings.recovery_score_margin * to_beat) {
        recovered = recovery_.reset_filter_to(ukf, *reloc, /*keep_filter_along_weak_directions=*/true);
      } else if (!usable && !(reloc.ok() && reloc->success) && gnss_fresh) {
        // Nothing near the prediction explains the scan: go on with the
        // filter (IMU and GNSS, whose bias it keeps) and search around it
        // again in a few scans (without GNSS, the count of unusable scans
        // below gets there). Restarting at the last fix instead could put
        // the pose on a multipath fix where the map had points removed.
        need_relocalization_ = true;
        lost_attempt_countdown_ = settings.lost_retry_scans;
        lost = true;
      }
    }
    if (lost) {
      unusable_scans_ = 0;
      detector_.reset();
      out.flags |= kFlagMatchFailed;
      return true;
    }
    if (recovered) {
      ++resets_;
      unusable_scans_ = 0;
      detector_.reset();
      out.status = LocalizerStatus::kRelocalized;
      return true;
    }
  }
  if (!usable) {
    out.flags |= kFlagMatchFailed;
    out.status = verdict.alarm ? LocalizerStatus::kDiverged : LocalizerStatus::kDeadReckoning;
    // Coasting on the IMU for too long: the prediction may have left the
    // matcher's basin; search around it (no GNSS needed) until it is found.
    if (++unusable_scans_ >= settings.lost_after_scans) {
      need_relocalization_ = true;
      lost_attempt_countdown_ = 0;
    }
    return true;
  }
  unusable_scans_ = 0;
  const auto update_start = std::chrono::steady_clock::now();
  const auto r = update_sensor_pose(ukf, T_map_lidar, T_bl, cov, settings.ndt_gate_nis);
  parts_.stage_times.filter_update_s += seconds_since(update_start);
  if (!r.accepted) {
    out.flags |= kFlagMatchFailed;
    if (++unusable_scans_ >= settings.lost_after_scans) need_relocalization_ = true;
    return true;
  }
  if (parts_.mismatch && !verdict.alarm) {
    const auto mismatch_start = std::chrono::steady_clock::now();
    const ErrorCovariance& P = ukf.covariance();
    parts_.mismatch->observe(ukf.state().stamp_s, ukf.state().T_map_base() * T_bl,
                             std::sqrt(std::max(0.0, P(0, 0) + P(1, 1))), all_points, evidence.prediction_jump_m);
    if (!parts_.mismatch->pending()) {  // judged in order
      parts_.stage_times.mismatch_s += seconds_since(mismatch_start);
      parts_.stage_times.mismatch_wait_s += seconds_since(mismatch_start);
    }
  }
  out.status = verdict.alarm ? LocalizerStatus::kDiverged : LocalizerStatus::kTracking;
  return true;
}

}  // namespace fleetmap
