#include "repair/loam_localizer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>

namespace fleetmap {
namespace {

double yaw_of_rotation(const Eigen::Matrix3d& R) { return std::atan2(R(1, 0), R(0, 0)); }

Eigen::Matrix3d rotation_z(double yaw_rad) { return Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix(); }

double wrap_pi(double a) { return std::atan2(std::sin(a), std::cos(a)); }

// The motion `step` (over step_dt_s) continued at constant velocity for dt_s.
Eigen::Isometry3d extrapolate(const Eigen::Isometry3d& step, double step_dt_s, double dt_s) {
  const double s = step_dt_s > 0.0 ? dt_s / step_dt_s : 0.0;
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  const Eigen::AngleAxisd aa(step.linear());
  out.linear() = Eigen::AngleAxisd(s * aa.angle(), aa.axis()).toRotationMatrix();
  out.translation() = s * step.translation();
  return out;
}

// Interpolation of two poses (linear position, slerp rotation), u in [0, 1].
Eigen::Isometry3d interpolate(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double u) {
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = Eigen::Quaterniond(a.linear()).slerp(u, Eigen::Quaterniond(b.linear())).toRotationMatrix();
  out.translation() = (1.0 - u) * a.translation() + u * b.translation();
  return out;
}

struct PlanarFit {
  double yaw_rad = 0.0;
  Eigen::Vector3d translation_m = Eigen::Vector3d::Zero();
};

// Least-squares rotation about z and translation taking `from` onto `to`
// (Umeyama 1991 in the plane, no scale; z by the mean difference), over the
// pairs with keep[i].
template <typename Pairs>
PlanarFit fit_planar(const Pairs& pairs, const std::vector<char>& keep) {
  Eigen::Vector3d ca = Eigen::Vector3d::Zero(), cb = Eigen::Vector3d::Zero();
  double n = 0.0;
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    if (!keep[i]) continue;
    ca += pairs[i].antenna_odom_m;
    cb += pairs[i].antenna_map_m;
    n += 1.0;
  }
  ca /= n;
  cb /= n;
  double sxx = 0.0, sxy = 0.0, syx = 0.0, syy = 0.0;
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    if (!keep[i]) continue;
    const Eigen::Vector2d a = (pairs[i].antenna_odom_m - ca).template head<2>();
    const Eigen::Vector2d b = (pairs[i].antenna_map_m - cb).template head<2>();
    sxx += a.x() * b.x();
    sxy += a.x() * b.y();
    syx += a.y() * b.x();
    syy += a.y() * b.y();
  }
  PlanarFit fit;
  fit.yaw_rad = std::atan2(sxy - syx, sxx + syy);
  const Eigen::Matrix3d R = rotation_z(fit.yaw_rad);
  fit.translation_m = cb - R * ca;
  return fit;
}

}  // namespace

Status LoamLocalizerSettings::validate() const {
  FLEETMAP_RETURN_IF_ERROR(odometry.validate());
  FLEETMAP_RETURN_IF_ERROR(imu_gate.validate());
  if (!T_base_lidar.matrix().allFinite() || !T_base_imu.matrix().allFinite() || !gnss_lever_arm_base_m.allFinite()) {
    return InvalidArgument("loam localizer: non-finite extrinsics");
  }
  if (!(heading_alignment_distance_m >= 0.0) || min_alignment_fixes < 3 || !(alignment_outlier_m > 0.0)) {
    return InvalidArgument(
        "loam localizer: need heading_alignment_distance_m >= 0, min_alignment_fixes >= 3, alignment_outlier_m > 0");
  }
  if (!(tilt_window_s > 0.0) || !(gravity_mps2 > 0.0) || !(gravity_tolerance_mps2 > 0.0)) {
    return InvalidArgument("loam localizer: tilt window, gravity and its tolerance must be positive");
  }
  if (max_failed_sweeps < 1 || !(imu_buffer_s > odometry.sweep_duration_s) || !(drift_std_fraction >= 0.0) ||
      !(drift_yaw_std_rad_per_m >= 0.0) || threads < 0) {
    return InvalidArgument(
        "loam localizer: need max_failed_sweeps >= 1, imu_buffer_s > sweep duration, drift stds >= 0, threads >= 0");
  }
  return Status::Ok();
}

