#include "localizer/localizer_pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>

#include "localizer/deskew.hpp"
#include "localizer/se3.hpp"
#include "localizer/ukf_measurements.hpp"
#include "localizer/voxel_downsample.hpp"

namespace fleetmap {
namespace {

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

double rotation_angle(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle(); }

// GNSS height is left to the map in ndt++ (the receiver's vertical error is
// a 0.4 m random process, NDT holds the height to centimetres): a vertical
// std this large makes the fix a horizontal measurement.
constexpr double kHorizontalOnlyVerticalStdM = 100.0;
// Position variance after a relocalization: the winning match's (0.2 m).
constexpr double kRelocalizedPositionVariance = 0.04;

}  // namespace

Result<RelocalizationResult> Localizer::timed_relocalize(NdtMatcher& matcher, const NdtTarget& target,
                                                         const std::vector<Eigen::Vector3f>& points_sensor,
                                                         const Eigen::Isometry3d& T_base_sensor,
                                                         const Eigen::Isometry3d& rough_T_map_base,
                                                         const RelocalizationSettings& settings) {
  const auto start = std::chrono::steady_clock::now();
  auto result = relocalize(matcher, target, points_sensor, T_base_sensor, rough_T_map_base, settings);
  stage_times_.relocalize_s += seconds_since(start);
  return result;
}

Status LocalizerSettings::validate() const {
  FLEETMAP_RETURN_IF_ERROR(ndt.validate());
  FLEETMAP_RETURN_IF_ERROR(voxel.validate());
  FLEETMAP_RETURN_IF_ERROR(window.validate());
  FLEETMAP_RETURN_IF_ERROR(relocalization.validate());
  if (detect_mismatch) FLEETMAP_RETURN_IF_ERROR(mismatch.validate());
  FLEETMAP_RETURN_IF_ERROR(gnss_multipath.validate());
  FLEETMAP_RETURN_IF_ERROR(imu_gate.validate());
  if (!(ndt_plus_plus_gnss_std_inflation > 0.0) || !(gnss_lockout_s > 0.0)) {
    return InvalidArgument("localizer: ndt_plus_plus_gnss_std_inflation and gnss_lockout_s must be > 0");
  }
  if (!(scan.min_range_m >= 0.0) || !(scan.max_range_m > scan.min_range_m) || !(scan.leaf_size_m > 0.0)) {
    return InvalidArgument("localizer: need 0 <= min_range < max_range and leaf_size > 0");
  }
  if (!(sweep_period_s > 0.0) || !(ndt_covariance_scale > 0.0) || !(wheel_std_mps > 0.0) ||
      !(nonholonomic_std_mps > 0.0) || !(gnss_std_inflation > 0.0) ||
      !(ndt_degenerate_eigen_ratio >= 0.0 && ndt_degenerate_eigen_ratio < 1.0) || !(ndt_degenerate_std_m >= 0.0) ||
      !(ndt_wheel_degenerate_std_m >= 0.0)) {
    return InvalidArgument("localizer: periods, noise scales and stds must be positive");
  }
  if (lost_after_scans < 1 || lost_retry_scans < 0 || recovery_retry_scans < 1 || !(lost_search_sigmas > 0.0) ||
      !(lost_max_radius_m >= 0.0) || lost_max_radius_m / relocalization.position_step_m > 20.0 ||
      !(recovery_score_margin > 0.0) || !(gnss_reset_score_ratio > 0.0)) {
    return InvalidArgument("localizer: recovery settings out of range (counts >= 1, radius <= 20 search steps)");
  }
  if (!T_base_imu.matrix().allFinite() || !T_base_lidar.matrix().allFinite() || !gnss_lever_arm_base_m.allFinite()) {
    return InvalidArgument("localizer: non-finite extrinsics");
  }
  return Status::Ok();
}

Result<std::unique_ptr<Localizer>> Localizer::create(const LocalizerSettings& settings, const MapFrame& frame,
                                                     TileSource* tiles) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (settings.method == LocalizerMethod::kLoam) {
    // LOAM lives in repair/ (repair/loam_localizer.hpp), above this library.
    return InvalidArgument("method loam is not run by the map localizer: use repair's LoamLocalizer");
  }
  std::unique_ptr<Localizer> loc(new Localizer(settings, frame, tiles));
  if (method_uses_map(settings.method)) {
    if (tiles == nullptr) {
      return FailedPrecondition(std::string("method ") + method_name(settings.method) + " needs a map (tile source)");
    }
    FLEETMAP_ASSIGN_OR_RETURN(loc->matcher_, NdtMatcher::create(settings.ndt));
    MapWindowSettings window = settings.window;
    if (settings.method != LocalizerMethod::kNdtPlusPlusWheel) window.min_validity = 0.0;
    FLEETMAP_ASSIGN_OR_RETURN(loc->map_,
                              MapTargetManager::create(*tiles, settings.voxel, window, Eigen::Vector3d::Zero()));
    if (settings.detect_mismatch && loc->uses_filter() && settings.method != LocalizerMethod::kImu) {
      FLEETMAP_ASSIGN_OR_RETURN(loc->mismatch_,
                                TileMismatchMonitor::create(settings.mismatch, tiles->map().tile_size_m));
      TileMismatchMonitor* monitor = loc->mismatch_.get();
      // Octrees are built on the loader thread, off the matcher's path. A
      // tile whose octree fails is only left out of the ray checks.
      loc->map_->set_tile_listener({[monitor](const LoadedTile& tile) { (void)monitor->on_tile_loaded(tile.cloud); },
                                    [monitor](TileKey key) { monitor->on_tile_unloaded(key); }});
    }
  }
  return loc;
}

Localizer::Localizer(const LocalizerSettings& settings, const MapFrame& frame, TileSource* tiles)
    : settings_(settings),
      frame_(frame),
      tiles_(tiles),
      imu_to_base_(settings.T_base_imu),
      ukf_(settings.ukf),
      detector_(settings.method == LocalizerMethod::kNdtPlus ? settings.ndt_plus_divergence : settings.divergence),
      imu_gate_(settings.imu_gate),
      gnss_multipath_(settings.gnss_multipath) {}

Localizer::~Localizer() = default;

MapWindowStatus Localizer::map_status() const { return map_ ? map_->status() : MapWindowStatus{}; }

