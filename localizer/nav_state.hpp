// NavState: the estimated navigation state of the robot's base frame and its
// error-state parametrisation, shared by the UKF and its measurement models.
//
// The nominal state lives on a manifold (orientation is a rotation, not a
// vector). Filtering happens on an 18-dimensional error vector δx around it
// (Solà, "Quaternion kinematics for the error-state Kalman filter", 2017,
// §5; the unscented variant draws its sigma points in δx: Brossard, Bonnabel
// and Barrau, "Unscented Kalman Filtering on Lie Groups", IROS 2017):
//
//   δx[0..2]   position error, map frame (m)
//   δx[3..5]   velocity error, map frame (m/s)
//   δx[6..8]   orientation error δθ, right perturbation R = R̂·Exp(δθ) (rad)
//   δx[9..11]  gyro bias error, base frame (rad/s)
//   δx[12..14] accelerometer bias error, base frame (m/s²)
//   δx[15]     wheel-speed scale error (measured = scale · true speed)
//   δx[16..17] GNSS horizontal position bias error, map frame (m)
#pragma once

#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fleetmap {

inline constexpr int kErrorStateDim = 18;
using ErrorVector = Eigen::Matrix<double, kErrorStateDim, 1>;
using ErrorCovariance = Eigen::Matrix<double, kErrorStateDim, kErrorStateDim>;

// Offsets into the error vector.
struct ErrorIndex {
  static constexpr int kPosition = 0;
  static constexpr int kVelocity = 3;
  static constexpr int kOrientation = 6;
  static constexpr int kGyroBias = 9;
  static constexpr int kAccelBias = 12;
  static constexpr int kWheelScale = 15;
  static constexpr int kGnssBias = 16;
};

// SO(3) exponential of a rotation vector (Rodrigues), exact near zero.
inline Eigen::Quaterniond so3_exp(const Eigen::Vector3d& rotation_vector_rad) {
  const double angle = rotation_vector_rad.norm();
  if (angle < 1e-9) {
    // First order: q = [1, θ/2], renormalised.
    return Eigen::Quaterniond(1.0, 0.5 * rotation_vector_rad.x(), 0.5 * rotation_vector_rad.y(),
                              0.5 * rotation_vector_rad.z())
        .normalized();
  }
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, rotation_vector_rad / angle));
}

// SO(3) logarithm: the rotation vector of q, with angle in [0, π].
inline Eigen::Vector3d so3_log(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();  // the short way round
  const Eigen::Vector3d v = q.vec();
  const double s = v.norm();
  if (s < 1e-9) return 2.0 * v;
  const double angle = 2.0 * std::atan2(s, q.w());
  return (angle / s) * v;
}

// Wraps an angle into (-π, π].
inline double wrap_angle_rad(double a) {
  a = std::fmod(a + M_PI, 2.0 * M_PI);
  if (a <= 0.0) a += 2.0 * M_PI;
  return a - M_PI;
}

// Heading of the base's x axis in the map frame, from east counter-clockwise.
inline double yaw_of(const Eigen::Quaterniond& q_map_base) {
  const Eigen::Vector3d x_axis = q_map_base * Eigen::Vector3d::UnitX();
  return std::atan2(x_axis.y(), x_axis.x());
}

// Rotation with the given ZYX Euler angles (yaw about z, then pitch, then roll).
inline Eigen::Quaterniond quaternion_from_rpy(double roll_rad, double pitch_rad, double yaw_rad) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()) *
                            Eigen::AngleAxisd(pitch_rad, Eigen::Vector3d::UnitY()) *
                            Eigen::AngleAxisd(roll_rad, Eigen::Vector3d::UnitX()));
}

struct NavState {
  double stamp_s = 0.0;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();      // base origin, map frame
  Eigen::Vector3d velocity_mps = Eigen::Vector3d::Zero();    // map frame
  Eigen::Quaterniond q_map_base = Eigen::Quaterniond::Identity();
  Eigen::Vector3d gyro_bias_radps = Eigen::Vector3d::Zero(); // base frame
  Eigen::Vector3d accel_bias_mps2 = Eigen::Vector3d::Zero(); // base frame
  double wheel_scale = 1.0;
  Eigen::Vector2d gnss_bias_m = Eigen::Vector2d::Zero();     // map frame x, y

  Eigen::Isometry3d T_map_base() const {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = q_map_base.toRotationMatrix();
    T.translation() = position_m;
    return T;
  }
  // Forward speed along the base's x axis.
  double forward_speed_mps() const { return (q_map_base.conjugate() * velocity_mps).x(); }
};

// x ⊞ δx: applies an error vector to a nominal state.
inline NavState boxplus(const NavState& x, const ErrorVector& d) {
  NavState r = x;
  r.position_m += d.segment<3>(ErrorIndex::kPosition);
  r.velocity_mps += d.segment<3>(ErrorIndex::kVelocity);
  r.q_map_base = (x.q_map_base * so3_exp(d.segment<3>(ErrorIndex::kOrientation))).normalized();
  r.gyro_bias_radps += d.segment<3>(ErrorIndex::kGyroBias);
  r.accel_bias_mps2 += d.segment<3>(ErrorIndex::kAccelBias);
  r.wheel_scale += d(ErrorIndex::kWheelScale);
  r.gnss_bias_m += d.segment<2>(ErrorIndex::kGnssBias);
  return r;
}

// a ⊟ b: the error vector that takes b to a (a = b ⊞ (a ⊟ b)).
inline ErrorVector boxminus(const NavState& a, const NavState& b) {
  ErrorVector d;
  d.segment<3>(ErrorIndex::kPosition) = a.position_m - b.position_m;
  d.segment<3>(ErrorIndex::kVelocity) = a.velocity_mps - b.velocity_mps;
  d.segment<3>(ErrorIndex::kOrientation) = so3_log(b.q_map_base.conjugate() * a.q_map_base);
  d.segment<3>(ErrorIndex::kGyroBias) = a.gyro_bias_radps - b.gyro_bias_radps;
  d.segment<3>(ErrorIndex::kAccelBias) = a.accel_bias_mps2 - b.accel_bias_mps2;
  d(ErrorIndex::kWheelScale) = a.wheel_scale - b.wheel_scale;
  d.segment<2>(ErrorIndex::kGnssBias) = a.gnss_bias_m - b.gnss_bias_m;
  return d;
}

}  // namespace fleetmap
