// Velodyne data packets -> lidar sweeps (localizer/sensor_data.hpp).
//
// Every data point gets its exact firing time from the packet timestamp and
// the model's timing table (sensors/velodyne_model.hpp), its ring from its
// laser, and its precise azimuth: the block's azimuth plus the rotation since
// the block's first firing, interpolated with the gap to the next firing
// block (VLP-16 manual §9.5, VLP-32C manual §9.5), plus the laser's fixed
// azimuth offset (VLP-32C). Velodyne azimuths turn clockwise from the
// sensor's forward axis; points come out in the lidar frame of
// localizer/sensor_data.hpp (x forward, y left, z up):
//   x = r cos(el) cos(az),  y = -r cos(el) sin(az),  z = r sin(el).
// The optical centre offsets of the data sheets' drawings (a few mm to
// 1-2 cm vertically) are not applied: rays start at the sensor origin.
//
// A sweep starts at the first firing block whose azimuth reaches the cut
// azimuth; its stamp is its first point's time. Dual-return packets carry the
// last return in even blocks and the strongest in odd ones; when the last
// return is also the strongest the odd block holds the second strongest
// (VLP-16 manual §9.3.2), so "strongest" takes the brighter of the pair.
//
// Thread safety: one thread at a time per instance.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "sensors/velodyne_model.hpp"
#include "sensors/velodyne_packet.hpp"
#include "storage/status.hpp"

namespace fleetmap::sensors {

enum class VelodyneReturnSelection { kAuto, kStrongest, kLast, kDual };

struct VelodyneSweepDecoderOptions {
  VelodyneModel model = VelodyneModel::kVlp16;
  double cut_azimuth_deg = 0.0;  // Velodyne azimuth, [0, 360)
  // kAuto: single-return packets as they are, dual-return ones as strongest.
  VelodyneReturnSelection returns = VelodyneReturnSelection::kAuto;
  double min_range_m = 0.0;  // returns closer are dropped (distance 0 is always "no return")
  double max_range_m = 250.0;
  // A sweep that has not reached the cut azimuth after this long (a stopped
  // motor, a capture of a sector) is cut anyway, so memory stays bounded.
  double max_sweep_duration_s = 1.0;
  // Packets whose product ID names another model are decoded as `model`
  // (and counted) rather than refused: the operator named the sensor, and
  // early VLP-16 firmware reports the HDL-32E's ID 0x21.
  bool model_overrides_product_id = false;
};

struct VelodyneDecodeCounters {
  std::uint64_t packets = 0;
  std::uint64_t points = 0;
  std::uint64_t no_return = 0;          // distance 0
  std::uint64_t out_of_range = 0;       // outside [min_range_m, max_range_m]
  std::uint64_t dual_duplicates = 0;    // second block of a dual pair repeating the first
  std::uint64_t reordered_packets = 0;  // not later than the previous packet: dropped
  std::uint64_t sweeps = 0;
  std::uint64_t forced_cuts = 0;
  std::uint64_t other_product_id = 0;  // decoded as the given model (model_overrides_product_id)
};

class VelodyneSweepDecoder {
 public:
  explicit VelodyneSweepDecoder(const VelodyneSweepDecoderOptions& options);

  // `hour_start_s`: output time of timestamp 0 of the packet's hour. Sweeps
  // completed by this packet are appended to `completed`.
  // kInvalidArgument when the packet's product ID names another model;
  // kFailedPrecondition when the asked return is not in the packet.
  Status add(const VelodyneDataPacket& packet, double hour_start_s, std::vector<LidarScan>& completed);
  // Moves the unfinished last sweep out; false when it has no points.
  bool flush(LidarScan& out);

  const VelodyneDecodeCounters& counters() const { return counters_; }
  // Turns per second over everything decoded (azimuth travelled between
  // consecutive firing blocks over their time); 0 before two blocks.
  double mean_rotation_rate_hz() const {
    return rotation_time_s_ > 0.0 ? rotation_deg_ / 360.0 / rotation_time_s_ : 0.0;
  }
  const VelodyneModelSpec& spec() const { return spec_; }

 private:
  void add_point(double t_s, double azimuth_deg, int channel, std::uint16_t distance, std::uint8_t intensity);
  void close_sweep(std::vector<LidarScan>& completed);

  VelodyneSweepDecoderOptions options_;
  const VelodyneModelSpec& spec_;
  VelodyneDecodeCounters counters_;
  double cos_el_[32] = {}, sin_el_[32] = {};
  double last_packet_time_s_ = -1e300;
  int previous_block_azimuth_ = -1;  // centidegrees, -1 before the first block
  double previous_block_time_s_ = 0.0;
  double rotation_deg_ = 0.0, rotation_time_s_ = 0.0;
  LidarScan current_;
  bool current_started_ = false;
};

}  // namespace fleetmap::sensors
