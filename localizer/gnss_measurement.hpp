// GnssMeasurement: a GNSS fix converted into the map frame, checked.
#pragma once

#include <optional>

#include <Eigen/Core>

#include "localizer/sensor_data.hpp"
#include "mapserver/map_frame.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct GnssMeasurement {
  double stamp_s = 0.0;
  Eigen::Vector3d antenna_map_m = Eigen::Vector3d::Zero();
  double horizontal_std_m = 1.0;
  double vertical_std_m = 2.0;
  std::optional<double> yaw_rad;  // ENU heading of base when the receiver reported one
  double yaw_std_rad = 0.05;
};

struct GnssConversionSettings {
  // GNSS receivers report height worse than position; the vertical std is
  // the reported horizontal one times this factor (typical DOP ratio ~2).
  double vertical_std_factor = 2.0;
  // Floors on the reported stds: receivers are often optimistic.
  double min_horizontal_std_m = 0.05;
  double min_heading_std_rad = 0.005;
};

// kInvalidArgument for a fix with non-finite or out-of-range fields.
Result<GnssMeasurement> to_map_frame(const GnssFix& fix, const MapFrame& frame,
                                     const GnssConversionSettings& settings = {});

}  // namespace fleetmap
