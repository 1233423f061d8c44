// The three Velodyne models fleetmap decodes, as data: per laser channel its
// elevation, azimuth offset and ring, and the firing timing table that gives
// every data point its exact time from the packet timestamp.
//
// Sources (manufacturer's user manuals):
//  - VLP-16 User Manual 63-9243 Rev D, §9.4 "Discreet Point Timing
//    Calculation" (16 lasers fired every 2.304 µs, a firing sequence and
//    recharge every 55.296 µs, two sequences per data block) and Table 9-1
//    (elevations by laser ID, -15..+15 deg interleaved).
//  - VLP-32C User Manual 63-9325 Rev C, §9.4 (32 lasers fired in pairs every
//    2.304 µs, one 55.296 µs sequence per block), Table 9-5 (elevations) and
//    Table 9-6 (azimuth offsets of +-1.4 and +-4.2 deg by laser); distances in
//    4 mm units (§9.3.1.3).
//  - HDL-32E User's Manual, "Laser Firing Sequence" (elevations by DSR #,
//    -30.67..+10.67 deg interleaved) and Appendix E: firing time =
//    timestamp - 542.592 + 46.08 * block + 1.152 * DSR µs, i.e. the timestamp
//    is the packet's last firing.
// Factory bytes (return mode at 0x04DE, product ID at 0x04DF of the frame):
// VLP-16 manual Table 9-2.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

namespace fleetmap::sensors {

enum class VelodyneModel : std::uint8_t { kVlp16, kVlp32c, kHdl32e };

// The data packet's return-mode factory byte.
enum class VelodyneReturnMode : std::uint8_t { kStrongest = 0x37, kLast = 0x38, kDual = 0x39 };

inline constexpr int kVelodyneBlocksPerPacket = 12;
inline constexpr int kVelodyneChannelsPerBlock = 32;

struct VelodyneModelSpec {
  VelodyneModel model = VelodyneModel::kVlp16;
  const char* name = "";
  std::uint8_t product_id = 0;
  int lasers = 16;                              // distinct laser channels
  int sequences_per_block = 2;                  // VLP-16 packs two 16-laser sequences into a 32-channel block
  double distance_step_m = 0.002;               // unit of the 16-bit distance
  double sequence_period_us = 55.296;           // one firing sequence including recharge
  double firing_interval_us = 2.304;            // between consecutive firings in a sequence
  int lasers_per_firing = 1;                    // VLP-32C fires lasers in pairs
  std::array<double, 32> elevation_deg{};       // by laser ID
  std::array<double, 32> azimuth_offset_deg{};  // by laser ID, added to the precise azimuth (VLP-32C)
  std::array<std::uint16_t, 32> ring{};         // by laser ID: rank of its elevation, 0 = lowest

  // Duration one data block covers in single-return mode.
  double block_period_us() const { return sequence_period_us * sequences_per_block; }
  // The ring model's elevations, ascending (ring order).
  std::vector<double> ring_elevations_deg() const;
};

const VelodyneModelSpec& velodyne_spec(VelodyneModel model);
// "VLP-16", "VLP-32C", "HDL-32E" (case-insensitive); nullopt otherwise.
std::optional<VelodyneModel> velodyne_model_from_name(std::string_view name);
std::optional<VelodyneModel> velodyne_model_from_product_id(std::uint8_t product_id);

// Firing time of (block, channel) after the packet timestamp, µs, from the
// manuals' tables; in dual-return mode blocks 2k and 2k+1 are one firing.
double velodyne_firing_offset_us(const VelodyneModelSpec& spec, int block, int channel, bool dual);
// The laser ID that fires in `channel` of a block (VLP-16: channel % 16).
inline int velodyne_laser_of_channel(const VelodyneModelSpec& spec, int channel) { return channel % spec.lasers; }

}  // namespace fleetmap::sensors
