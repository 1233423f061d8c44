// The tile blob: fleetmap's versioned binary encoding of one tile.
//
// Layout (all integers little-endian), format version 1:
//   header (48 bytes)
//     magic "FMTILE\0\1" (8) | format_version u16 | flags u16 |
//     ix i32 | iy i32 | point_count u32 | quantization_m f64 |
//     payload_bytes u32 (compressed) | raw_bytes u32 (uncompressed) |
//     payload_crc32c u32 | header_crc32c u32 (over the 44 bytes before it)
//   payload: one zstd frame of raw_bytes bytes:
//     4 x u32 stream lengths (x, y, z, intensity) then the four streams.
//     x, y, z: points quantized to integers q = round(v / quantization_m)
//       relative to the tile origin, in int32 range (refused beyond, never
//       wrapped). Points are sorted along a Morton (Z-order) curve of their
//       quantized cell so that neighbours in the stream are neighbours in
//       space; each axis is then delta coded, zigzag mapped and written as
//       LEB128 varints. Small deltas -> one or two bytes per axis before zstd
//       even starts (the idea behind LASzip's and Draco's sequential coders).
//     intensity (flag bit 0): always lossless, in the first mode that fits:
//       integer (bit 1): every value an integer in [0, 65535] (8/16-bit
//         sensor counts): delta/zigzag varints;
//       palette (bit 2): at most 256 distinct values (e.g. KITTI reflectance
//         in 0.01 steps): the sorted values, then one index byte per point;
//       else the float32 bit patterns split into four byte planes (planes of
//         similar exponent bytes compress far better than interleaved floats).
//     viewpoints (flag bit 3, when TileCloud::viewpoints is not empty): a
//       fifth stream length in the table and a fifth stream of 20 bytes a
//       viewpoint, in the given (path) order: x, y, z as i32 quantized like
//       the points, max_range_m as a float32, then min and max elevation as
//       i16 hundredths of a degree; with flag bit 4 (some viewpoint knows its
//       sensor's beam count) 24 bytes: then the beam count as u16 and a
//       reserved u16 that must be 0.
//
// Point order is not preserved unless TileCodecOptions::preserve_order is set
// (a map tile is a set; sorting is what makes it small).
//
// Decoding verifies magic, version, flags, both checksums, sizes against hard
// limits and the raw size against the point count (no decompression bombs)
// before touching a point, and bounds-checks every read of the streams. A
// truncated, bit-flipped, oversized or malformed blob is a kDataLoss (corrupt
// bytes) or kInvalidArgument (not a tile / unsupported), never a crash.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "storage/sha256.hpp"
#include "storage/status.hpp"
#include "storage/tile_cloud.hpp"

namespace fleetmap {

struct TileCodecOptions {
  // Quantization step of x, y, z, in metres; within [kMinQuantizationM, kMaxQuantizationM].
  // Points must satisfy |v| / quantization_m <= 2^31 - 1 (2147 km at 1 mm).
  double quantization_m = 0.001;
  int zstd_level = 3;           // 1 (fast) .. 19 (small); 3 is zstd's own default
  bool preserve_order = false;  // true: keep the input order (costs ~30% size)
};

// Hard limits, enforced on encode and on decode.
inline constexpr std::uint32_t kMaxTilePoints = 50'000'000;
inline constexpr double kMinQuantizationM = 1e-6;
inline constexpr double kMaxQuantizationM = 1.0;
inline constexpr std::uint16_t kTileFormatVersion = 1;
inline constexpr std::size_t kTileHeaderBytes = 48;
// Where the tile was seen from is a summary, not a log: a few hundred
// viewpoints spread along the path say as much as every sweep.
inline constexpr std::uint32_t kMaxTileViewpoints = 4096;
// The most beams a viewpoint's lidar may have (today's sensors have <= 128).
inline constexpr std::uint32_t kMaxViewpointBeams = 1024;

struct TileBlobHeader {
  std::uint16_t format_version = 0;
  TileKey key;
  std::uint32_t point_count = 0;
  double quantization_m = 0.0;
  bool has_intensity = false;
  bool has_viewpoints = false;
  bool viewpoint_beams = false;     // viewpoint records carry the beam count (24 bytes, not 20)
  std::uint32_t payload_bytes = 0;  // compressed
  std::uint32_t raw_bytes = 0;      // decompressed
};

// kInvalidArgument for an invalid key, a non-finite coordinate or intensity, a
// coordinate whose quantized value leaves int32, too many points or
// viewpoints, a viewpoint range that is not finite and positive or a field
// of view outside -90 <= min < max <= 90 degrees, a beam count of 1 or above
// kMaxViewpointBeams, or options out of range.
Result<std::string> encode_tile(const TileCloud& cloud, const TileCodecOptions& options = {});

struct TileDecodeOptions {
  // A reader of untrusted blobs (e.g. an HTTP upload) sets this to what it is
  // willing to allocate: a blob of more points is kResourceExhausted before
  // anything is decompressed. Identical points compress almost to nothing, so
  // the blob's size alone does not bound its decoded size.
  std::uint32_t max_points = kMaxTilePoints;
};

Result<TileCloud> decode_tile(std::string_view blob, const TileDecodeOptions& options = {});
// Same, reusing `out`'s point buffer (no allocation once it is large enough).
// On failure `out` is left empty.
Status decode_tile_into(std::string_view blob, TileCloud& out, const TileDecodeOptions& options = {});

// Decoders (a zstd context and the buffer a payload inflates into) are reused
// between decode calls through one process-wide pool: at most
// kMaxIdleTileDecoders are kept, each with at most kMaxRetainedTileDecodeBytes
// of buffer (about 300,000 points), so what decoding pins stays bounded
// however many threads decode. Any thread may decode at any time; a decode
// that finds no idle decoder makes one.
inline constexpr std::size_t kMaxIdleTileDecoders = 8;
inline constexpr std::size_t kMaxRetainedTileDecodeBytes = std::size_t{4} << 20;
struct TileDecoderPoolStats {
  std::size_t idle_decoders = 0;
  std::size_t retained_scratch_bytes = 0;  // buffer capacity of the idle decoders
};
TileDecoderPoolStats tile_decoder_pool_stats();

// Header only, without decompressing the points: checks magic, version,
// flags, limits, header CRC, the payload length against the blob length and
// the payload CRC (cheap: no decompression), so a blob that passes is intact
// byte for byte. Used by stores to validate commits.
Result<TileBlobHeader> peek_tile_header(std::string_view blob);

}  // namespace fleetmap
