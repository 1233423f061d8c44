#include "repair/loam_motion_prior.hpp"

#include <cmath>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

namespace fleetmap {

Status LoamMotionPriorConfig::validate() const {
  if (!(accel_noise_mps2_sqrthz > 0.0) || !(accel_bias_walk_mps3_sqrthz >= 0.0) ||
      !(initial_velocity_std_mps > 0.0) || !(initial_bias_std_mps2 >= 0.0) || !(position_std_m > 0.0)) {
    return InvalidArgument(
        "loam motion prior: need accel noise > 0, bias walk >= 0, initial velocity std > 0, initial bias std >= 0, "
        "position std > 0");
  }
  if (!(measured_eigenvalue > 0.0) || !(prior_eigenvalue >= 0.0) || !(warmup_s >= 0.0) ||
      !(unmeasured_accel_deadband_mps2 >= 0.0)) {
    return InvalidArgument(
        "loam motion prior: need measured_eigenvalue > 0, prior_eigenvalue >= 0, warmup_s >= 0, deadband >= 0");
  }
  return Status::Ok();
}

LoamMotionFilter::LoamMotionFilter(const LoamMotionPriorConfig& config, const Eigen::Isometry3d& T_lidar_imu)
    : config_(config),
      R_lidar_imu_(T_lidar_imu.linear()),
      r_imu_lidar_m_(T_lidar_imu.inverse().translation()) {}

void LoamMotionFilter::reset(double stamp_s, const Eigen::Vector3d& p_lmap_lidar_m) {
  initialised_ = true;
  stamp_s_ = stamp_s;
  measured_since_s_ = -1.0;
  has_unmeasured_ = false;
  p_ = p_lmap_lidar_m;
  v_.setZero();
  b_.setZero();
  P_.setZero();
  P_.block<3, 3>(0, 0).diagonal().setConstant(config_.position_std_m * config_.position_std_m);
  P_.block<3, 3>(3, 3).diagonal().setConstant(config_.initial_velocity_std_mps * config_.initial_velocity_std_mps);
  P_.block<3, 3>(6, 6).diagonal().setConstant(config_.initial_bias_std_mps2 * config_.initial_bias_std_mps2);
}

void LoamMotionFilter::step(const ImuSample& sample, double dt, const Eigen::Matrix3d& R_lmap_lidar,
                            const Eigen::Vector3d& g_lmap) {
  if (!(dt > 0.0)) return;
  const Eigen::Matrix3d R_lmap_imu = R_lmap_lidar * R_lidar_imu_;
  // The lidar's acceleration: the IMU's plus the centripetal part of the
  // lever arm (the angular acceleration term is left out: small and noisy).
  const Eigen::Vector3d w = sample.angular_velocity_radps;
  const Eigen::Vector3d f_lidar = sample.linear_acceleration_mps2 - b_ + w.cross(w.cross(r_imu_lidar_m_));
  Eigen::Vector3d a = R_lmap_imu * f_lidar + g_lmap;
  if (has_unmeasured_) {
    // Dead reckoning along it: hold the speed unless the change is real
    // (see unmeasured_accel_deadband_mps2).
    const double a_u = a.dot(unmeasured_direction_);
    if (std::abs(a_u) < config_.unmeasured_accel_deadband_mps2) a -= a_u * unmeasured_direction_;
  }
  p_ += v_ * dt + 0.5 * a * dt * dt;
  v_ += a * dt;

  // Covariance: F = [I, I dt, -R dt^2/2; 0, I, -R dt; 0, 0, I] in blocks,
  // applied without forming the 9x9 product (the blocks are cheap).
  Matrix9d F = Matrix9d::Identity();
  F.block<3, 3>(0, 3) = Eigen::Matrix3d::Identity() * dt;
  F.block<3, 3>(0, 6) = -0.5 * dt * dt * R_lmap_imu;
  F.block<3, 3>(3, 6) = -dt * R_lmap_imu;
  P_ = F * P_ * F.transpose();
  const double qa = config_.accel_noise_mps2_sqrthz * config_.accel_noise_mps2_sqrthz * dt;
  const double qb = config_.accel_bias_walk_mps3_sqrthz * config_.accel_bias_walk_mps3_sqrthz * dt;
  P_.block<3, 3>(0, 0).diagonal().array() += 0.25 * dt * dt * qa;
  P_.block<3, 3>(3, 3).diagonal().array() += qa;
  P_.block<3, 3>(6, 6).diagonal().array() += qb;
}

void LoamMotionFilter::propagate(const std::vector<ImuSample>& imu, double stamp_s,
                                 const Eigen::Matrix3d& R_lmap_lidar_0, const Eigen::Matrix3d& R_lmap_lidar_1,
                                 const Eigen::Vector3d& g_lmap_mps2) {
  if (!initialised_ || !(stamp_s > stamp_s_)) return;
  const double t0 = stamp_s_;
  const double span = stamp_s - t0;
  const Eigen::Quaterniond q0(R_lmap_lidar_0), q1(R_lmap_lidar_1);
  auto R_at = [&](double t) { return q0.slerp((t - t0) / span, q1).toRotationMatrix(); };
  // Zero-order hold: each sample's value from its stamp to the next one's;
  // the first interval uses the last sample at or before t0 if there is one.
  const ImuSample* held = nullptr;
  double t = t0;
  for (const ImuSample& s : imu) {
    if (s.stamp_s <= t0) {
      held = &s;
      continue;
    }
    if (s.stamp_s > stamp_s) break;
    const ImuSample& use = held != nullptr ? *held : s;
    step(use, s.stamp_s - t, R_at(0.5 * (t + s.stamp_s)), g_lmap_mps2);
    t = s.stamp_s;
    held = &s;
  }
  if (held != nullptr && stamp_s > t) step(*held, stamp_s - t, R_at(0.5 * (t + stamp_s)), g_lmap_mps2);
  if (held == nullptr) {
    // No IMU at all over the span: coast at constant velocity.
    p_ += v_ * span;
    Matrix9d F = Matrix9d::Identity();
    F.block<3, 3>(0, 3) = Eigen::Matrix3d::Identity() * span;
    P_ = F * P_ * F.transpose();
    P_.block<3, 3>(3, 3).diagonal().array() += config_.accel_noise_mps2_sqrthz * config_.accel_noise_mps2_sqrthz * span;
  }
  stamp_s_ = stamp_s;
}

int LoamMotionFilter::update_position(const Eigen::Vector3d& p_lmap_lidar_m,
                                      const Eigen::Matrix3d& translational_information) {
  if (!initialised_ || !p_lmap_lidar_m.allFinite() || !translational_information.allFinite()) return 0;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(translational_information);
  const double r = config_.position_std_m * config_.position_std_m;
  int measured = 0;
  has_unmeasured_ = false;
  // Sequential scalar updates along each well-constrained eigenvector (they
  // are orthogonal, so the measurement noises are independent).
  for (int i = 0; i < 3; ++i) {
    if (!(solver.eigenvalues()(i) >= config_.measured_eigenvalue)) {
      if (!has_unmeasured_) {  // eigenvalues ascend: the first is the weakest
        has_unmeasured_ = true;
        unmeasured_direction_ = solver.eigenvectors().col(i);
      }
      continue;
    }
    const Eigen::Vector3d u = solver.eigenvectors().col(i);
    const double innovation = u.dot(p_lmap_lidar_m - p_);
    // H = [u^T, 0, 0]: P H^T is the first three columns of P times u.
    const Eigen::Matrix<double, 9, 1> PHt = P_.leftCols<3>() * u;
    const double S = u.dot(PHt.head<3>()) + r;
    const Eigen::Matrix<double, 9, 1> K = PHt / S;
    p_ += K.head<3>() * innovation;
    v_ += K.segment<3>(3) * innovation;
    b_ += K.tail<3>() * innovation;
    P_ -= K * PHt.transpose();
    ++measured;
  }
  P_ = 0.5 * (P_ + P_.transpose());
  if (measured > 0 && measured_since_s_ < 0.0) measured_since_s_ = stamp_s_;
  return measured;
}

bool LoamMotionFilter::ready() const {
  return initialised_ && measured_since_s_ >= 0.0 && stamp_s_ - measured_since_s_ >= config_.warmup_s;
}

Eigen::Matrix3d translational_information(const Eigen::Matrix<double, 6, 6>& H) {
  const Eigen::Matrix3d Htt = H.topLeftCorner<3, 3>();
  const Eigen::Matrix3d Htr = H.topRightCorner<3, 3>();
  const Eigen::Matrix3d Hrr = H.bottomRightCorner<3, 3>();
  Eigen::Matrix3d Hrr_inv;
  bool invertible = false;
  double det = 0.0;
  Hrr.computeInverseAndDetWithCheck(Hrr_inv, det, invertible, 1e-12);
  // Rotation unconstrained too: translation alone cannot be trusted in any
  // direction, so report no information (nothing gets measured).
  if (!invertible) return Eigen::Matrix3d::Zero();
  const Eigen::Matrix3d S = Htt - Htr * Hrr_inv * Htr.transpose();
  return 0.5 * (S + S.transpose());
}

}  // namespace fleetmap