std::vector<PoseEstimate> Localizer::take_estimates() {
  std::vector<PoseEstimate> out;
  out.swap(estimates_);
  return out;
}

bool Localizer::is_stationary() const {
  return stationary_since_s_ >= 0.0 && last_imu_stamp_s_ - stationary_since_s_ >= settings_.stationary_min_s;
}

std::uint32_t Localizer::common_flags(double stamp_s) {
  std::uint32_t flags = 0;
  if (!last_gnss_ || stamp_s - last_gnss_->stamp_s > settings_.gnss_outage_s) flags |= kFlagGnssOutage;
  if (imu_gate_.counts().rejected() > imu_rejected_reported_) {
    flags |= kFlagImuRejected;
    imu_rejected_reported_ = imu_gate_.counts().rejected();
  }
  return flags;
}

Status Localizer::on_imu(const ImuSample& sample) {
  if (!std::isfinite(sample.stamp_s) || !sample.angular_velocity_radps.allFinite() ||
      !sample.linear_acceleration_mps2.allFinite()) {
    return InvalidArgument("imu sample at t=" + std::to_string(sample.stamp_s) + ": non-finite value");
  }
  // Counted, not an error: the run goes on without the sample.
  if (imu_gate_.check(sample) != ImuGateVerdict::kAccepted) return Status::Ok();
  const ImuInBase imu = imu_to_base_.convert(sample.angular_velocity_radps, sample.linear_acceleration_mps2);

  // Stationary detector: a short window of low rotation and steady specific force.
  imu_window_.emplace_back(sample.stamp_s, imu);
  while (!imu_window_.empty() && imu_window_.front().first < sample.stamp_s - settings_.stationary_window_s) {
    imu_window_.pop_front();
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  double max_gyro = 0.0;
  for (const auto& [t, s] : imu_window_) {
    mean += s.specific_force_mps2;
    max_gyro = std::max(max_gyro, s.angular_velocity_radps.norm());
  }
  mean /= static_cast<double>(imu_window_.size());
  double var = 0.0;
  for (const auto& [t, s] : imu_window_) var += (s.specific_force_mps2 - mean).squaredNorm();
  var /= static_cast<double>(imu_window_.size());
  // Constant velocity on a smooth road looks like standing still to an IMU:
  // when the wheels report motion, the robot is not stationary.
  const bool wheels_still = !last_wheel_mps_ || std::abs(*last_wheel_mps_) < settings_.stationary_wheel_mps;
  const bool still = imu_window_.size() >= 10 && max_gyro < settings_.stationary_gyro_radps &&
                     std::sqrt(var) < settings_.stationary_accel_std_mps2 && wheels_still;
  if (!still) {
    stationary_since_s_ = -1.0;
  } else if (stationary_since_s_ < 0.0) {
    stationary_since_s_ = sample.stamp_s;
  }
  const bool was_stationary = is_stationary();
  last_imu_ = imu;
  const double previous_stamp = last_imu_stamp_s_;
  last_imu_stamp_s_ = sample.stamp_s;

  if (!uses_filter() || !ukf_.initialized()) return Status::Ok();
  Status st = ukf_.predict(imu.angular_velocity_radps, imu.specific_force_mps2, sample.stamp_s);
  if (st.code() == StatusCode::kOutOfRange) {
    // An IMU gap: jump over it with the uncertainty a gap deserves rather
    // than integrate a stale reading for seconds.
    NavState x = ukf_.state();
    const double gap = sample.stamp_s - x.stamp_s;
    x.stamp_s = sample.stamp_s;
    x.position_m += x.velocity_mps * gap;
    ErrorCovariance P = ukf_.covariance();
    for (int k = 0; k < 3; ++k) {
      P(ErrorIndex::kPosition + k, ErrorIndex::kPosition + k) += gap * gap;
      P(ErrorIndex::kVelocity + k, ErrorIndex::kVelocity + k) += 1.0;
      P(ErrorIndex::kOrientation + k, ErrorIndex::kOrientation + k) += 0.01 * gap;
    }
    FLEETMAP_RETURN_IF_ERROR(ukf_.reset(x, P));
  } else if (!st.ok()) {
    return st;
  }
  // Zero-velocity updates at 10 Hz while standing still: the `imu` method's
  // "estimations when the robot movement is almost zero", and for every
  // filtered method the cheapest bias observation there is.
  const bool tick = std::floor(sample.stamp_s * 10.0) != std::floor(previous_stamp * 10.0);
  if (was_stationary && tick) update_zero_velocity(ukf_, 0.01);
  return Status::Ok();
}

Eigen::Isometry3d Localizer::gnss_pose(const GnssMeasurement& m) const {
  double yaw = m.yaw_rad.value_or(0.0);
  if (!m.yaw_rad && ukf_.initialized()) yaw = yaw_of(ukf_.state().q_map_base);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = quaternion_from_rpy(0.0, 0.0, yaw).toRotationMatrix();
  T.translation() = m.antenna_map_m - T.linear() * settings_.gnss_lever_arm_base_m;
  return T;
}

Status Localizer::initialize_filter(const GnssMeasurement& m) {
  NavState x;
  x.stamp_s = last_imu_stamp_s_ >= 0.0 ? last_imu_stamp_s_ : m.stamp_s;
  double roll = 0.0, pitch = 0.0;
  const bool stationary = is_stationary();
  if (!imu_window_.empty()) {
    // Tilt from gravity (valid when the robot is not accelerating).
    Eigen::Vector3d f = Eigen::Vector3d::Zero();
    for (const auto& [t, s] : imu_window_) f += s.specific_force_mps2;
    f /= static_cast<double>(imu_window_.size());
    if (std::abs(f.norm() - settings_.ukf.gravity_mps2) < 0.3) {
      roll = std::atan2(f.y(), f.z());
      pitch = std::atan2(-f.x(), std::hypot(f.y(), f.z()));
    }
  }
  x.q_map_base = quaternion_from_rpy(roll, pitch, m.yaw_rad.value_or(0.0));
  x.position_m = m.antenna_map_m - x.q_map_base * settings_.gnss_lever_arm_base_m;
  double speed_std = 0.05;
  if (!stationary) {
    const double speed = last_wheel_mps_.value_or(0.0);
    x.velocity_mps = x.q_map_base * Eigen::Vector3d(speed, 0.0, 0.0);
    speed_std = last_wheel_mps_ ? 0.3 : 1.5;
  }
  ErrorCovariance P = ErrorCovariance::Zero();
  auto set = [&](int index, int size, double std) {
    for (int k = 0; k < size; ++k) P(index + k, index + k) = std * std;
  };
  set(ErrorIndex::kPosition, 2, 2.0 * m.horizontal_std_m + 0.5);
  P(2, 2) = std::pow(m.vertical_std_m + 0.5, 2);
  set(ErrorIndex::kVelocity, 3, speed_std);
  set(ErrorIndex::kOrientation, 2, 0.03);
  P(ErrorIndex::kOrientation + 2, ErrorIndex::kOrientation + 2) = std::pow(m.yaw_std_rad + 0.05, 2);
  set(ErrorIndex::kGyroBias, 3, 0.005);
  set(ErrorIndex::kAccelBias, 3, 0.1);
  set(ErrorIndex::kWheelScale, 1, 0.05);
  set(ErrorIndex::kGnssBias, 2, 1.0);
  initial_search_ = true;
  gnss_multipath_.reset();
  return ukf_.reset(x, P);
}

Status Localizer::on_gnss(const GnssFix& fix) {
  FLEETMAP_ASSIGN_OR_RETURN(GnssMeasurement m, to_map_frame(fix, frame_, settings_.gnss));
  last_gnss_ = m;
  const auto start = std::chrono::steady_clock::now();
  switch (settings_.method) {
    case LocalizerMethod::kGnss: {
      PoseEstimate e;
      e.stamp_s = m.stamp_s;
      const Eigen::Isometry3d T = gnss_pose(m);
      e.position_m = T.translation();
      e.orientation = Eigen::Quaterniond(T.linear());
      if (!m.yaw_rad && !estimates_.empty()) e.orientation = estimates_.back().orientation;
      e.std_x_m = e.std_y_m = m.horizontal_std_m;
      e.std_yaw_rad = m.yaw_std_rad;
      e.status = LocalizerStatus::kTracking;
      e.processing_s = seconds_since(start);
      estimates_.push_back(e);
      return Status::Ok();
    }
    case LocalizerMethod::kNdtPlus: return Status::Ok();  // used at the next scan (initial pose, reset)
    default: break;
  }
  if (!ukf_.initialized()) {
    if (m.yaw_rad && last_imu_stamp_s_ >= 0.0) FLEETMAP_RETURN_IF_ERROR(initialize_filter(m));
    return Status::Ok();
  }
  if (settings_.method == LocalizerMethod::kImu && is_stationary()) {
    update_gnss_position(ukf_, m.antenna_map_m, settings_.gnss_lever_arm_base_m, m.horizontal_std_m, m.vertical_std_m,
                         false);
    if (m.yaw_rad) update_yaw(ukf_, *m.yaw_rad, m.yaw_std_rad);
  } else if (settings_.method == LocalizerMethod::kNdtPlusPlusWheel && !need_relocalization_) {
    const double k = settings_.gnss_std_inflation;
    update_gnss_position(ukf_, m.antenna_map_m, settings_.gnss_lever_arm_base_m, k * m.horizontal_std_m,
                         k * m.vertical_std_m, /*estimate_bias=*/true, settings_.gnss_gate_nis);
  } else if (settings_.method == LocalizerMethod::kNdtPlusPlus) {
    fuse_gnss_ndt_plus_plus(m);
  }
  return Status::Ok();
}

void Localizer::fuse_gnss_ndt_plus_plus(const GnssMeasurement& m) {
  const NavState& x = ukf_.state();
  const ErrorCovariance& P = ukf_.covariance();
  const double std_m = settings_.ndt_plus_plus_gnss_std_inflation * m.horizontal_std_m;
  const Eigen::Vector2d innovation = (x.position_m + x.q_map_base * settings_.gnss_lever_arm_base_m).head<2>() +
                                     x.gnss_bias_m - m.antenna_map_m.head<2>();
  // Position and bias both enter the prediction (the lever arm's attitude
  // term is millimetres and left out).
  constexpr int b = ErrorIndex::kGnssBias;
  Eigen::Matrix2d S = P.topLeftCorner<2, 2>() + P.block<2, 2>(b, b) + P.block<2, 2>(0, b) + P.block<2, 2>(b, 0);
  S += Eigen::Matrix2d::Identity() * std_m * std_m;
  if (!gnss_multipath_.accept(m.stamp_s, innovation, S)) return;
  const auto fuse = [&] {
    return update_gnss_position(ukf_, m.antenna_map_m, settings_.gnss_lever_arm_base_m, std_m,
                                kHorizontalOnlyVerticalStdM,
                                /*estimate_bias=*/true, settings_.gnss_gate_nis)
        .accepted;
  };
  if (fuse()) {
    gnss_gated_since_s_.reset();
    return;
  }
  // Fixes that agree with each other (the guard took them) yet all fail the
  // χ² gate for gnss_lockout_s: the filter is sure of a wrong position (a
  // match that pins it along a street it cannot see). Its horizontal
  // variance is widened by the disagreement so the fixes can pull it back.
  if (!gnss_gated_since_s_) gnss_gated_since_s_ = m.stamp_s;
  if (m.stamp_s - *gnss_gated_since_s_ < settings_.gnss_lockout_s) return;
  ErrorCovariance widened = ukf_.covariance();
  widened(0, 0) += innovation.x() * innovation.x();
  widened(1, 1) += innovation.y() * innovation.y();
  if (ukf_.reset(ukf_.state(), widened).ok() && fuse()) gnss_gated_since_s_.reset();
  gnss_multipath_.reset();
}

Status Localizer::on_wheel(const WheelSpeed& wheel) {
  if (!std::isfinite(wheel.stamp_s) || !std::isfinite(wheel.speed_mps)) {
    return InvalidArgument("wheel speed at t=" + std::to_string(wheel.stamp_s) + ": non-finite value");
  }
  last_wheel_mps_ = wheel.speed_mps;
  if (settings_.method == LocalizerMethod::kNdtPlusPlusWheel && ukf_.initialized()) {
    update_wheel_speed(ukf_, wheel.speed_mps, settings_.wheel_std_mps, /*estimate_scale=*/true, 25.0);
    update_nonholonomic(ukf_, settings_.nonholonomic_std_mps);
  }
  return Status::Ok();
}

std::vector<Eigen::Vector3f> Localizer::prepare_scan(const LidarScan& scan, const Eigen::Vector3d& linear_sensor_mps,
                                                     const Eigen::Vector3d& angular_sensor_radps,
                                                     double reference_offset_s) const {
  const LidarScan* source = &scan;
  Result<LidarScan> deskewed = Status(StatusCode::kUnavailable, "not deskewed");
  auto stage_start = std::chrono::steady_clock::now();
  if (settings_.scan.deskew) {
    deskewed =
        deskew_scan(scan, SweepMotion::from_velocity(linear_sensor_mps, angular_sensor_radps, settings_.sweep_period_s),
                    reference_offset_s);
    if (deskewed.ok()) source = &deskewed.value();
  }
  stage_times_.deskew_s += seconds_since(stage_start);
  stage_start = std::chrono::steady_clock::now();
  std::vector<Eigen::Vector3f> points;
  points.reserve(source->points.size());
  const float min2 = static_cast<float>(settings_.scan.min_range_m * settings_.scan.min_range_m);
  const float max2 = static_cast<float>(settings_.scan.max_range_m * settings_.scan.max_range_m);
  for (const LidarPoint& p : source->points) {
    const Eigen::Vector3f v(p.x_m, p.y_m, p.z_m);
    if (!v.allFinite()) continue;
    const float r2 = v.squaredNorm();
    if (r2 < min2 || r2 > max2) continue;
    points.push_back(v);
  }
  auto down = voxel_downsample(points, settings_.scan.leaf_size_m);
  stage_times_.downsample_s += seconds_since(stage_start);
  return down.ok() ? std::move(down).value() : points;
}

std::shared_ptr<const NdtTarget> Localizer::current_target(const Eigen::Vector3d& position_m) {
  const auto start = std::chrono::steady_clock::now();
  if (map_->request(position_m) && settings_.wait_for_tiles) map_->wait_idle();
  auto target = map_->target();
  stage_times_.tile_window_s += seconds_since(start);
  return target;
}

Eigen::Matrix<double, 6, 6> Localizer::ndt_measurement_covariance(const NdtResult& match,
                                                                  const NdtDegeneracy& weak) const {
  Eigen::Matrix<double, 6, 6> cov = settings_.ndt_covariance_scale * match.covariance;
  cov = 0.5 * (cov + cov.transpose()).eval();
  const double degenerate_std_m = settings_.method == LocalizerMethod::kNdtPlusPlusWheel
                                      ? settings_.ndt_wheel_degenerate_std_m
                                      : settings_.ndt_degenerate_std_m;
  cov = inflate_degenerate_translation(cov, weak, degenerate_std_m);
  for (int k = 0; k < 3; ++k) {
    cov(k, k) = std::max(cov(k, k), settings_.ndt_min_std_m * settings_.ndt_min_std_m);
    cov(3 + k, 3 + k) = std::max(cov(3 + k, 3 + k), settings_.ndt_min_std_rad * settings_.ndt_min_std_rad);
  }
  return cov;
}

std::optional<double> Localizer::gnss_disagreement(const Eigen::Vector3d& position_m, double stamp_s) const {
  if (!last_gnss_ || stamp_s - last_gnss_->stamp_s > settings_.gnss_outage_s) return std::nullopt;
  Eigen::Vector2d gnss = last_gnss_->antenna_map_m.head<2>();
  if (settings_.method == LocalizerMethod::kNdtPlusPlusWheel || settings_.method == LocalizerMethod::kNdtPlusPlus) {
    gnss -= ukf_.state().gnss_bias_m;
  }
  return (position_m.head<2>() - gnss).norm();
}

Status Localizer::on_scan(const LidarScan& scan) {
  if (!std::isfinite(scan.stamp_s)) return InvalidArgument("lidar scan with a non-finite stamp");
  const auto start = std::chrono::steady_clock::now();
  stage_times_ = ScanStageTimes{};
  PoseEstimate out;
  out.stamp_s = scan.stamp_s;
  out.flags = common_flags(scan.stamp_s);
  if (last_scan_stamp_s_ >= 0.0 && scan.stamp_s - last_scan_stamp_s_ > settings_.scan_gap_s) out.flags |= kFlagScanGap;
  last_scan_stamp_s_ = scan.stamp_s;

  switch (settings_.method) {
    case LocalizerMethod::kGnss:
    case LocalizerMethod::kLoam:  // refused by create()
      return Status::Ok();
    case LocalizerMethod::kNdtPlus: on_scan_ndt_plus(scan, out); break;
    case LocalizerMethod::kImu:
    case LocalizerMethod::kNdtPlusPlus:
    case LocalizerMethod::kNdtPlusPlusWheel:
      if (!ukf_.initialized()) return Status::Ok();
      // The match is made at a reference time inside the sweep: where the
      // filter already is when the scan is delivered at the sweep's end (a
      // causal replay), else at the sweep's stamp, brought there with the
      // latest IMU reading.
      if (scan.stamp_s >= ukf_.state().stamp_s) {
        Status st = ukf_.predict(last_imu_.angular_velocity_radps, last_imu_.specific_force_mps2, scan.stamp_s);
        if (!st.ok() && st.code() != StatusCode::kOutOfRange) return st;
        out.stamp_s = scan.stamp_s;
      } else {
        out.stamp_s = std::min(ukf_.state().stamp_s, scan.stamp_s + settings_.sweep_period_s);
      }
      if (settings_.method == LocalizerMethod::kImu) {
        out.status = is_stationary() ? LocalizerStatus::kTracking : LocalizerStatus::kDeadReckoning;
      } else {
        on_scan_filtered(scan, out.stamp_s - scan.stamp_s, out);
      }
      {
        const NavState& x = ukf_.state();
        const ErrorCovariance& P = ukf_.covariance();
        out.position_m = x.position_m;
        out.orientation = x.q_map_base;
        out.std_x_m = std::sqrt(P(0, 0));
        out.std_y_m = std::sqrt(P(1, 1));
        out.std_yaw_rad = std::sqrt(P(ErrorIndex::kOrientation + 2, ErrorIndex::kOrientation + 2));
      }
      break;
  }
  if (out.status == LocalizerStatus::kInitializing) return Status::Ok();  // nothing to say yet
  out.processing_s = seconds_since(start);
  estimates_.push_back(out);
  return Status::Ok();
}

template <typename OnPoint>
void Localizer::for_each_point_with_tile_state(const std::vector<Eigen::Vector3f>& points,
                                               const Eigen::Isometry3d& T_map_sensor, OnPoint&& on_point) const {
  // Points of a sweep come in runs over the same tile: look each tile up once per run.
  const double tile_m = tiles_->map().tile_size_m;
  TileKey last{0, 0};
  bool have_last = false;
  TileWindowState state;
  for (const Eigen::Vector3f& p : points) {
    const Eigen::Vector3d q = T_map_sensor * p.cast<double>();
    const TileKey key{static_cast<std::int32_t>(std::floor(q.x() / tile_m)),
                      static_cast<std::int32_t>(std::floor(q.y() / tile_m))};
    if (!have_last || !(key == last)) {
      state = map_->tile_state(key);
      last = key;
      have_last = true;
    }
    on_point(p, state);
  }
}

double Localizer::map_coverage(const std::vector<Eigen::Vector3f>& points,
                               const Eigen::Isometry3d& T_map_sensor) const {
  if (points.empty() || tiles_ == nullptr || !(tiles_->map().tile_size_m > 0.0)) return 1.0;
  std::size_t covered = 0;
  for_each_point_with_tile_state(points, T_map_sensor, [&](const Eigen::Vector3f&, const TileWindowState& st) {
    if (st.presence == TileWindowState::Presence::kResident && !st.excluded) ++covered;
  });
  return static_cast<double>(covered) / static_cast<double>(points.size());
}

const std::vector<Eigen::Vector3f>& Localizer::points_over_trusted_tiles(const std::vector<Eigen::Vector3f>& points,
                                                                         const Eigen::Isometry3d& T_map_sensor) {
  if (!mismatch_ || !settings_.exclude_broken_tiles || tiles_ == nullptr || !(tiles_->map().tile_size_m > 0.0) ||
      !map_->any_tile_excluded()) {
    return points;
  }
  trusted_points_.clear();
  for_each_point_with_tile_state(points, T_map_sensor, [&](const Eigen::Vector3f& p, const TileWindowState& st) {
    if (!st.excluded) trusted_points_.push_back(p);
  });
  return trusted_points_;
}

RelocalizationSettings Localizer::search_around_filter() const {
  // Radius: lost_search_sigmas standard deviations of the filter's
  // horizontal position, at least the configured radius (the start-up
  // search around a GNSS fix), at most lost_max_radius_m (the cost grows with
  // its square). Yaw: the configured range at start-up (GNSS heading), else
  // the filter's own yaw uncertainty, which the gyro keeps small.
  RelocalizationSettings s = settings_.relocalization;
  const ErrorCovariance& P = ukf_.covariance();
  const double sigma_xy = std::sqrt(std::max(P(0, 0), P(1, 1)));
  const double sigma_yaw = std::sqrt(P(ErrorIndex::kOrientation + 2, ErrorIndex::kOrientation + 2));
  s.position_radius_m = std::clamp(settings_.lost_search_sigmas * sigma_xy, settings_.relocalization.position_radius_m,
                                   std::max(settings_.lost_max_radius_m, settings_.relocalization.position_radius_m));
  if (!initial_search_) {
    s.yaw_range_rad = std::min(settings_.relocalization.yaw_range_rad, settings_.lost_search_sigmas * sigma_yaw);
  }
  return s;
}

bool Localizer::reset_filter_to(const RelocalizationResult& reloc, bool keep_filter_along_weak_directions) {
  NavState reset = ukf_.state();
  reset.position_m = reloc.T_map_base.translation();
  ErrorCovariance P = ukf_.covariance();
  P.block<3, 3>(ErrorIndex::kVelocity, ErrorIndex::kVelocity) += Eigen::Matrix3d::Identity() * 0.04;
  // Cross terms with the replaced states no longer hold.
  P.block<kErrorStateDim, 3>(0, 0).setZero();
  P.block<3, kErrorStateDim>(0, 0).setZero();
  P.topLeftCorner<3, 3>() = Eigen::Matrix3d::Identity() * kRelocalizedPositionVariance;
  // Orientation: at start-up the filter's attitude is GNSS heading and a
  // gravity guess, so the match's replaces it whole. Once running, roll and
  // pitch are the filter's, held by gravity and every match before: a
  // recovery corrects a slide in position and heading, and one match in a
  // damaged part of the map can be tilted (a 0.6° tilt taken from one such
  // search leaked gravity into the velocity and put the pose 2.7 m off
  // within 10 s of dead reckoning on the simulated map with points removed).
  const int yaw = ErrorIndex::kOrientation + 2;
  if (initial_search_) {
    reset.q_map_base = Eigen::Quaterniond(reloc.T_map_base.linear());
    P.block<kErrorStateDim, 3>(0, ErrorIndex::kOrientation).setZero();
    P.block<3, kErrorStateDim>(ErrorIndex::kOrientation, 0).setZero();
    P.block<3, 3>(ErrorIndex::kOrientation, ErrorIndex::kOrientation) = Eigen::Matrix3d::Identity() * 1e-4;
  } else {
    if (keep_filter_along_weak_directions) {
      // Along a direction the winning match does not constrain (the length of
      // a plain street) any position scores alike, and a search around the
      // filter picks one by chance (sim800c2: 2 m along its street); the
      // filter keeps its own estimate, and its variance, along it.
      const NdtDegeneracy weak = ndt_translation_degeneracy(reloc.match.hessian, settings_.ndt_degenerate_eigen_ratio);
      const Eigen::Vector3d before_m = ukf_.state().position_m;
      const Eigen::Matrix3d P_before = ukf_.covariance().topLeftCorner<3, 3>();
      Eigen::Vector3d step_m = reset.position_m - before_m;
      for (int k = 0; k < weak.degenerate_dims; ++k) {
        const Eigen::Vector3d u = weak.eigenvectors.col(k);
        step_m -= u * u.dot(step_m);
        P.topLeftCorner<3, 3>() += (u.dot(P_before * u) - kRelocalizedPositionVariance) * u * u.transpose();
      }
      reset.position_m = before_m + step_m;
    }
    const double heading_change = yaw_of(Eigen::Quaterniond(reloc.T_map_base.linear())) - yaw_of(reset.q_map_base);
    reset.q_map_base = Eigen::AngleAxisd(heading_change, Eigen::Vector3d::UnitZ()) * reset.q_map_base;
    P.col(yaw).setZero();
    P.row(yaw).setZero();
    P(yaw, yaw) = 1e-4;
  }
  const Eigen::Vector2d step_m = (reset.position_m - ukf_.state().position_m).head<2>();
  if (!ukf_.reset(reset, P).ok()) return false;
  if (initial_search_) {
    gnss_multipath_.reset();
  } else {
    gnss_multipath_.shift(step_m);
  }
  initial_search_ = false;
  return true;
}

void Localizer::on_scan_filtered(const LidarScan& scan, double reference_offset_s, PoseEstimate& out) {
  const NavState x = ukf_.state();
  const Eigen::Isometry3d T_pred = x.T_map_base();
  const Eigen::Isometry3d& T_bl = settings_.T_base_lidar;
  out.status = LocalizerStatus::kDeadReckoning;

  const auto target = current_target(x.position_m);
  if (map_->status().failed_tiles > 0) out.flags |= kFlagTileLoadFailed;
  if (target->size() < settings_.min_target_cells) {
    out.flags |= kFlagNoMap;
    return;
  }
  // Sensor twist for de-skewing, from the filter's velocity and the gyro.
  const Eigen::Matrix3d R_lb = T_bl.linear().transpose();
  const Eigen::Vector3d w_base = last_imu_.angular_velocity_radps - x.gyro_bias_radps;
  const Eigen::Vector3d v_base = x.q_map_base.conjugate() * x.velocity_mps + w_base.cross(T_bl.translation());
  const std::vector<Eigen::Vector3f> all_points = prepare_scan(scan, R_lb * v_base, R_lb * w_base, reference_offset_s);
  // The monitor judges every point (an excluded tile is judged until it
  // looks consistent again); the match uses those over tiles it trusts.
  const std::vector<Eigen::Vector3f>& points = points_over_trusted_tiles(all_points, T_pred * T_bl);
  const Eigen::Isometry3d T_target_map(Eigen::Translation3d(-target->origin_m()));

  if (need_relocalization_) {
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
    auto reloc = timed_relocalize(*matcher_, *target, points, T_bl, T_pred, search_around_filter());
    if (!reloc.ok() || !reloc->success) {
      lost_attempt_countdown_ = settings_.lost_retry_scans;
      out.flags |= kFlagMatchFailed;
      if (detector_.alarm()) out.status = LocalizerStatus::kDiverged;
      return;
    }
    if (reset_filter_to(*reloc, /*keep_filter_along_weak_directions=*/true)) {
      need_relocalization_ = false;
      unusable_scans_ = 0;
      detector_.reset();
      out.status = LocalizerStatus::kRelocalized;
      out.ndt_score = reloc->match.score / std::max<double>(1.0, static_cast<double>(reloc->match.num_inliers));
      out.ndt_iterations = reloc->match.iterations;
      out.ndt_inlier_fraction = reloc->match.inlier_fraction;
    }
    return;
  }

  const auto match_start = std::chrono::steady_clock::now();
  auto match = matcher_->align(*target, points, T_target_map * T_pred * T_bl);
  stage_times_.match_s += seconds_since(match_start);
  if (match.ok()) stage_times_.match_level_s = match->level_elapsed_s;
  if (!match.ok()) {
    out.flags |= kFlagMatchFailed;
    return;
  }
  const Eigen::Isometry3d T_map_lidar = T_target_map.inverse() * match->T_target_source;
  const Eigen::Isometry3d T_match = T_map_lidar * T_bl.inverse();
  const NdtDegeneracy weak = ndt_translation_degeneracy(match->hessian, settings_.ndt_degenerate_eigen_ratio);
  const Eigen::Matrix<double, 6, 6> cov = ndt_measurement_covariance(*match, weak);
  out.ndt_score = match->score / std::max<double>(1.0, static_cast<double>(match->num_inliers));
  out.ndt_iterations = match->iterations;
  out.ndt_inlier_fraction = match->inlier_fraction;

  DivergenceEvidence evidence;
  evidence.stamp_s = scan.stamp_s;
  // Along a plain street the cost is flat along it, and Newton crawls there
  // until max_iterations long after the directions the street constrains
  // have settled. Such a match says what it knows (its covariance is
  // inflated along the weak direction, and the prediction test below still
  // judges it): on sim800s2 91 of them, 4-7 cm from the prediction, were
  // left unused and raised 5 false alarms.
  evidence.converged =
      match->converged || (match->termination == NdtTermination::kMaxIterations && weak.degenerate_dims > 0);
  evidence.score_per_point = out.ndt_score;
  // Inliers among the points that land where the map has a tile: a tile the
  // store does not have (or failed to load) leaves its points without cells,
  // which says nothing about whether the match is right.
  const double coverage = map_coverage(points, T_map_lidar);
  evidence.inlier_fraction = coverage > 0.0 ? std::min(1.0, match->inlier_fraction / coverage) : 0.0;
  const Eigen::Vector3d dp = T_match.translation() - T_pred.translation();
  const Eigen::Matrix3d S = ukf_.covariance().topLeftCorner<3, 3>() + cov.topLeftCorner<3, 3>();
  evidence.prediction_mahalanobis = std::sqrt(std::max(0.0, dp.dot(S.ldlt().solve(dp))));
  evidence.prediction_jump_m = dp.norm();
  evidence.prediction_jump_rad = rotation_angle(T_pred.linear().transpose() * T_match.linear());
  evidence.gnss_disagreement_m = gnss_disagreement(T_match.translation(), scan.stamp_s);
  if (last_gnss_) evidence.gnss_std_m = last_gnss_->horizontal_std_m;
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
  const bool attempt = verdict.alarm && (alarm_scans_++ % std::max(1, settings_.recovery_retry_scans) == 0);
  if (attempt) {
    const bool gnss_fresh = last_gnss_ && scan.stamp_s - last_gnss_->stamp_s <= settings_.gnss_outage_s;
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
      GnssMeasurement corrected = *last_gnss_;
      corrected.antenna_map_m.head<2>() -= ukf_.state().gnss_bias_m;
      auto reloc = timed_relocalize(*matcher_, *target, points, T_bl, gnss_pose(corrected), settings_.relocalization);
      if (reloc.ok() && reloc->success && reloc->match.score >= settings_.gnss_reset_score_ratio * current) {
        recovered = reset_filter_to(*reloc, /*keep_filter_along_weak_directions=*/false);
      }
    } else if (!verdict.gnss_reason) {
      // The match itself is suspect (jump, low inliers, no convergence):
      // search around the IMU prediction, GNSS-free, and take a distinct
      // winner only if it explains the scan better than the current match.
      // A match that only ran out of iterations near the prediction is still
      // the pose to beat (in a damaged part of the map most matches stop
      // short, and taking any winner over them took worse poses).
      const bool near_prediction = evidence.prediction_jump_m <= settings_.divergence.min_prediction_disagreement_m;
      const double to_beat = near_prediction ? match->score : current;
      auto reloc = timed_relocalize(*matcher_, *target, points, T_bl, T_pred, search_around_filter());
      if (reloc.ok() && reloc->success && reloc->match.score > settings_.recovery_score_margin * to_beat) {
        recovered = reset_filter_to(*reloc, /*keep_filter_along_weak_directions=*/true);
      } else if (!usable && !(reloc.ok() && reloc->success) && gnss_fresh) {
        // Nothing near the prediction explains the scan: go on with the
        // filter (IMU and GNSS, whose bias it keeps) and search around it
        // again in a few scans (without GNSS, the count of unusable scans
        // below gets there). Restarting at the last fix instead put
        // sim800c2's pose 2.5 m off, on a multipath fix, where the map had
        // points removed.
        need_relocalization_ = true;
        lost_attempt_countdown_ = settings_.lost_retry_scans;
        lost = true;
      }
    }
    if (lost) {
      unusable_scans_ = 0;
      detector_.reset();
      out.flags |= kFlagMatchFailed;
      return;
    }
    if (recovered) {
      ++resets_;
      unusable_scans_ = 0;
      detector_.reset();
      out.status = LocalizerStatus::kRelocalized;
      return;
    }
  }
  if (!usable) {
    out.flags |= kFlagMatchFailed;
    out.status = verdict.alarm ? LocalizerStatus::kDiverged : LocalizerStatus::kDeadReckoning;
    // Coasting on the IMU for too long: the prediction may have left the
    // matcher's basin; search around it (no GNSS needed) until it is found.
    if (++unusable_scans_ >= settings_.lost_after_scans) {
      need_relocalization_ = true;
      lost_attempt_countdown_ = 0;
    }
    return;
  }
  unusable_scans_ = 0;
  const auto update_start = std::chrono::steady_clock::now();
  const auto r = update_sensor_pose(ukf_, T_map_lidar, T_bl, cov, settings_.ndt_gate_nis);
  stage_times_.filter_update_s += seconds_since(update_start);
  if (!r.accepted) {
    out.flags |= kFlagMatchFailed;
    if (++unusable_scans_ >= settings_.lost_after_scans) need_relocalization_ = true;
    return;
  }
  if (mismatch_ && !verdict.alarm) {
    const auto mismatch_start = std::chrono::steady_clock::now();
    observe_mismatch(ukf_.state().stamp_s, all_points, evidence.prediction_jump_m);
    stage_times_.mismatch_s += seconds_since(mismatch_start);
  }
  out.status = verdict.alarm ? LocalizerStatus::kDiverged : LocalizerStatus::kTracking;
}

