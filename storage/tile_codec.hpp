// The tile blob: fleetmap's versioned binary encoding of one tile.
//
// Layout (all integers little-endian):
//   header  magic "FMTILE\\0\\1"(8) | format_version u16 | flags u16 |
//           ix i32 | iy i32 | point_count u32 | quantization_m f64 |
//           payload_bytes u32 (compressed) | raw_bytes u32 (uncompressed) |
//           payload_crc32c u32 | header_crc32c u32
//   payload zstd frame of the quantized points (1 mm default, relative to the
//           tile origin), plus intensity when flags say so.
// Decoding verifies magic, version, sizes against hard limits, both checksums
// and the decompressed size before touching a point, so a truncated,
// bit-flipped or oversized blob is a kDataLoss / kInvalidArgument, never a crash.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"

namespace fleetmap {

struct TileCodecOptions {
  double quantization_m = 0.001;
  int zstd_level = 3;
  // Points are relative to the tile origin; this bounds |x|, |y|, |z| in
  // metres so that quantized values fit the encoding (refused beyond).
  double max_abs_coordinate_m = 2.0e6 * 0.001;  // recomputed from quantization by the encoder
};

// Hard limits, enforced on encode and on decode.
inline constexpr std::uint32_t kMaxTilePoints = 50'000'000;

struct TileBlobHeader {
  std::uint16_t format_version = 0;
  TileKey key;
  std::uint32_t point_count = 0;
  double quantization_m = 0.0;
  bool has_intensity = false;
};

Result<std::string> encode_tile(const TileCloud& cloud, const TileCodecOptions& options = {});
Result<TileCloud> decode_tile(std::string_view blob);
// Header only (checked), without decompressing the points.
Result<TileBlobHeader> peek_tile_header(std::string_view blob);

// Lowercase hex SHA-256 of arbitrary bytes: the content hash / ETag of a blob.
std::string sha256_hex(std::string_view bytes);

}  // namespace fleetmap
