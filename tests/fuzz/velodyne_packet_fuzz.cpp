// Fuzz target: Velodyne packets as a live driver or import-pcap meets them
// (sensors/velodyne_packet.hpp, velodyne_sweep_decoder.hpp). The input is
// tried as a data packet, as a position packet (and its NMEA text), and -
// with every block flag fixed up so mutations reach the decoder - as a run
// of data packets through every model and return selection. Decoded points
// must have a ring the model has, finite coordinates within the distance
// field's reach and a non-negative time offset; a decoded packet must
// re-encode to the same bytes.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string_view>
#include <vector>

#include "sensors/nmea.hpp"
#include "sensors/velodyne_packet.hpp"
#include "sensors/velodyne_sweep_decoder.hpp"

namespace {

using namespace fleetmap::sensors;

void check_sweeps(const std::vector<fleetmap::LidarScan>& sweeps, const VelodyneModelSpec& spec) {
  const float reach = static_cast<float>(spec.distance_step_m * 65535.0 * 1.001);
  for (const fleetmap::LidarScan& s : sweeps) {
    for (const fleetmap::LidarPoint& p : s.points) {
      if (p.ring >= spec.lasers) std::abort();
      if (!std::isfinite(p.x_m) || !std::isfinite(p.y_m) || !std::isfinite(p.z_m)) std::abort();
      if (std::abs(p.x_m) > reach || std::abs(p.y_m) > reach || std::abs(p.z_m) > reach) std::abort();
      if (!(p.time_offset_s >= 0.0f)) std::abort();
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  VelodyneDataPacket packet;
  if (decode_velodyne_data_packet(data, size, packet).ok()) {
    std::uint8_t again[kVelodyneDataPacketBytes];
    encode_velodyne_data_packet(packet, again);
    // A return-mode byte of 0 reads as strongest: the one byte allowed to differ.
    if (std::memcmp(again, data, 1204) != 0 || std::memcmp(again + 1205, data + 1205, 1) != 0) std::abort();
  }
  VelodynePositionPacket position;
  if (decode_velodyne_position_packet(data, size, position).ok()) {
    if (position.nmea.size() > kVelodynePositionPacketBytes) std::abort();
    (void)parse_nmea_sentence(position.nmea);
  }

  // Packets cut from the input, flags fixed, fed to each model's decoder.
  std::vector<std::uint8_t> bytes(data, data + size);
  const std::size_t packets = bytes.size() / kVelodyneDataPacketBytes;
  for (VelodyneModel model : {VelodyneModel::kVlp16, VelodyneModel::kVlp32c, VelodyneModel::kHdl32e}) {
    for (VelodyneReturnSelection sel :
         {VelodyneReturnSelection::kAuto, VelodyneReturnSelection::kDual, VelodyneReturnSelection::kLast}) {
      VelodyneSweepDecoderOptions options;
      options.model = model;
      options.returns = sel;
      options.cut_azimuth_deg = size > 0 ? data[0] * 1.4 : 0.0;
      VelodyneSweepDecoder decoder(options);
      std::vector<fleetmap::LidarScan> sweeps;
      for (std::size_t k = 0; k < packets && k < 8; ++k) {
        std::uint8_t* p = bytes.data() + k * kVelodyneDataPacketBytes;
        for (int b = 0; b < kVelodyneBlocksPerPacket; ++b) {
          p[100 * b] = 0xFF;
          p[100 * b + 1] = 0xEE;
        }
        if (!decode_velodyne_data_packet(p, kVelodyneDataPacketBytes, packet).ok()) continue;
        (void)decoder.add(packet, static_cast<double>(k), sweeps);
      }
      fleetmap::LidarScan last;
      if (decoder.flush(last)) sweeps.push_back(last);
      check_sweeps(sweeps, velodyne_spec(model));
    }
  }
  return 0;
}