void Localizer::observe_mismatch(double stamp_s, const std::vector<Eigen::Vector3f>& points, double disagreement_m) {
  // Judged against every resident tile (excluded ones too), at the posterior pose.
  const auto full = map_->full_target();
  MismatchScan scan;
  scan.stamp_s = stamp_s;
  scan.T_map_sensor = ukf_.state().T_map_base() * settings_.T_base_lidar;
  scan.points_sensor = &points;
  scan.target = full.get();
  scan.prediction_disagreement_m = disagreement_m;
  const ErrorCovariance& P = ukf_.covariance();
  scan.pose_std_m = std::sqrt(std::max(0.0, P(0, 0) + P(1, 1)));
  auto lookup = [this](TileKey key) {
    const TileWindowState s = map_->tile_state(key);
    TileMapState m;
    m.version = s.version;
    m.presence = s.presence == TileWindowState::Presence::kResident ? TileMapState::Presence::kResident
                 : s.presence == TileWindowState::Presence::kAbsent ? TileMapState::Presence::kAbsent
                                                                    : TileMapState::Presence::kUnknown;
    return m;
  };
  auto update = mismatch_->observe(scan, lookup);
  if (update.ok()) apply_mismatch_update(*update);
}

void Localizer::apply_mismatch_update(const MismatchUpdate& update) {
  if (settings_.exclude_broken_tiles) {
    for (const TileKey& key : update.became_broken) map_->exclude_tile(key);
    for (const TileKey& key : update.became_ok) map_->include_tile(key);
  }
  if (report_sink_) {
    for (const MismatchReport& r : update.reports) report_sink_(r);
  }
}

