// Lidar sweeps -> Velodyne data packets, the inverse of
// VelodyneSweepDecoder, for tests and for replaying a dataset as a sensor.
//
// The encoder runs a sensor at a constant rotation rate: firing slots follow
// the model's timing table from `first_firing_s`, and each block's azimuth is
// the rotation's azimuth at the block's first firing (rounded to 0.01 deg).
// Each point goes to the slot of its laser (from its ring) whose decoded
// azimuth is nearest the point's own azimuth, near the point's time; its
// distance is its range in the model's distance units. A sweep measured with
// the same timing (slot times, azimuth advancing with each firing) therefore
// decodes back to the same points within the format's resolution: half a
// distance unit in range, 0.005 deg plus the interpolation's rounding in
// azimuth, 0.5 µs in time. Other sweeps (a simulator's fixed columns) keep
// their azimuth within half a slot (a point whose nearest slot is taken goes
// to the other neighbour, within one slot) and take the slot's time.
//
// Single-return packets only. Thread safety: one thread at a time.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "sensors/velodyne_model.hpp"
#include "sensors/velodyne_packet.hpp"
#include "storage/status.hpp"

namespace fleetmap::sensors {

struct VelodyneSweepEncoderOptions {
  VelodyneModel model = VelodyneModel::kVlp16;
  VelodyneReturnMode return_mode = VelodyneReturnMode::kStrongest;  // the byte written; not kDual
  double rotation_rate_hz = 10.0;
};

struct VelodyneEncodedPacket {
  double timestamp_s = 0.0;  // absolute time the packet's timestamp stands for
  std::array<std::uint8_t, kVelodyneDataPacketBytes> bytes{};
};

struct VelodyneEncodeCounters {
  std::uint64_t points = 0;      // written into a slot
  std::uint64_t collisions = 0;  // its two nearest slots already taken: dropped
  std::uint64_t late = 0;        // for a packet already emitted, or before the first firing: dropped
  std::uint64_t bad_points = 0;  // ring beyond the model, range 0 or beyond 16 bits, non-finite: dropped
  std::uint64_t packets = 0;
};

// A point's Velodyne azimuth (clockwise from forward), degrees in [0, 360).
double velodyne_azimuth_deg(const LidarPoint& p);

class VelodyneSweepEncoder {
 public:
  // Times are absolute seconds in a clock whose hours start at multiples of
  // 3600 s (Unix time): packet timestamps are µs past that hour.
  VelodyneSweepEncoder(const VelodyneSweepEncoderOptions& options, double first_firing_s,
                       double azimuth_at_first_firing_deg);

  // Adds the points of `scan`, whose stamp is `stamp_s` in absolute time;
  // packets wholly before the scan's last point are appended to `out`.
  void add(const LidarScan& scan, double stamp_s, std::vector<VelodyneEncodedPacket>& out);
  // Emits every open packet.
  void flush(std::vector<VelodyneEncodedPacket>& out);

  const VelodyneEncodeCounters& counters() const { return counters_; }
  // Absolute firing time and decoded azimuth (deg, unwrapped) of a slot.
  double slot_time_s(std::int64_t sequence, int laser) const;

 private:
  void emit_until(std::int64_t packet_index, std::vector<VelodyneEncodedPacket>& out);
  VelodyneDataPacket& packet_at(std::int64_t index);

  VelodyneSweepEncoderOptions options_;
  const VelodyneModelSpec& spec_;
  double first_firing_s_;
  double azimuth0_deg_;
  double degrees_per_s_;
  double packet_period_s_;
  int sequences_per_packet_;
  std::array<int, 32> laser_of_ring_{};
  std::array<double, 32> laser_time_s_{};  // firing offset of each laser within its sequence
  std::map<std::int64_t, VelodyneDataPacket> open_;
  std::int64_t next_emit_ = 0;
  VelodyneEncodeCounters counters_;
};

}  // namespace fleetmap::sensors