Result<std::unique_ptr<LoamLocalizer>> LoamLocalizer::create(RingModel ring_model,
                                                             const LoamLocalizerSettings& settings,
                                                             const MapFrame& frame) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  LoamOdometryConfig config = settings.odometry;
  config.T_lidar_imu = settings.T_base_lidar.inverse() * settings.T_base_imu;
  config.motion_prior.enabled = settings.imu_motion_prior;
  FLEETMAP_ASSIGN_OR_RETURN(LoamOdometry odometry, LoamOdometry::create(std::move(ring_model), config));
  return std::unique_ptr<LoamLocalizer>(new LoamLocalizer(std::move(odometry), settings, frame));
}

LoamLocalizer::LoamLocalizer(LoamOdometry odometry, const LoamLocalizerSettings& settings, const MapFrame& frame)
    : settings_(settings),
      frame_(frame),
      odometry_(std::move(odometry)),
      arena_(settings.threads > 0 ? std::make_unique<tbb::task_arena>(settings.threads)
                                  : std::make_unique<tbb::task_arena>()),
      T_lidar_base_(settings.T_base_lidar.inverse()),
      imu_gate_(settings.imu_gate) {
  last_step_dt_s_ = settings.odometry.sweep_duration_s;
  // A sweep's samples at 100-1000 Hz, and the buffer's span.
  imu_scratch_.reserve(256);
}

LoamLocalizer::~LoamLocalizer() = default;

std::vector<PoseEstimate> LoamLocalizer::take_estimates() {
  std::vector<PoseEstimate> out;
  out.swap(estimates_);
  return out;
}

Status LoamLocalizer::on_imu(const ImuSample& sample) {
  if (!std::isfinite(sample.stamp_s) || !sample.angular_velocity_radps.allFinite() ||
      !sample.linear_acceleration_mps2.allFinite()) {
    return InvalidArgument("loam localizer: imu sample at t=" + std::to_string(sample.stamp_s) + " has a non-finite value");
  }
  if (!imu_.empty() && !(sample.stamp_s > imu_.back().stamp_s)) {
    return InvalidArgument("loam localizer: imu sample at t=" + std::to_string(sample.stamp_s) +
                           " does not follow the previous one");
  }
  if (imu_gate_.check(sample) != ImuGateVerdict::kAccepted) return Status::Ok();  // counted
  imu_.push_back(sample);
  // Before the first sweep only the tilt window matters; afterwards the
  // sweeps trim the buffer behind themselves.
  const double keep_s = std::max(settings_.tilt_window_s, settings_.imu_buffer_s);
  const double horizon = started_ ? std::min(last_scan_stamp_s_, sample.stamp_s) - settings_.imu_buffer_s
                                  : sample.stamp_s - keep_s;
  while (imu_.size() > 1 && imu_.front().stamp_s < horizon) imu_.pop_front();
  return Status::Ok();
}

Status LoamLocalizer::on_gnss(const GnssFix& fix) {
  // Checked even after the start, so malformed input is refused consistently.
  FLEETMAP_ASSIGN_OR_RETURN(GnssMeasurement m, to_map_frame(fix, frame_, settings_.gnss));
  if (gnss_done_) return Status::Ok();  // GNSS only places the start
  pending_fixes_.push_back(m);
  anchor_pending_fixes();
  return Status::Ok();
}

