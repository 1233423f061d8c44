// Measurement models for ErrorStateUkf: each builds the residual function
// h(x) ⊟ z of one sensor reading and its noise matrix. Models are plain
// functions of the state (no hand-written Jacobians), so the unscented
// transform captures their non-linearity, e.g. the lever arm under rotation.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "localizer/ukf.hpp"

namespace fleetmap {

// GNSS antenna position in the map frame. With `estimate_bias` the state's
// horizontal GNSS bias is part of the model (z = p + R·lever + [b, 0]): the
// filter then learns the slowly varying offset the paper measured (−0.46 m in
// x) from the disagreement with the NDT poses instead of being pulled by it.
MeasurementUpdateResult update_gnss_position(ErrorStateUkf& ukf, const Eigen::Vector3d& antenna_map_m,
                                             const Eigen::Vector3d& lever_arm_base_m, double horizontal_std_m,
                                             double vertical_std_m, bool estimate_bias, double gate_nis = 0.0);

// Heading (yaw of the base x axis, ENU, from east counter-clockwise).
MeasurementUpdateResult update_yaw(ErrorStateUkf& ukf, double yaw_rad, double std_rad, double gate_nis = 0.0);

// A full pose of base in the map frame, e.g. an NDT match. The residual is
// [p − p_z, Log(R_zᵀ R)]: translation in the map frame, rotation as a vector
// in the base frame. `covariance` is in that order and those frames.
MeasurementUpdateResult update_pose(ErrorStateUkf& ukf, const Eigen::Isometry3d& T_map_base,
                                    const Eigen::Matrix<double, 6, 6>& covariance, double gate_nis = 0.0);

// A scan matcher's pose of a sensor rigidly mounted on base (T_base_sensor),
// in the matcher's own increment coordinates: translation of the sensor in
// map axes, then a left rotation in map axes (R_z = Exp(w)·R). That is the
// parametrisation NdtMatcher's Hessian covariance is expressed in, so the
// covariance is used as it comes, without re-linearising it.
MeasurementUpdateResult update_sensor_pose(ErrorStateUkf& ukf, const Eigen::Isometry3d& T_map_sensor,
                                           const Eigen::Isometry3d& T_base_sensor,
                                           const Eigen::Matrix<double, 6, 6>& covariance, double gate_nis = 0.0);

// Forward wheel speed: z = scale · (Rᵀ v)_x; with `estimate_scale` off the
// scale is taken as 1 (the state's scale is not used).
MeasurementUpdateResult update_wheel_speed(ErrorStateUkf& ukf, double speed_mps, double std_mps,
                                           bool estimate_scale, double gate_nis = 0.0);

// Non-holonomic constraint of a wheeled base: no sideways and no vertical
// velocity in the base frame (Dissanayake et al. 2001, "The aiding of a
// low-cost strapdown inertial measurement unit using vehicle model
// constraints for land vehicle applications").
MeasurementUpdateResult update_nonholonomic(ErrorStateUkf& ukf, double std_mps);

// Zero-velocity update while the robot stands still.
MeasurementUpdateResult update_zero_velocity(ErrorStateUkf& ukf, double std_mps);

}  // namespace fleetmap
