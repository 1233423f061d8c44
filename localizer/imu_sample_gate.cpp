#include "localizer/imu_sample_gate.hpp"

namespace fleetmap {

Status ImuGateSettings::validate() const {
  if (!(max_angular_rate_radps > 0.0) || !(max_specific_force_mps2 > 0.0) || !(max_gyro_step_radps > 0.0) ||
      !(max_accel_step_mps2 > 0.0) || !(max_neighbour_gap_s >= 0.0) || max_consecutive_spikes < 0) {
    return InvalidArgument("imu gate: limits and steps must be > 0, the gap and spike count >= 0");
  }
  return Status::Ok();
}

ImuGateVerdict ImuSampleGate::check(const ImuSample& sample) {
  if (!settings_.enabled) {
    ++counts_.accepted;
    return ImuGateVerdict::kAccepted;
  }
  const Eigen::Vector3d& w = sample.angular_velocity_radps;
  const Eigen::Vector3d& f = sample.linear_acceleration_mps2;
  if (!(w.cwiseAbs().maxCoeff() <= settings_.max_angular_rate_radps) ||
      !(f.cwiseAbs().maxCoeff() <= settings_.max_specific_force_mps2)) {
    ++counts_.beyond_limits;
    return ImuGateVerdict::kBeyondLimits;
  }
  if (last_accepted_ && sample.stamp_s - last_accepted_->stamp_s <= settings_.max_neighbour_gap_s &&
      consecutive_spikes_ < settings_.max_consecutive_spikes) {
    const double gyro_step = (w - last_accepted_->angular_velocity_radps).cwiseAbs().maxCoeff();
    const double accel_step = (f - last_accepted_->linear_acceleration_mps2).cwiseAbs().maxCoeff();
    if (gyro_step > settings_.max_gyro_step_radps || accel_step > settings_.max_accel_step_mps2) {
      ++consecutive_spikes_;
      ++counts_.spikes;
      return ImuGateVerdict::kSpike;
    }
  }
  consecutive_spikes_ = 0;
  last_accepted_ = sample;
  ++counts_.accepted;
  return ImuGateVerdict::kAccepted;
}

}  // namespace fleetmap