Eigen::Matrix3d LoamLocalizer::initial_tilt() const {
  if (imu_.empty()) return Eigen::Matrix3d::Identity();
  const double since = imu_.back().stamp_s - settings_.tilt_window_s;
  const Eigen::Matrix3d R_base_imu = settings_.T_base_imu.linear();
  Eigen::Vector3d f = Eigen::Vector3d::Zero();
  int n = 0;
  for (const ImuSample& s : imu_) {
    if (s.stamp_s < since) continue;
    f += R_base_imu * s.linear_acceleration_mps2;
    ++n;
  }
  if (n == 0) return Eigen::Matrix3d::Identity();
  f /= n;
  // At rest the accelerometer measures -g, i.e. +g along the base's up.
  if (std::abs(f.norm() - settings_.gravity_mps2) > settings_.gravity_tolerance_mps2) {
    return Eigen::Matrix3d::Identity();
  }
  const double roll = std::atan2(f.y(), f.z());
  const double pitch = std::atan2(-f.x(), std::hypot(f.y(), f.z()));
  return (Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

void LoamLocalizer::collect_imu(double t0_s, double t1_s) {
  imu_scratch_.clear();
  if (!settings_.odometry.use_imu) return;
  for (const ImuSample& s : imu_) {
    if (s.stamp_s < t0_s) continue;
    if (s.stamp_s > t1_s) break;
    imu_scratch_.push_back(s);
  }
}

std::optional<Eigen::Isometry3d> LoamLocalizer::odom_base_at(double stamp_s) const {
  if (recent_.empty() || stamp_s > recent_.back().stamp_s) return std::nullopt;
  // A fix just before the first sweep (the robot stands or barely moved).
  const double max_gap_s = 2.5 * settings_.odometry.sweep_duration_s;
  if (stamp_s <= recent_.front().stamp_s) {
    if (recent_.front().stamp_s - stamp_s > max_gap_s) return std::nullopt;
    return recent_.front().T_odom_base;
  }
  for (std::size_t k = 1; k < recent_.size(); ++k) {
    const SweepPose& b = recent_[k];
    if (b.stamp_s < stamp_s) continue;
    const SweepPose& a = recent_[k - 1];
    if (b.stamp_s - a.stamp_s > max_gap_s) return std::nullopt;
    return interpolate(a.T_odom_base, b.T_odom_base, (stamp_s - a.stamp_s) / (b.stamp_s - a.stamp_s));
  }
  return std::nullopt;
}

void LoamLocalizer::anchor_pending_fixes() {
  while (!gnss_done_ && !pending_fixes_.empty()) {
    const GnssMeasurement& m = pending_fixes_.front();
    if (recent_.empty() || m.stamp_s > recent_.back().stamp_s) break;  // wait for the sweep after it
    const std::optional<Eigen::Isometry3d> T_odom_base = odom_base_at(m.stamp_s);
    if (T_odom_base) {
      const Eigen::Vector3d antenna_odom = *T_odom_base * settings_.gnss_lever_arm_base_m;
      if (!T_map_odom_ && m.yaw_rad) {
        // The receiver's fix and heading place the odom frame.
        const double yaw = wrap_pi(*m.yaw_rad - yaw_of_rotation(T_odom_base->linear()));
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.linear() = rotation_z(yaw);
        T.translation() = m.antenna_map_m - T.linear() * antenna_odom;
        T_map_odom_ = T;
        receiver_yaw_offset_rad_ = yaw;
        initial_std_m_ = m.horizontal_std_m;
        initial_yaw_std_rad_ = m.yaw_std_rad;
        if (settings_.heading_alignment_distance_m <= 0.0) {
          gnss_done_ = true;
          stats_.heading_aligned = true;
        }
      }
      if (!gnss_done_) alignment_.push_back({antenna_odom, m.antenna_map_m});
    }
    pending_fixes_.pop_front();
  }
  if (!gnss_done_ && T_map_odom_) try_track_alignment();
  if (gnss_done_) {
    pending_fixes_.clear();
    alignment_.clear();
    alignment_.shrink_to_fit();
  }
}

void LoamLocalizer::try_track_alignment() {
  if (alignment_.size() < static_cast<std::size_t>(settings_.min_alignment_fixes)) return;
  // The yaw is conditioned by the track's extent, not its length: wait until
  // the robot is far enough from where the first fix saw it.
  const Eigen::Vector2d first = alignment_.front().antenna_odom_m.head<2>();
  double extent = 0.0;
  for (const AlignmentPair& p : alignment_) extent = std::max(extent, (p.antenna_odom_m.head<2>() - first).norm());
  if (extent < settings_.heading_alignment_distance_m) return;

  std::vector<char> keep(alignment_.size(), 1);
  PlanarFit fit = fit_planar(alignment_, keep);
  // Multipath jumps: drop fixes far from the first fit, fit again.
  auto residual = [&](const PlanarFit& f, const AlignmentPair& p) {
    return ((rotation_z(f.yaw_rad) * p.antenna_odom_m + f.translation_m - p.antenna_map_m).head<2>()).norm();
  };
  std::size_t kept = 0;
  for (std::size_t i = 0; i < alignment_.size(); ++i) {
    keep[i] = residual(fit, alignment_[i]) <= settings_.alignment_outlier_m;
    kept += keep[i] ? 1 : 0;
  }
  if (kept >= static_cast<std::size_t>(settings_.min_alignment_fixes)) {
    fit = fit_planar(alignment_, keep);
  } else {
    std::fill(keep.begin(), keep.end(), 1);
    kept = alignment_.size();
  }
  double sum2 = 0.0;
  for (std::size_t i = 0; i < alignment_.size(); ++i) {
    if (keep[i]) sum2 += std::pow(residual(fit, alignment_[i]), 2);
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = rotation_z(fit.yaw_rad);
  T.translation() = fit.translation_m;
  T_map_odom_ = T;
  stats_.heading_aligned = true;
  stats_.alignment_fixes = kept;
  stats_.alignment_rms_m = std::sqrt(sum2 / static_cast<double>(kept));
  stats_.alignment_yaw_change_rad = wrap_pi(fit.yaw_rad - receiver_yaw_offset_rad_);
  // The fit's own spread; the receiver's bias (common to all fixes) is not
  // observable here and stays in the position std.
  initial_yaw_std_rad_ = std::max(1e-4, stats_.alignment_rms_m / extent);
  relocalized_pending_ = true;
  gnss_done_ = true;
}

PoseEstimate LoamLocalizer::make_estimate(double stamp_s, const Eigen::Isometry3d& T_odom_base) const {
  const Eigen::Isometry3d T_map_base = *T_map_odom_ * T_odom_base;
  PoseEstimate e;
  e.stamp_s = stamp_s;
  e.position_m = T_map_base.translation();
  e.orientation = Eigen::Quaterniond(T_map_base.linear()).normalized();
  const double d = stats_.distance_m;
  e.std_x_m = e.std_y_m = std::hypot(initial_std_m_, settings_.drift_std_fraction * d);
  e.std_yaw_rad = std::hypot(initial_yaw_std_rad_, settings_.drift_yaw_std_rad_per_m * d);
  return e;
}

Status LoamLocalizer::on_scan(const LidarScan& scan) {
  if (!std::isfinite(scan.stamp_s)) return InvalidArgument("loam localizer: lidar scan with a non-finite stamp");
  if (last_scan_stamp_s_ >= 0.0 && !(scan.stamp_s > last_scan_stamp_s_)) {
    return InvalidArgument("loam localizer: sweep stamp " + std::to_string(scan.stamp_s) +
                           " does not follow the previous one " + std::to_string(last_scan_stamp_s_));
  }
  const auto wall_start = std::chrono::steady_clock::now();
  const double sweep_s = settings_.odometry.sweep_duration_s;
  if (!started_) {
    // The odom frame: level (gravity from the accelerometer), base at the origin.
    Eigen::Isometry3d T_odom_base = Eigen::Isometry3d::Identity();
    T_odom_base.linear() = initial_tilt();
    T_odom_lidar_last_ = T_odom_base * settings_.T_base_lidar;
    last_registered_stamp_s_ = scan.stamp_s;
    odometry_.reset(T_odom_lidar_last_);
  }
  // Prediction at this sweep from the last registered one.
  const Eigen::Isometry3d T_pred =
      T_odom_lidar_last_ * extrapolate(last_step_, last_step_dt_s_, scan.stamp_s - last_registered_stamp_s_);
  if (restart_pending_) {
    odometry_.reset(T_pred);
    restart_pending_ = false;
    ++stats_.restarts;
  }
  // Gyro samples over [previous sweep, end of this sweep], a little beyond.
  const double t0 = (started_ ? last_registered_stamp_s_ : scan.stamp_s - sweep_s) - 0.02;
  collect_imu(t0, scan.stamp_s + sweep_s + 0.02);

  Result<LoamResult> result = Internal("loam localizer: odometry not run");
  const auto odometry_start = std::chrono::steady_clock::now();
  arena_->execute([&] { result = odometry_.process(scan, imu_scratch_); });
  stats_.odometry_ms_sum +=
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - odometry_start).count();
  if (!result.ok() && result.status().code() != StatusCode::kFailedPrecondition) {
    return result.status();  // malformed sweep: refused, nothing changed
  }

  PoseEstimate out;
  std::uint32_t flags = 0;
  if (last_scan_stamp_s_ >= 0.0 && scan.stamp_s - last_scan_stamp_s_ > 2.5 * sweep_s) flags |= kFlagScanGap;
  const bool first_sweep = !started_;
  started_ = true;
  last_scan_stamp_s_ = scan.stamp_s;
  ++stats_.sweeps;
  Eigen::Isometry3d T_odom_lidar = T_pred;
  LocalizerStatus status = LocalizerStatus::kTracking;
  if (result.ok()) {
    ++stats_.registered;
    failures_in_a_row_ = 0;
    T_odom_lidar = result->T_odom_lidar;
    last_result_ = *result;
    if (!result->first_scan && !first_sweep) {
      last_step_ = T_odom_lidar_last_.inverse() * T_odom_lidar;
      last_step_dt_s_ = scan.stamp_s - last_registered_stamp_s_;
    }
    T_odom_lidar_last_ = T_odom_lidar;
    last_registered_stamp_s_ = scan.stamp_s;
  } else {
    // Too few features or correspondences: coast, and after a run of such
    // sweeps start the odometry over (its map no longer overlaps the view).
    ++stats_.failed;
    status = LocalizerStatus::kDeadReckoning;
    flags |= kFlagMatchFailed;
    if (++failures_in_a_row_ >= settings_.max_failed_sweeps) {
      restart_pending_ = true;
      failures_in_a_row_ = 0;
    }
  }
  const Eigen::Isometry3d T_odom_base = T_odom_lidar * T_lidar_base_;
  if (!recent_.empty()) stats_.distance_m += (T_odom_base.translation() - last_base_odom_m_).norm();
  last_base_odom_m_ = T_odom_base.translation();
  recent_.push_back({scan.stamp_s, T_odom_base});
  while (recent_.size() > 64) recent_.pop_front();
  while (imu_.size() > 1 && imu_.front().stamp_s < scan.stamp_s - settings_.imu_buffer_s) imu_.pop_front();

  // Fixes that waited for this sweep; the start may be placed now.
  if (!gnss_done_) anchor_pending_fixes();
  if (!T_map_odom_) return Status::Ok();  // no fix yet: nothing to say
  if (!gnss_done_) {
    status = LocalizerStatus::kInitializing;  // placed by the receiver's heading, not yet by the track
  } else if (relocalized_pending_) {
    status = LocalizerStatus::kRelocalized;
    relocalized_pending_ = false;
  }
  out = make_estimate(scan.stamp_s, T_odom_base);
  out.status = status;
  out.flags = flags;
  out.processing_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  estimates_.push_back(out);
  return Status::Ok();
}

}  // namespace fleetmap
