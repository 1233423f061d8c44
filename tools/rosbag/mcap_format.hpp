// Constants of the MCAP container format, version 0 (https://mcap.dev/spec):
// <magic><Header><data records...><DataEnd>[<summary records>]
// [<summary offset records>]<Footer><magic>. Every record is an opcode (u8),
// a content length (u64) and the content; integers little-endian, strings
// and maps prefixed by a u32 byte length, chunk records by a u64.
#pragma once

#include <cstdint>
#include <string_view>

namespace fleetmap::rosbag::mcap {

inline constexpr std::string_view kMagic{"\x89MCAP0\r\n", 8};

enum Opcode : std::uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kAttachment = 0x09,
  kMetadata = 0x0A,
  kDataEnd = 0x0B,
  kAttachmentIndex = 0x0C,
  kMetadataIndex = 0x0D,
  kStatistics = 0x0E,
  kSummaryOffset = 0x0F,
};

// Opcode byte + u64 content length.
inline constexpr std::uint64_t kRecordPrefixBytes = 9;

}  // namespace fleetmap::rosbag::mcap
