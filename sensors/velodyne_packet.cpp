#include "sensors/velodyne_packet.hpp"

#include <algorithm>
#include <cstring>
#include <string>

namespace fleetmap::sensors {

namespace {

constexpr std::size_t kBlockBytes = 100;
constexpr std::size_t kTimestampOffset = kBlockBytes * kVelodyneBlocksPerPacket;  // 1200
constexpr std::size_t kPositionTimestampOffset = 198;
constexpr std::size_t kPositionPpsOffset = 202;
constexpr std::size_t kPositionNmeaOffset = 206;

std::uint16_t read_u16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (static_cast<unsigned>(p[1]) << 8));
}
std::uint32_t read_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
void write_u16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v & 0xff);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
void write_u32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>((v >> (8 * i)) & 0xff);
}

}  // namespace

Status decode_velodyne_data_packet(const std::uint8_t* bytes, std::size_t size, VelodyneDataPacket& out) {
  if (size != kVelodyneDataPacketBytes)
    return InvalidArgument("velodyne data packet: " + std::to_string(size) + " bytes, expected " +
                           std::to_string(kVelodyneDataPacketBytes));
  for (int b = 0; b < kVelodyneBlocksPerPacket; ++b) {
    const std::uint8_t* blk = bytes + kBlockBytes * static_cast<std::size_t>(b);
    if (blk[0] != 0xFF || blk[1] != 0xEE)
      return DataLoss("velodyne data packet: block " + std::to_string(b) + " flag is not FF EE (byte " +
                      std::to_string(kBlockBytes * static_cast<std::size_t>(b)) + ")");
    VelodyneBlock& block = out.blocks[static_cast<std::size_t>(b)];
    block.azimuth_centideg = read_u16(blk + 2);
    if (block.azimuth_centideg >= 36000)
      return DataLoss("velodyne data packet: block " + std::to_string(b) + " azimuth " +
                      std::to_string(block.azimuth_centideg) + " is not below 36000");
    for (std::size_t c = 0; c < kVelodyneChannelsPerBlock; ++c) {
      block.distance[c] = read_u16(blk + 4 + 3 * c);
      block.intensity[c] = blk[4 + 3 * c + 2];
    }
  }
  out.timestamp_us = read_u32(bytes + kTimestampOffset);
  if (out.timestamp_us >= kMicrosecondsPerHour)
    return DataLoss("velodyne data packet: timestamp " + std::to_string(out.timestamp_us) + " µs is beyond the hour");
  out.return_mode = bytes[kTimestampOffset + 4];
  out.product_id = bytes[kTimestampOffset + 5];
  if (out.return_mode == 0) out.return_mode = static_cast<std::uint8_t>(VelodyneReturnMode::kStrongest);
  if (out.return_mode < static_cast<std::uint8_t>(VelodyneReturnMode::kStrongest) ||
      out.return_mode > static_cast<std::uint8_t>(VelodyneReturnMode::kDual))
    return DataLoss("velodyne data packet: unknown return mode byte " + std::to_string(out.return_mode));
  return Status::Ok();
}

void encode_velodyne_data_packet(const VelodyneDataPacket& packet, std::uint8_t* out) {
  for (int b = 0; b < kVelodyneBlocksPerPacket; ++b) {
    std::uint8_t* blk = out + kBlockBytes * static_cast<std::size_t>(b);
    const VelodyneBlock& block = packet.blocks[static_cast<std::size_t>(b)];
    blk[0] = 0xFF;
    blk[1] = 0xEE;
    write_u16(blk + 2, block.azimuth_centideg);
    for (std::size_t c = 0; c < kVelodyneChannelsPerBlock; ++c) {
      write_u16(blk + 4 + 3 * c, block.distance[c]);
      blk[4 + 3 * c + 2] = block.intensity[c];
    }
  }
  write_u32(out + kTimestampOffset, packet.timestamp_us);
  out[kTimestampOffset + 4] = packet.return_mode;
  out[kTimestampOffset + 5] = packet.product_id;
}

Status decode_velodyne_position_packet(const std::uint8_t* bytes, std::size_t size, VelodynePositionPacket& out) {
  if (size != kVelodynePositionPacketBytes)
    return InvalidArgument("velodyne position packet: " + std::to_string(size) + " bytes, expected " +
                           std::to_string(kVelodynePositionPacketBytes));
  out.timestamp_us = read_u32(bytes + kPositionTimestampOffset);
  if (out.timestamp_us >= kMicrosecondsPerHour)
    return DataLoss("velodyne position packet: timestamp " + std::to_string(out.timestamp_us) +
                    " µs is beyond the hour");
  out.pps_status = bytes[kPositionPpsOffset];
  const char* text = reinterpret_cast<const char*>(bytes + kPositionNmeaOffset);
  const std::size_t room = kVelodynePositionPacketBytes - kPositionNmeaOffset;
  const void* nul = std::memchr(text, 0, room);
  out.nmea = std::string_view(text, nul ? static_cast<std::size_t>(static_cast<const char*>(nul) - text) : room);
  return Status::Ok();
}

void encode_velodyne_position_packet(std::uint32_t timestamp_us, std::uint8_t pps_status, std::string_view nmea,
                                     std::uint8_t* out) {
  std::memset(out, 0, kVelodynePositionPacketBytes);
  write_u32(out + kPositionTimestampOffset, timestamp_us);
  out[kPositionPpsOffset] = pps_status;
  const std::size_t n = std::min(nmea.size(), kVelodynePositionPacketBytes - kPositionNmeaOffset - 1);
  std::memcpy(out + kPositionNmeaOffset, nmea.data(), n);
}

}  // namespace fleetmap::sensors
