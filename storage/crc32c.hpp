// CRC-32C (Castagnoli polynomial 0x1EDC6F41, reflected 0x82F63B78), the
// checksum of iSCSI, ext4 and LevelDB/RocksDB blocks. Chosen over zlib's
// CRC-32 for its better Hamming distance on message sizes up to a few KB,
// which is what tile headers are (Castagnoli, Braeuer, Herrmann 1993).
#pragma once

#include <cstdint>
#include <string_view>

namespace fleetmap {

// `crc` is the value of the previous chunk (0 to start), so a message can be
// checksummed in pieces: crc32c(b, crc32c(a)) == crc32c(a + b).
std::uint32_t crc32c(std::string_view bytes, std::uint32_t crc = 0);

// The same with lookup tables ("slicing-by-8") whatever the CPU: what
// crc32c runs without SSE4.2, and its reference in tests.
std::uint32_t crc32c_by_table(std::string_view bytes, std::uint32_t crc = 0);

}  // namespace fleetmap
