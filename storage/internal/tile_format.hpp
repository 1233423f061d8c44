// The tile blob's format constants and byte-level primitives (the layout is
// in storage/tile_codec.hpp), shared by its encoder (storage/tile_encoder.cpp)
// and decoder (storage/tile_decoder.cpp) so each is written once.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "storage/tile_codec.hpp"

namespace fleetmap::tile_format {

constexpr char kMagic[8] = {'F', 'M', 'T', 'I', 'L', 'E', '\0', '\1'};

enum Flags : std::uint16_t {
  kHasIntensity = 1u << 0,
  kIntegerIntensity = 1u << 1,  // delta/zigzag varints of integers in [0, 65535]
  kPaletteIntensity = 1u << 2,  // <= 256 distinct floats: a palette plus one index byte per point
  kHasViewpoints = 1u << 3,     // a fifth stream: where the tile was seen from
  kViewpointBeams = 1u << 4,    // ...with each sensor's beam count
};
constexpr std::uint16_t kKnownFlags =
    kHasIntensity | kIntegerIntensity | kPaletteIntensity | kHasViewpoints | kViewpointBeams;
constexpr std::size_t kMaxPaletteSize = 256;

// Header field offsets (see the layout in tile_codec.hpp).
constexpr std::size_t kOffVersion = 8;
constexpr std::size_t kOffFlags = 10;
constexpr std::size_t kOffIx = 12;
constexpr std::size_t kOffIy = 16;
constexpr std::size_t kOffCount = 20;
constexpr std::size_t kOffQuant = 24;
constexpr std::size_t kOffPayloadBytes = 32;
constexpr std::size_t kOffRawBytes = 36;
constexpr std::size_t kOffPayloadCrc = 40;
constexpr std::size_t kOffHeaderCrc = 44;
static_assert(kOffHeaderCrc + 4 == kTileHeaderBytes, "header layout");

constexpr std::size_t kStreamCount = 4;  // x, y, z, intensity (+ viewpoints when flagged)
constexpr std::size_t kStreamTableBytes = 4 * kStreamCount;
constexpr std::size_t kViewpointBytes = 20;
constexpr std::size_t kViewpointBeamBytes = 24;  // with kViewpointBeams
// Worst cases per point: a delta of two int32 values spans 2^32, zigzag 2^33,
// i.e. 5 varint bytes; an integer intensity delta in [-65535, 65535] zigzags
// below 2^17, i.e. 3 bytes; a float intensity is 4 bytes; a palette costs one
// byte per point plus at most 1 + 4 * 256 bytes for the palette itself.
constexpr std::uint64_t kMaxAxisBytesPerPoint = 5;
constexpr std::uint64_t kMaxIntensityBytesPerPoint = 4;
constexpr std::uint64_t kMaxRawBytesPerPoint = 3 * kMaxAxisBytesPerPoint + kMaxIntensityBytesPerPoint;

constexpr double kMaxQuantized = static_cast<double>(std::numeric_limits<std::int32_t>::max());

// --- little-endian byte access (no alignment or host-endianness assumptions) ---

inline void put_u16(char* p, std::uint16_t v) {
  p[0] = static_cast<char>(v & 0xFF);
  p[1] = static_cast<char>(v >> 8);
}
inline void put_u32(char* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<char>((v >> (8 * i)) & 0xFF);
}
inline void put_u64(char* p, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<char>((v >> (8 * i)) & 0xFF);
}
inline std::uint16_t get_u16(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return static_cast<std::uint16_t>(u[0] | (u[1] << 8));
}
inline std::uint32_t get_u32(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return static_cast<std::uint32_t>(u[0]) | static_cast<std::uint32_t>(u[1]) << 8 |
         static_cast<std::uint32_t>(u[2]) << 16 | static_cast<std::uint32_t>(u[3]) << 24;
}
inline std::uint64_t get_u64(const char* p) {
  return static_cast<std::uint64_t>(get_u32(p)) | static_cast<std::uint64_t>(get_u32(p + 4)) << 32;
}

// --- zigzag + LEB128 varints (Protocol Buffers' encoding of signed integers) ---

inline std::uint64_t zigzag(std::int64_t v) {
  return (static_cast<std::uint64_t>(v) << 1) ^ static_cast<std::uint64_t>(v >> 63);
}
inline std::int64_t unzigzag(std::uint64_t u) {
  return static_cast<std::int64_t>(u >> 1) ^ -static_cast<std::int64_t>(u & 1);
}

enum class IntensityMode { kNone, kInteger, kPalette, kFloatPlanes };

inline bool quantization_in_range(double q) {
  return std::isfinite(q) && q >= kMinQuantizationM && q <= kMaxQuantizationM;
}

}  // namespace fleetmap::tile_format
