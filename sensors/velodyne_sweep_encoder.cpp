#include "sensors/velodyne_sweep_encoder.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace fleetmap::sensors {

namespace {
constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

double wrap180(double deg) {
  double d = std::fmod(deg + 180.0, 360.0);
  if (d < 0.0) d += 360.0;
  return d - 180.0;
}
}  // namespace

double velodyne_azimuth_deg(const LidarPoint& p) {
  double a = std::atan2(-static_cast<double>(p.y_m), static_cast<double>(p.x_m)) * kRadToDeg;
  if (a < 0.0) a += 360.0;
  return a >= 360.0 ? 0.0 : a;
}

VelodyneSweepEncoder::VelodyneSweepEncoder(const VelodyneSweepEncoderOptions& options, double first_firing_s,
                                           double azimuth_at_first_firing_deg)
    : options_(options),
      spec_(velodyne_spec(options.model)),
      first_firing_s_(first_firing_s),
      azimuth0_deg_(azimuth_at_first_firing_deg),
      degrees_per_s_(360.0 * options.rotation_rate_hz) {
  assert(options.return_mode != VelodyneReturnMode::kDual);
  sequences_per_packet_ = kVelodyneBlocksPerPacket * spec_.sequences_per_block;
  packet_period_s_ = spec_.sequence_period_us * sequences_per_packet_ * 1e-6;
  for (int l = 0; l < spec_.lasers; ++l) {
    laser_of_ring_[spec_.ring[static_cast<std::size_t>(l)]] = l;
    laser_time_s_[static_cast<std::size_t>(l)] =
        (velodyne_firing_offset_us(spec_, 0, l, false) - velodyne_firing_offset_us(spec_, 0, 0, false)) * 1e-6;
  }
}

double VelodyneSweepEncoder::slot_time_s(std::int64_t sequence, int laser) const {
  return first_firing_s_ + static_cast<double>(sequence) * spec_.sequence_period_us * 1e-6 +
         laser_time_s_[static_cast<std::size_t>(laser)];
}

VelodyneDataPacket& VelodyneSweepEncoder::packet_at(std::int64_t index) {
  auto it = open_.find(index);
  if (it != open_.end()) return it->second;
  VelodyneDataPacket& p = open_[index];
  p.return_mode = static_cast<std::uint8_t>(options_.return_mode);
  p.product_id = spec_.product_id;
  const double first_firing = first_firing_s_ + static_cast<double>(index) * packet_period_s_;
  for (int b = 0; b < kVelodyneBlocksPerPacket; ++b) {
    const double t =
        first_firing +
        (velodyne_firing_offset_us(spec_, b, 0, false) - velodyne_firing_offset_us(spec_, 0, 0, false)) * 1e-6;
    double az = std::fmod(azimuth0_deg_ + degrees_per_s_ * (t - first_firing_s_), 360.0);
    if (az < 0.0) az += 360.0;
    p.blocks[static_cast<std::size_t>(b)].azimuth_centideg =
        static_cast<std::uint16_t>(static_cast<long>(std::lround(az * 100.0)) % 36000);
  }
  return p;
}

void VelodyneSweepEncoder::add(const LidarScan& scan, double stamp_s, std::vector<VelodyneEncodedPacket>& out) {
  std::int64_t last_packet = next_emit_;
  for (const LidarPoint& p : scan.points) {
    const double x = p.x_m, y = p.y_m, z = p.z_m;
    const double r = std::sqrt(x * x + y * y + z * z);
    const double units = std::round(r / spec_.distance_step_m);
    if (p.ring >= spec_.lasers || !std::isfinite(r) || units < 1.0 || units > 65535.0) {
      ++counters_.bad_points;
      continue;
    }
    const int laser = laser_of_ring_[p.ring];
    const double t = stamp_s + static_cast<double>(p.time_offset_s);
    // The slot near t whose decoded azimuth is the point's azimuth.
    const double azimuth_then = azimuth0_deg_ + degrees_per_s_ * (t - first_firing_s_) +
                                spec_.azimuth_offset_deg[static_cast<std::size_t>(laser)];
    const double t_slot = t + wrap180(velodyne_azimuth_deg(p) - azimuth_then) / degrees_per_s_;
    const double exact =
        (t_slot - first_firing_s_ - laser_time_s_[static_cast<std::size_t>(laser)]) / (spec_.sequence_period_us * 1e-6);
    const auto nearest = static_cast<std::int64_t>(std::llround(exact));
    // Two points between the same pair of slots (a sweep sampled a little
    // coarser than the sensor fires) take the nearest and the other one.
    VelodyneBlock* b = nullptr;
    std::size_t ci = 0;
    std::int64_t packet = -1;
    for (const std::int64_t sequence : {nearest, exact > static_cast<double>(nearest) ? nearest + 1 : nearest - 1}) {
      packet = sequence >= 0 ? sequence / sequences_per_packet_ : -1;
      if (packet < next_emit_) continue;
      const int in_packet = static_cast<int>(sequence % sequences_per_packet_);
      const int block = in_packet / spec_.sequences_per_block;
      ci = static_cast<std::size_t>((in_packet % spec_.sequences_per_block) * spec_.lasers + laser);
      VelodyneBlock& candidate = packet_at(packet).blocks[static_cast<std::size_t>(block)];
      if (candidate.distance[ci] != 0) continue;
      b = &candidate;
      break;
    }
    if (!b) {
      if (packet < next_emit_)
        ++counters_.late;
      else
        ++counters_.collisions;
      continue;
    }
    b->distance[ci] = static_cast<std::uint16_t>(units);
    b->intensity[ci] = static_cast<std::uint8_t>(std::lround(std::clamp(static_cast<double>(p.intensity), 0.0, 255.0)));
    ++counters_.points;
    if (packet > last_packet) last_packet = packet;
  }
  emit_until(last_packet, out);
}

void VelodyneSweepEncoder::flush(std::vector<VelodyneEncodedPacket>& out) {
  if (!open_.empty()) emit_until(open_.rbegin()->first + 1, out);
}

void VelodyneSweepEncoder::emit_until(std::int64_t packet_index, std::vector<VelodyneEncodedPacket>& out) {
  for (; next_emit_ < packet_index; ++next_emit_) {
    VelodyneDataPacket& p = packet_at(next_emit_);
    const double first_firing = first_firing_s_ + static_cast<double>(next_emit_) * packet_period_s_;
    VelodyneEncodedPacket e;
    e.timestamp_s = first_firing - velodyne_firing_offset_us(spec_, 0, 0, false) * 1e-6;
    // µs past the hour of the timestamp (rounded: the format's resolution).
    const double hour_s = std::floor(e.timestamp_s / 3600.0) * 3600.0;
    const auto us = static_cast<std::int64_t>(std::llround((e.timestamp_s - hour_s) * 1e6));
    p.timestamp_us = static_cast<std::uint32_t>(us % static_cast<std::int64_t>(kMicrosecondsPerHour));
    encode_velodyne_data_packet(p, e.bytes.data());
    out.push_back(e);
    open_.erase(next_emit_);
    ++counters_.packets;
  }
}

}  // namespace fleetmap::sensors
