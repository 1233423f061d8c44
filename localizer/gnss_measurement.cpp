#include "localizer/gnss_measurement.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "localizer/nav_state.hpp"

namespace fleetmap {

Result<GnssMeasurement> to_map_frame(const GnssFix& fix, const MapFrame& frame,
                                     const GnssConversionSettings& settings) {
  const Wgs84 wgs{fix.lat_deg, fix.lon_deg, fix.alt_m};
  if (Status s = validate_wgs84(wgs); !s.ok()) {
    return s.with_context("gnss fix at t=" + std::to_string(fix.stamp_s));
  }
  if (!std::isfinite(fix.stamp_s) || !std::isfinite(fix.alt_m) || !std::isfinite(fix.position_std_m) ||
      fix.position_std_m <= 0.0) {
    return InvalidArgument("gnss fix at t=" + std::to_string(fix.stamp_s) +
                           ": non-finite stamp/altitude or non-positive position std");
  }
  GnssMeasurement m;
  m.stamp_s = fix.stamp_s;
  m.antenna_map_m = frame.to_map(wgs);
  m.horizontal_std_m = std::max(fix.position_std_m, settings.min_horizontal_std_m);
  m.vertical_std_m = settings.vertical_std_factor * m.horizontal_std_m;
  if (fix.heading_valid && std::isfinite(fix.heading_rad) && std::isfinite(fix.heading_std_rad) &&
      fix.heading_std_rad > 0.0) {
    m.yaw_rad = wrap_angle_rad(fix.heading_rad);
    m.yaw_std_rad = std::max(fix.heading_std_rad, settings.min_heading_std_rad);
  }
  return m;
}

}  // namespace fleetmap
