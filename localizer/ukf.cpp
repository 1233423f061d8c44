#include "localizer/ukf.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Cholesky>

namespace fleetmap {

ErrorStateUkf::ErrorStateUkf(const UkfSettings& settings) : settings_(settings) {
  const double n = kErrorStateDim;
  lambda_ = settings_.alpha * settings_.alpha * (n + settings_.kappa) - n;
  weight_mean0_ = lambda_ / (n + lambda_);
  weight_cov0_ = weight_mean0_ + (1.0 - settings_.alpha * settings_.alpha + settings_.beta);
  weight_i_ = 1.0 / (2.0 * (n + lambda_));
}

Status ErrorStateUkf::reset(const NavState& state, const ErrorCovariance& covariance) {
  if (!covariance.allFinite() || !state.position_m.allFinite() || !state.velocity_mps.allFinite() ||
      !state.q_map_base.coeffs().allFinite()) {
    return InvalidArgument("ukf reset: non-finite state or covariance");
  }
  if (!covariance.isApprox(covariance.transpose(), 1e-9)) {
    return InvalidArgument("ukf reset: covariance is not symmetric");
  }
  Eigen::LLT<ErrorCovariance> llt(covariance);
  if (llt.info() != Eigen::Success) {
    return InvalidArgument("ukf reset: covariance is not positive definite");
  }
  state_ = state;
  state_.q_map_base.normalize();
  covariance_ = covariance;
  condition_covariance();
  initialized_ = true;
  return Status::Ok();
}

void ErrorStateUkf::condition_covariance() {
  covariance_ = 0.5 * (covariance_ + covariance_.transpose());
  for (int i = 0; i < kErrorStateDim; ++i) {
    covariance_(i, i) = std::max(covariance_(i, i), settings_.min_variance);
  }
}

bool ErrorStateUkf::draw_sigma_points() {
  Eigen::LLT<ErrorCovariance> llt((kErrorStateDim + lambda_) * covariance_);
  if (llt.info() != Eigen::Success) {
    // Rounding pushed P off the cone: add jitter once and retry.
    covariance_ += 1e-9 * ErrorCovariance::Identity();
    llt.compute((kErrorStateDim + lambda_) * covariance_);
    if (llt.info() != Eigen::Success) return false;
  }
  sqrt_covariance_ = llt.matrixL();
  sigma_[0] = state_;
  for (int i = 0; i < kErrorStateDim; ++i) {
    const ErrorVector column = sqrt_covariance_.col(i);
    sigma_[1 + i] = boxplus(state_, column);
    sigma_[1 + kErrorStateDim + i] = boxplus(state_, -column);
  }
  return true;
}

// Strapdown kinematics in the map frame (ENU, gravity along −z), first order
// in the rotation and exact for constant acceleration over the step:
//   R' = R Exp((ω − b_g) dt),  a = R (f − b_a) + g,
//   p' = p + v dt + ½ a dt²,   v' = v + a dt.
void ErrorStateUkf::propagate_step(NavState& x, const Eigen::Vector3d& gyro, const Eigen::Vector3d& accel,
                                   double dt) const {
  const Eigen::Vector3d omega = gyro - x.gyro_bias_radps;
  const Eigen::Vector3d specific_force = accel - x.accel_bias_mps2;
  // Midpoint rotation for the acceleration: halves the error on turns.
  const Eigen::Quaterniond q_mid = x.q_map_base * so3_exp(0.5 * dt * omega);
  const Eigen::Vector3d a_map = q_mid * specific_force + Eigen::Vector3d(0.0, 0.0, -settings_.gravity_mps2);
  x.position_m += x.velocity_mps * dt + 0.5 * dt * dt * a_map;
  x.velocity_mps += a_map * dt;
  x.q_map_base = (x.q_map_base * so3_exp(dt * omega)).normalized();
}

Status ErrorStateUkf::predict(const Eigen::Vector3d& gyro_base_radps, const Eigen::Vector3d& accel_base_mps2,
                              double stamp_s) {
  if (!initialized_) return FailedPrecondition("ukf predict: filter not initialised");
  if (!gyro_base_radps.allFinite() || !accel_base_mps2.allFinite() || !std::isfinite(stamp_s)) {
    return InvalidArgument("ukf predict: non-finite IMU sample");
  }
  const double gap = stamp_s - state_.stamp_s;
  if (gap <= 0.0) return Status::Ok();
  if (gap > settings_.max_gap_s) {
    return OutOfRange("ukf predict: IMU gap of " + std::to_string(gap) + " s exceeds " +
                      std::to_string(settings_.max_gap_s) + " s");
  }
  const int steps = std::max(1, static_cast<int>(std::ceil(gap / settings_.max_step_s - 1e-9)));
  const double dt = gap / steps;

  if (!draw_sigma_points()) return Internal("ukf predict: covariance lost positive definiteness");
  for (auto& x : sigma_) {
    for (int s = 0; s < steps; ++s) propagate_step(x, gyro_base_radps, accel_base_mps2, dt);
  }

  // Mean on the manifold: around the propagated central point, one step of
  // the Gauss-Newton mean iteration (enough for the small spreads here).
  const NavState& anchor = sigma_[0];
  ErrorVector mean_deviation = ErrorVector::Zero();
  for (int i = 1; i < kSigmaCount; ++i) {
    deviation_[i] = boxminus(sigma_[i], anchor);
    mean_deviation += weight_i_ * deviation_[i];
  }
  NavState mean = boxplus(anchor, mean_deviation);
  mean.stamp_s = stamp_s;

  ErrorCovariance P = ErrorCovariance::Zero();
  for (int i = 0; i < kSigmaCount; ++i) {
    const ErrorVector e = boxminus(sigma_[i], mean);
    P.noalias() += (i == 0 ? weight_cov0_ : weight_i_) * e * e.transpose();
  }

  // Additive process noise, discretised over the interval.
  const ImuNoise& n = settings_.noise;
  auto add = [&](int index, int size, double variance) {
    for (int k = 0; k < size; ++k) P(index + k, index + k) += variance;
  };
  add(ErrorIndex::kVelocity, 3, n.accel_noise_density * n.accel_noise_density * gap);
  add(ErrorIndex::kPosition, 3, n.accel_noise_density * n.accel_noise_density * gap * gap * gap / 3.0);
  add(ErrorIndex::kOrientation, 3, n.gyro_noise_density * n.gyro_noise_density * gap);
  add(ErrorIndex::kGyroBias, 3, n.gyro_bias_random_walk * n.gyro_bias_random_walk * gap);
  add(ErrorIndex::kAccelBias, 3, n.accel_bias_random_walk * n.accel_bias_random_walk * gap);
  add(ErrorIndex::kWheelScale, 1, n.wheel_scale_random_walk * n.wheel_scale_random_walk * gap);
  add(ErrorIndex::kGnssBias, 2, n.gnss_bias_random_walk * n.gnss_bias_random_walk * gap);

  state_ = mean;
  covariance_ = P;
  condition_covariance();
  return Status::Ok();
}

MeasurementUpdateResult ErrorStateUkf::update(const ResidualFunction& residual, const MeasurementMatrix& noise,
                                              double gate_nis) {
  MeasurementUpdateResult result;
  const int m = static_cast<int>(noise.rows());
  result.dim = m;
  if (!initialized_ || m == 0 || noise.cols() != m || !noise.allFinite()) return result;
  if (!draw_sigma_points()) return result;

  std::array<MeasurementVector, kSigmaCount> z;
  MeasurementVector z_mean = MeasurementVector::Zero(m);
  for (int i = 0; i < kSigmaCount; ++i) {
    z[i] = residual(sigma_[i]);
    if (z[i].size() != m || !z[i].allFinite()) return result;
    z_mean += (i == 0 ? weight_mean0_ : weight_i_) * z[i];
  }

  MeasurementMatrix S = noise;
  Eigen::Matrix<double, kErrorStateDim, Eigen::Dynamic, 0, kErrorStateDim, 6> Pxz =
      Eigen::Matrix<double, kErrorStateDim, Eigen::Dynamic, 0, kErrorStateDim, 6>::Zero(kErrorStateDim, m);
  for (int i = 0; i < kSigmaCount; ++i) {
    const MeasurementVector dz = z[i] - z_mean;
    S.noalias() += (i == 0 ? weight_cov0_ : weight_i_) * dz * dz.transpose();
    if (i == 0) continue;  // the central point's state deviation is zero
    const int column = (i - 1) % kErrorStateDim;
    const double sign = i <= kErrorStateDim ? 1.0 : -1.0;
    Pxz.noalias() += (weight_i_ * sign) * sqrt_covariance_.col(column) * dz.transpose();
  }

  Eigen::LDLT<MeasurementMatrix> S_ldlt(S);
  if (S_ldlt.info() != Eigen::Success) return result;
  // The residual is h(x) ⊟ z; the innovation z ⊟ h(x) is its negative.
  const MeasurementVector innovation = -z_mean;
  result.innovation = innovation;
  result.nis = innovation.dot(S_ldlt.solve(innovation));
  if (!std::isfinite(result.nis)) return result;
  if (gate_nis > 0.0 && result.nis > gate_nis) return result;

  // K = Pxz S⁻¹, computed as (S⁻¹ Pxzᵀ)ᵀ since S is symmetric.
  const Eigen::Matrix<double, kErrorStateDim, Eigen::Dynamic, 0, kErrorStateDim, 6> K =
      S_ldlt.solve(Pxz.transpose()).transpose();
  const ErrorVector correction = K * innovation;
  const double stamp = state_.stamp_s;
  state_ = boxplus(state_, correction);
  state_.stamp_s = stamp;
  covariance_ -= K * S * K.transpose();
  condition_covariance();
  result.accepted = true;
  return result;
}

void ErrorStateUkf::add_covariance(int index, int size, double variance) {
  for (int k = 0; k < size; ++k) covariance_(index + k, index + k) += variance;
}

}  // namespace fleetmap
