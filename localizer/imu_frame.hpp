// ImuToBase: re-expresses IMU readings in the base frame, so the filter's
// state is the base pose that ground truth, NDT and the map all use.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fleetmap {

struct ImuInBase {
  Eigen::Vector3d angular_velocity_radps = Eigen::Vector3d::Zero();
  Eigen::Vector3d specific_force_mps2 = Eigen::Vector3d::Zero();
};

class ImuToBase {
 public:
  ImuToBase() = default;
  // T_base_imu maps points from the IMU frame into base (the dataset extrinsic).
  explicit ImuToBase(const Eigen::Isometry3d& T_base_imu)
      : R_base_imu_(T_base_imu.linear()), p_base_imu_m_(T_base_imu.translation()) {}

  // ω is the same vector for every point of a rigid body; the specific force
  // at the IMU differs from the one at the base origin by the centripetal
  // term ω × (ω × r) (the angular-acceleration term α × r needs a derivative
  // of a noisy ω and is below the IMU noise at delivery-robot turn rates).
  ImuInBase convert(const Eigen::Vector3d& gyro_imu_radps, const Eigen::Vector3d& accel_imu_mps2) const {
    ImuInBase out;
    out.angular_velocity_radps = R_base_imu_ * gyro_imu_radps;
    const Eigen::Vector3d& w = out.angular_velocity_radps;
    out.specific_force_mps2 = R_base_imu_ * accel_imu_mps2 - w.cross(w.cross(p_base_imu_m_));
    return out;
  }

 private:
  Eigen::Matrix3d R_base_imu_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p_base_imu_m_ = Eigen::Vector3d::Zero();
};

}  // namespace fleetmap
