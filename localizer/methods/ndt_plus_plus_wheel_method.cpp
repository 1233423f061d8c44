#include "localizer/methods/ndt_plus_plus_wheel_method.hpp"

#include "localizer/ukf_measurements.hpp"

namespace fleetmap {

void NdtPlusPlusWheelMethod::on_wheel(double speed_mps) {
  if (!parts_.filter.initialized()) return;
  update_wheel_speed(parts_.filter, speed_mps, parts_.settings.wheel_std_mps, /*estimate_scale=*/true, 25.0);
  update_nonholonomic(parts_.filter, parts_.settings.nonholonomic_std_mps);
}

void NdtPlusPlusWheelMethod::fuse_gnss(const GnssMeasurement& m) {
  // While the filter waits for a search to put it on the map (start-up,
  // lost), fixes stay out: the bias has no map pose to be learnt against.
  if (tracker_.need_relocalization()) return;
  const double k = parts_.settings.gnss_std_inflation;
  update_gnss_position(parts_.filter, m.antenna_map_m, parts_.settings.gnss_lever_arm_base_m, k * m.horizontal_std_m,
                       k * m.vertical_std_m, /*estimate_bias=*/true, parts_.settings.gnss_gate_nis);
}

}  // namespace fleetmap
