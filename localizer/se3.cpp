#include "localizer/se3.hpp"

#include <cmath>

namespace fleetmap {
namespace {

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

}  // namespace

Eigen::Isometry3d se3_exp(const Twist6d& xi) {
  const Eigen::Vector3d rho = xi.head<3>();
  const Eigen::Vector3d phi = xi.tail<3>();
  const double theta = phi.norm();
  const Eigen::Matrix3d Phi = skew(phi);
  Eigen::Matrix3d R;
  Eigen::Matrix3d V;
  if (theta < 1e-6) {
    // Second-order Taylor expansions; the error is below double precision.
    R = Eigen::Matrix3d::Identity() + Phi + 0.5 * Phi * Phi;
    V = Eigen::Matrix3d::Identity() + 0.5 * Phi + Phi * Phi / 6.0;
  } else {
    const double t2 = theta * theta;
    R = Eigen::AngleAxisd(theta, phi / theta).toRotationMatrix();
    V = Eigen::Matrix3d::Identity() + (1.0 - std::cos(theta)) / t2 * Phi +
        (theta - std::sin(theta)) / (t2 * theta) * Phi * Phi;
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = V * rho;
  return T;
}

Twist6d se3_log(const Eigen::Isometry3d& T) {
  const Eigen::AngleAxisd aa(T.linear());
  const double theta = aa.angle();
  const Eigen::Vector3d phi = aa.axis() * theta;
  const Eigen::Matrix3d Phi = skew(phi);
  Eigen::Matrix3d V_inv;
  if (theta < 1e-6) {
    V_inv = Eigen::Matrix3d::Identity() - 0.5 * Phi + Phi * Phi / 12.0;
  } else {
    const double t2 = theta * theta;
    V_inv = Eigen::Matrix3d::Identity() - 0.5 * Phi +
            (1.0 - theta * std::sin(theta) / (2.0 * (1.0 - std::cos(theta)))) / t2 * Phi * Phi;
  }
  Twist6d xi;
  xi.head<3>() = V_inv * T.translation();
  xi.tail<3>() = phi;
  return xi;
}

}  // namespace fleetmap
