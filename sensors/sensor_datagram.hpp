// fleetmap's small UDP datagram for IMU samples and wheel speeds, as
// `fleetmap play` sends them and a robot-side receiver reads them. Sensors
// that have no standard wire format of their own (a Velodyne has its
// packets, a GNSS receiver NMEA) get this one:
//
//   offset type  field
//   0      char4 "FMSD"
//   4      u8    version (1)
//   5      u8    kind: 1 = IMU, 2 = wheel
//   6      u16   reserved (0)
//   8      f64   stamp_s (the recording's time base)
//   IMU (64 bytes):   16 f64 x 3 angular velocity rad/s, 40 f64 x 3 specific force m/s^2 (IMU frame)
//   wheel (24 bytes): 16 f64 forward speed m/s
// Little-endian. Anything else (size, magic, version, kind, non-finite
// values) is refused.
#pragma once

#include <cstddef>
#include <cstdint>
#include <variant>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap::sensors {

inline constexpr std::size_t kImuDatagramBytes = 64;
inline constexpr std::size_t kWheelDatagramBytes = 24;

// Writes kImuDatagramBytes / kWheelDatagramBytes into `out`.
void encode_imu_datagram(const ImuSample& m, std::uint8_t* out);
void encode_wheel_datagram(const WheelSpeed& m, std::uint8_t* out);

using SensorDatagram = std::variant<ImuSample, WheelSpeed>;
// kInvalidArgument naming what is wrong.
Result<SensorDatagram> decode_sensor_datagram(const std::uint8_t* bytes, std::size_t size);

}  // namespace fleetmap::sensors
