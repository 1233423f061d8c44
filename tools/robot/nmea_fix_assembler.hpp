// NMEA 0183 messages (sensors/nmea.hpp) -> the localizer's GnssFix.
//
// A GGA gives the position (ellipsoid height = MSL altitude + geoid
// separation; 1-sigma = HDOP x hdop_to_std_m, since NMEA states no accuracy
// of its own) and opens a fix; a true heading (HDT, or THS with mode valid)
// that follows joins it; the next GGA or end_burst() hands the fix over (a
// serial read may hold several fixes).
// An RMC with status A gives a fix without height or heading when no GGA
// came in the burst (receivers configured for RMC only). GGA quality 0 and
// RMC status V are no fix.
//
// Stamps: the sentence's UTC time of day, placed on the day nearest the
// robot's sensor time (tools/robot/sensor_clock.hpp), minus the epoch.
//
// Thread safety: one thread at a time.
#pragma once

#include <optional>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "sensors/nmea.hpp"

namespace fleetmap::tools::robot {

struct NmeaFixSettings {
  double epoch_unix_s = 0.0;
  double hdop_to_std_m = 2.5;
  double rmc_std_m = 2.5;
  double heading_std_rad = 0.0175;
};

class NmeaFixAssembler {
 public:
  explicit NmeaFixAssembler(const NmeaFixSettings& settings) : settings_(settings) {}

  // `sensor_time_s`: the robot's sensor-time estimate (seconds since the
  // epoch). A fix completed by this message is appended to `done`.
  void add(const sensors::NmeaMessage& message, double sensor_time_s, std::vector<GnssFix>& done);
  // The burst's last fix, if it made one.
  std::optional<GnssFix> end_burst();

 private:
  double stamp_of(const sensors::NmeaUtcTime& time, double sensor_time_s) const;

  const NmeaFixSettings settings_;
  std::optional<GnssFix> gga_fix_, rmc_fix_;
  std::optional<double> heading_rad_;
};

}  // namespace fleetmap::tools::robot
