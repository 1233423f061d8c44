// Velodyne UDP payloads, byte-exact both ways: the 1206-byte data packet
// (port 2368) and the 512-byte position packet (port 8308).
//
// Data packet (VLP-16 manual §9.3.2, same layout for VLP-32C and HDL-32E):
// 12 blocks of 100 bytes (flag FF EE, azimuth u16 in 0.01 deg, 32 x
// {distance u16, intensity u8}), then a u32 timestamp in µs past the top of
// the hour, the return-mode byte and the product-ID byte. Little-endian.
// Position packet (§9.3.3): u32 timestamp at payload offset 198, the PPS
// status at 202, the NMEA sentence (GPRMC) from 206, NUL padded.
//
// Decoding allocates nothing; errors say which byte is wrong.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "sensors/velodyne_model.hpp"
#include "storage/status.hpp"

namespace fleetmap::sensors {

inline constexpr std::size_t kVelodyneDataPacketBytes = 1206;
inline constexpr std::size_t kVelodynePositionPacketBytes = 512;
inline constexpr std::uint16_t kVelodyneDefaultDataPort = 2368;
inline constexpr std::uint16_t kVelodyneDefaultPositionPort = 8308;
inline constexpr std::uint32_t kMicrosecondsPerHour = 3600u * 1000000u;

struct VelodyneBlock {
  std::uint16_t azimuth_centideg = 0;                               // [0, 36000)
  std::array<std::uint16_t, kVelodyneChannelsPerBlock> distance{};  // model's distance units, 0 = no return
  std::array<std::uint8_t, kVelodyneChannelsPerBlock> intensity{};
};

struct VelodyneDataPacket {
  std::array<VelodyneBlock, kVelodyneBlocksPerPacket> blocks{};
  std::uint32_t timestamp_us = 0;  // past the top of the hour, [0, 3.6e9)
  std::uint8_t return_mode = static_cast<std::uint8_t>(VelodyneReturnMode::kStrongest);
  std::uint8_t product_id = 0;
};

struct VelodynePositionPacket {
  std::uint32_t timestamp_us = 0;
  std::uint8_t pps_status = 0;  // 0 none, 1 synchronizing, 2 locked, 3 error
  std::string_view nmea;        // into the decoded bytes: up to the first NUL, at most 306 bytes
};

// kInvalidArgument for a wrong size, kDataLoss for a bad block flag, an
// azimuth >= 36000, a timestamp beyond the hour or an unknown return mode.
// A return-mode byte of 0 (HDL-32E firmware before factory bytes) reads as
// strongest. The product ID is not checked here (the caller knows the model).
Status decode_velodyne_data_packet(const std::uint8_t* bytes, std::size_t size, VelodyneDataPacket& out);
// Writes exactly kVelodyneDataPacketBytes.
void encode_velodyne_data_packet(const VelodyneDataPacket& packet, std::uint8_t* out);

// kInvalidArgument for a wrong size; kDataLoss for a timestamp beyond the hour.
Status decode_velodyne_position_packet(const std::uint8_t* bytes, std::size_t size, VelodynePositionPacket& out);
// Writes exactly kVelodynePositionPacketBytes; an NMEA text longer than the
// payload allows is cut (callers pass one sentence).
void encode_velodyne_position_packet(std::uint32_t timestamp_us, std::uint8_t pps_status, std::string_view nmea,
                                     std::uint8_t* out);

}  // namespace fleetmap::sensors
