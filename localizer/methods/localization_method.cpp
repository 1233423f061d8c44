#include "localizer/methods/localization_method.hpp"

#include "localizer/methods/gnss_method.hpp"
#include "localizer/methods/imu_method.hpp"
#include "localizer/methods/ndt_plus_method.hpp"
#include "localizer/methods/ndt_plus_plus_method.hpp"
#include "localizer/methods/ndt_plus_plus_wheel_method.hpp"
#include "localizer/nav_state.hpp"

namespace fleetmap {

MethodNeeds method_needs(LocalizerMethod method) {
  MethodNeeds needs;
  needs.map = method_uses_map(method);
  needs.judges_tiles = method == LocalizerMethod::kNdtPlusPlus || method == LocalizerMethod::kNdtPlusPlusWheel;
  needs.skips_low_validity = method == LocalizerMethod::kNdtPlusPlusWheel;
  return needs;
}

std::unique_ptr<LocalizationMethod> make_localization_method(LocalizerMethod method, const MethodParts& parts) {
  switch (method) {
    case LocalizerMethod::kGnss: return std::make_unique<GnssMethod>(parts);
    case LocalizerMethod::kImu: return std::make_unique<ImuMethod>(parts);
    case LocalizerMethod::kNdtPlus: return std::make_unique<NdtPlusMethod>(parts);
    case LocalizerMethod::kNdtPlusPlus: return std::make_unique<NdtPlusPlusMethod>(parts);
    case LocalizerMethod::kNdtPlusPlusWheel: return std::make_unique<NdtPlusPlusWheelMethod>(parts);
    case LocalizerMethod::kLoam: return nullptr;
  }
  return nullptr;
}

Eigen::Isometry3d gnss_base_pose(const GnssMeasurement& m, const Eigen::Vector3d& lever_arm_base_m,
                                 const ErrorStateUkf& filter) {
  double yaw = m.yaw_rad.value_or(0.0);
  if (!m.yaw_rad && filter.initialized()) yaw = yaw_of(filter.state().q_map_base);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = quaternion_from_rpy(0.0, 0.0, yaw).toRotationMatrix();
  T.translation() = m.antenna_map_m - T.linear() * lever_arm_base_m;
  return T;
}

std::optional<double> gnss_disagreement(const SensorHistory& sensors, double gnss_outage_s,
                                        const Eigen::Vector3d& position_m, double stamp_s,
                                        const Eigen::Vector2d* bias) {
  if (!sensors.last_gnss || stamp_s - sensors.last_gnss->stamp_s > gnss_outage_s) return std::nullopt;
  Eigen::Vector2d gnss = sensors.last_gnss->antenna_map_m.head<2>();
  if (bias) gnss -= *bias;
  return (position_m.head<2>() - gnss).norm();
}

}  // namespace fleetmap
