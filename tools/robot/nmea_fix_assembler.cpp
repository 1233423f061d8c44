#include "tools/robot/nmea_fix_assembler.hpp"

#include <cmath>

#include "tools/robot/sensor_clock.hpp"

namespace fleetmap::tools::robot {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kSecondsPerDay = 86400.0;
}  // namespace

double NmeaFixAssembler::stamp_of(const sensors::NmeaUtcTime& time, double sensor_time_s) const {
  const double tod = time.seconds_of_day();
  const double day_start_unix_s =
      nearest_period_start_unix_s(tod, kSecondsPerDay, settings_.epoch_unix_s + sensor_time_s);
  return (day_start_unix_s - settings_.epoch_unix_s) + tod;
}

void NmeaFixAssembler::add(const sensors::NmeaMessage& message, double sensor_time_s, std::vector<GnssFix>& done) {
  if (const auto* gga = std::get_if<sensors::NmeaGga>(&message)) {
    if (gga->quality == 0 || !gga->has_position) return;
    if (gga_fix_) {
      if (std::optional<GnssFix> previous = end_burst()) done.push_back(*previous);
    }
    GnssFix f;
    f.stamp_s = stamp_of(gga->time, sensor_time_s);
    f.lat_deg = gga->lat_deg;
    f.lon_deg = gga->lon_deg;
    f.alt_m = gga->altitude_msl_m.value_or(0.0) + gga->geoid_separation_m.value_or(0.0);
    f.position_std_m = gga->hdop.value_or(1.0) * settings_.hdop_to_std_m;
    f.heading_valid = false;
    f.heading_std_rad = kPi;
    gga_fix_ = f;
  } else if (const auto* rmc = std::get_if<sensors::NmeaRmc>(&message)) {
    if (!rmc->valid || !rmc->has_position) return;
    GnssFix f;
    f.stamp_s = stamp_of(rmc->time, sensor_time_s);
    f.lat_deg = rmc->lat_deg;
    f.lon_deg = rmc->lon_deg;
    f.position_std_m = settings_.rmc_std_m;
    f.heading_valid = false;  // course over ground is not the vehicle's heading
    f.heading_std_rad = kPi;
    rmc_fix_ = f;
  } else if (const auto* heading = std::get_if<sensors::NmeaHeading>(&message)) {
    if (heading->valid) {
      // True heading (from north, clockwise) -> ENU yaw (from east, counter-clockwise), in (-pi, pi].
      heading_rad_ = std::remainder((90.0 - heading->heading_deg) * kPi / 180.0, 2.0 * kPi);
    }
  }
}

std::optional<GnssFix> NmeaFixAssembler::end_burst() {
  std::optional<GnssFix> out = gga_fix_ ? gga_fix_ : rmc_fix_;
  if (out && heading_rad_) {
    out->heading_rad = *heading_rad_;
    out->heading_valid = true;
    out->heading_std_rad = settings_.heading_std_rad;
  }
  gga_fix_.reset();
  rmc_fix_.reset();
  heading_rad_.reset();
  return out;
}

}  // namespace fleetmap::tools::robot
