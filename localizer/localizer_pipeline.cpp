#include "localizer/localizer_pipeline.hpp"

#include <chrono>
#include <cmath>
#include <string>

namespace fleetmap {
namespace {

StationaryBounds stationary_bounds(const LocalizerSettings& s) {
  StationaryBounds b;
  b.window_s = s.stationary_window_s;
  b.gyro_radps = s.stationary_gyro_radps;
  b.accel_std_mps2 = s.stationary_accel_std_mps2;
  b.wheel_mps = s.stationary_wheel_mps;
  b.min_s = s.stationary_min_s;
  return b;
}

}  // namespace

Result<std::unique_ptr<Localizer>> Localizer::create(const LocalizerSettings& settings, const MapFrame& frame,
                                                     TileSource* tiles) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (settings.method == LocalizerMethod::kLoam) {
    // LOAM lives in repair/ (repair/loam_localizer.hpp), above this library.
    return InvalidArgument("method loam is not run by the map localizer: use repair's LoamLocalizer");
  }
  std::unique_ptr<Localizer> loc(new Localizer(settings, frame, tiles));
  const MethodNeeds needs = method_needs(settings.method);
  if (needs.map) {
    if (tiles == nullptr) {
      return FailedPrecondition(std::string("method ") + method_name(settings.method) + " needs a map (tile source)");
    }
    MapWindowSettings window = loc->settings_.window;
    if (!needs.skips_low_validity) window.min_validity = 0.0;
    FLEETMAP_ASSIGN_OR_RETURN(loc->map_, MapMatching::create(*tiles, loc->settings_.ndt, loc->settings_.voxel, window,
                                                             loc->settings_.wait_for_tiles));
    if (settings.detect_mismatch && needs.judges_tiles) {
      FLEETMAP_ASSIGN_OR_RETURN(
          loc->mismatch_, MismatchHooks::create(loc->settings_.mismatch, tiles->map().tile_size_m, loc->map_->window(),
                                                loc->settings_.exclude_broken_tiles, loc->report_sink_,
                                                loc->settings_.overlap_mismatch, loc->settings_.wait_for_tiles));
    }
  }
  loc->method_ = make_localization_method(
      settings.method,
      MethodParts{loc->settings_, loc->sensors_, loc->ukf_, loc->stage_times_, loc->map_.get(), loc->mismatch_.get()});
  return loc;
}

Localizer::Localizer(const LocalizerSettings& settings, const MapFrame& frame, TileSource* tiles)
    : settings_(settings),
      frame_(frame),
      tiles_(tiles),
      imu_to_base_(settings.T_base_imu),
      imu_gate_(settings.imu_gate),
      sensors_(stationary_bounds(settings)),
      ukf_(settings.ukf) {}

Localizer::~Localizer() {
  // An overlapped judgement reads the map window, which goes first.
  if (mismatch_) mismatch_->wait_idle();
}

MapWindowStatus Localizer::map_status() const { return map_ ? map_->window().status() : MapWindowStatus{}; }

int Localizer::resets() const { return method_->resets(); }

std::vector<PoseEstimate> Localizer::take_estimates() {
  std::vector<PoseEstimate> out;
  out.swap(estimates_);
  return out;
}

std::uint32_t Localizer::common_flags(double stamp_s) {
  std::uint32_t flags = 0;
  const std::optional<GnssMeasurement>& gnss = sensors_.last_gnss;
  if (!gnss || stamp_s - gnss->stamp_s > settings_.gnss_outage_s) flags |= kFlagGnssOutage;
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
  sensors_.stationary.add(sample.stamp_s, imu, sensors_.last_wheel_mps);
  // As of the previous sample: the stamp moves on below.
  const bool was_stationary = sensors_.is_stationary();
  sensors_.last_imu = imu;
  const double previous_stamp = sensors_.last_imu_stamp_s;
  sensors_.last_imu_stamp_s = sample.stamp_s;
  return method_->on_imu(imu, sample.stamp_s, previous_stamp, was_stationary);
}

Status Localizer::on_gnss(const GnssFix& fix) {
  FLEETMAP_ASSIGN_OR_RETURN(GnssMeasurement m, to_map_frame(fix, frame_, settings_.gnss));
  sensors_.last_gnss = m;
  const auto start = std::chrono::steady_clock::now();
  const std::size_t outputs = estimates_.size();
  FLEETMAP_RETURN_IF_ERROR(method_->on_gnss(m, estimates_));
  if (estimates_.size() > outputs) estimates_.back().processing_s = seconds_since(start);
  return Status::Ok();
}

Status Localizer::on_wheel(const WheelSpeed& wheel) {
  if (!std::isfinite(wheel.stamp_s) || !std::isfinite(wheel.speed_mps)) {
    return InvalidArgument("wheel speed at t=" + std::to_string(wheel.stamp_s) + ": non-finite value");
  }
  sensors_.last_wheel_mps = wheel.speed_mps;
  method_->on_wheel(wheel.speed_mps);
  return Status::Ok();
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
  FLEETMAP_ASSIGN_OR_RETURN(const bool is_output, method_->on_scan(scan, out));
  if (!is_output || out.status == LocalizerStatus::kInitializing) return Status::Ok();  // nothing to say yet
  out.processing_s = seconds_since(start);
  estimates_.push_back(out);
  return Status::Ok();
}

void Localizer::finish_mismatch() {
  if (mismatch_) mismatch_->finish();
}

}  // namespace fleetmap
