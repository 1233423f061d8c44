#include "sensors/sensor_datagram.hpp"

#include <cmath>
#include <cstring>

namespace fleetmap::sensors {

namespace {

void put_f64(std::uint8_t* p, double v) {
  std::uint64_t u;
  std::memcpy(&u, &v, 8);
  for (int i = 0; i < 8; ++i) p[i] = static_cast<std::uint8_t>((u >> (8 * i)) & 0xff);
}
double get_f64(const std::uint8_t* p) {
  std::uint64_t u = 0;
  for (int i = 0; i < 8; ++i) u |= static_cast<std::uint64_t>(p[i]) << (8 * i);
  double v;
  std::memcpy(&v, &u, 8);
  return v;
}
void put_header(std::uint8_t* out, std::uint8_t kind, double stamp_s) {
  std::memcpy(out, "FMSD", 4);
  out[4] = 1;
  out[5] = kind;
  out[6] = out[7] = 0;
  put_f64(out + 8, stamp_s);
}

}  // namespace

void encode_imu_datagram(const ImuSample& m, std::uint8_t* out) {
  put_header(out, 1, m.stamp_s);
  for (int i = 0; i < 3; ++i) {
    put_f64(out + 16 + 8 * i, m.angular_velocity_radps[i]);
    put_f64(out + 40 + 8 * i, m.linear_acceleration_mps2[i]);
  }
}

void encode_wheel_datagram(const WheelSpeed& m, std::uint8_t* out) {
  put_header(out, 2, m.stamp_s);
  put_f64(out + 16, m.speed_mps);
}

Result<SensorDatagram> decode_sensor_datagram(const std::uint8_t* b, std::size_t size) {
  if (size < 16) return InvalidArgument("sensor datagram: " + std::to_string(size) + " bytes is too short");
  if (std::memcmp(b, "FMSD", 4) != 0) return InvalidArgument("sensor datagram: bad magic");
  if (b[4] != 1) return InvalidArgument("sensor datagram: unknown version " + std::to_string(b[4]));
  const double stamp = get_f64(b + 8);
  if (!std::isfinite(stamp)) return InvalidArgument("sensor datagram: stamp is not finite");
  if (b[5] == 1) {
    if (size != kImuDatagramBytes)
      return InvalidArgument("sensor datagram: IMU datagram of " + std::to_string(size) + " bytes");
    ImuSample m;
    m.stamp_s = stamp;
    for (int i = 0; i < 3; ++i) {
      m.angular_velocity_radps[i] = get_f64(b + 16 + 8 * i);
      m.linear_acceleration_mps2[i] = get_f64(b + 40 + 8 * i);
    }
    if (!m.angular_velocity_radps.allFinite() || !m.linear_acceleration_mps2.allFinite())
      return InvalidArgument("sensor datagram: IMU values are not finite");
    return SensorDatagram(m);
  }
  if (b[5] == 2) {
    if (size != kWheelDatagramBytes)
      return InvalidArgument("sensor datagram: wheel datagram of " + std::to_string(size) + " bytes");
    WheelSpeed m;
    m.stamp_s = stamp;
    m.speed_mps = get_f64(b + 16);
    if (!std::isfinite(m.speed_mps)) return InvalidArgument("sensor datagram: wheel speed is not finite");
    return SensorDatagram(m);
  }
  return InvalidArgument("sensor datagram: unknown kind " + std::to_string(b[5]));
}

}  // namespace fleetmap::sensors