void Localizer::finish_mismatch() {
  if (mismatch_) apply_mismatch_update(mismatch_->finish());
}

void Localizer::on_scan_ndt_plus(const LidarScan& scan, PoseEstimate& out) {
  out.status = LocalizerStatus::kDeadReckoning;
  if (!last_gnss_) {
    out.status = LocalizerStatus::kInitializing;
    return;
  }
  const Eigen::Isometry3d& T_bl = settings_.T_base_lidar;
  const Eigen::Isometry3d gnss = gnss_pose(*last_gnss_);
  auto emit_pose = [&](const Eigen::Isometry3d& T, double std_xy, double std_yaw) {
    out.position_m = T.translation();
    out.orientation = Eigen::Quaterniond(T.linear());
    out.std_x_m = out.std_y_m = std_xy;
    out.std_yaw_rad = std_yaw;
  };
  // Constant-velocity prediction from the last two matches.
  const double dt_prev = ndt_plus_motion_dt_s_;
  const double dt = ndt_plus_pose_ ? scan.stamp_s - ndt_plus_stamp_s_ : 0.0;
  Eigen::Isometry3d T_pred = gnss;
  if (ndt_plus_pose_) {
    T_pred = *ndt_plus_pose_ * se3_exp(se3_log(ndt_plus_motion_) * std::clamp(dt / dt_prev, 0.0, 10.0));
  }
  const auto target = current_target(T_pred.translation());
  if (target->size() < settings_.min_target_cells) {
    out.flags |= kFlagNoMap;
    emit_pose(ndt_plus_pose_ ? T_pred : gnss, last_gnss_->horizontal_std_m, last_gnss_->yaw_std_rad);
    return;
  }
  // Sensor twist from the constant-velocity motion, for de-skewing.
  const Eigen::Isometry3d lidar_step = T_bl.inverse() * ndt_plus_motion_ * T_bl;
  const Twist6d xi = se3_log(lidar_step) / dt_prev;
  const std::vector<Eigen::Vector3f> points = prepare_scan(scan, xi.head<3>(), xi.tail<3>(), 0.0);
  const Eigen::Isometry3d T_target_map(Eigen::Translation3d(-target->origin_m()));

  auto restart_at = [&](const Eigen::Isometry3d& T_map_base, const Matrix6d& covariance) {
    ndt_plus_pose_ = T_map_base;
    ndt_plus_motion_ = Eigen::Isometry3d::Identity();
    ndt_plus_motion_dt_s_ = settings_.sweep_period_s;
    ndt_plus_stamp_s_ = scan.stamp_s;
    need_relocalization_ = false;
    out.status = LocalizerStatus::kRelocalized;
    emit_pose(T_map_base, std::sqrt(covariance(0, 0)), std::sqrt(covariance(5, 5)));
  };
  auto restart_from_gnss = [&]() {
    if (ndt_plus_reference_score_ > 0.0) {
      auto quick = matcher_->align(*target, points, T_target_map * gnss * T_bl);
      if (quick.ok() && quick->converged && quick->inlier_fraction >= settings_.relocalization.min_inlier_fraction &&
          quick->score / std::max<double>(1.0, static_cast<double>(quick->num_inliers)) >=
              settings_.ndt_plus_quick_reset_score_ratio * ndt_plus_reference_score_) {
        restart_at(T_target_map.inverse() * quick->T_target_source * T_bl.inverse(), quick->covariance);
        return;
      }
    }
    auto reloc = timed_relocalize(*matcher_, *target, points, T_bl, gnss, settings_.relocalization);
    if (reloc.ok() && reloc->success) {
      restart_at(reloc->T_map_base, reloc->match.covariance);
    } else {
      need_relocalization_ = true;
      ndt_plus_pose_.reset();
      out.flags |= kFlagMatchFailed;
      emit_pose(gnss, last_gnss_->horizontal_std_m, last_gnss_->yaw_std_rad);
    }
  };
  if (need_relocalization_ || !ndt_plus_pose_) {
    restart_from_gnss();
    return;
  }
  const auto match_start = std::chrono::steady_clock::now();
  auto match = matcher_->align(*target, points, T_target_map * T_pred * T_bl);
  stage_times_.match_s += seconds_since(match_start);
  if (match.ok()) stage_times_.match_level_s = match->level_elapsed_s;
  if (!match.ok()) {
    out.flags |= kFlagMatchFailed;
    emit_pose(T_pred, last_gnss_->horizontal_std_m, last_gnss_->yaw_std_rad);
    return;
  }
  const Eigen::Isometry3d T_match = T_target_map.inverse() * match->T_target_source * T_bl.inverse();
  out.ndt_score = match->score / std::max<double>(1.0, static_cast<double>(match->num_inliers));
  out.ndt_iterations = match->iterations;
  out.ndt_inlier_fraction = match->inlier_fraction;
  DivergenceEvidence evidence;
  evidence.stamp_s = scan.stamp_s;
  evidence.converged = match->converged;
  evidence.score_per_point = out.ndt_score;
  evidence.inlier_fraction = match->inlier_fraction;
  evidence.prediction_jump_m = (T_match.translation() - T_pred.translation()).norm();
  evidence.prediction_jump_rad = rotation_angle(T_pred.linear().transpose() * T_match.linear());
  evidence.gnss_disagreement_m = gnss_disagreement(T_match.translation(), scan.stamp_s);
  evidence.gnss_std_m = last_gnss_->horizontal_std_m;
  const DivergenceVerdict verdict = detector_.observe(evidence);
  // Not when GNSS is further off than any multipath jump: that is a wrong pose.
  const bool gnss_held_off =
      verdict.gnss_reason && scan.stamp_s < ndt_plus_gnss_holdoff_until_s_ &&
      verdict.gnss_median_m.value_or(0.0) < settings_.ndt_plus_divergence.immediate_gnss_disagreement_m;
  out.divergence_alarm = verdict.alarm && !gnss_held_off;
  if (verdict.alarm && gnss_held_off) detector_.reset();
  if (verdict.alarm && !gnss_held_off) {
    if (verdict.gnss_reason) ndt_plus_gnss_holdoff_until_s_ = scan.stamp_s + settings_.ndt_plus_gnss_holdoff_s;
    // The paper's NDT+: "resetting the NDT localization method when a
    // sudden change in position or orientation estimation is detected".
    ++resets_;
    detector_.reset();
    restart_from_gnss();
    return;
  }
  ndt_plus_motion_ = ndt_plus_pose_->inverse() * T_match;
  ndt_plus_motion_dt_s_ = std::max(dt, 1e-3);
  ndt_plus_pose_ = T_match;
  ndt_plus_stamp_s_ = scan.stamp_s;
  // Exponential mean over about 20 scans: the scene's typical fit.
  ndt_plus_reference_score_ =
      ndt_plus_reference_score_ > 0.0 ? 0.95 * ndt_plus_reference_score_ + 0.05 * out.ndt_score : out.ndt_score;
  out.status = LocalizerStatus::kTracking;
  emit_pose(T_match, std::sqrt(match->covariance(0, 0)), std::sqrt(match->covariance(5, 5)));
}

}  // namespace fleetmap
