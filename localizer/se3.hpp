// Exponential and logarithm maps of SE(3) with the twist (rho, phi):
// translational part first, rotation vector second. Used to interpolate
// motion at constant velocity (a constant twist) over a lidar sweep.
// (Standard closed forms, e.g. Barfoot, "State Estimation for Robotics",
// section 7.1.)
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fleetmap {

using Twist6d = Eigen::Matrix<double, 6, 1>;

Eigen::Isometry3d se3_exp(const Twist6d& xi);
Twist6d se3_log(const Eigen::Isometry3d& T);

}  // namespace fleetmap
