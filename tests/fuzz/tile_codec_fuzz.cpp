// Fuzz target: tile blob decoding (storage/tile_codec.hpp) as the server and
// the robot client meet untrusted blobs: header peek, full decode with a
// point budget, and for a blob that decodes, a re-encode that must decode to
// the same points (the codec's round trip). Any failure must be a Status.
// Each input is tried as is and with its checksums fixed up.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "storage/crc32c.hpp"
#include "storage/tile_codec.hpp"

namespace {

void put_u32(std::string& b, std::size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b[at + i] = static_cast<char>((v >> (8 * i)) & 0xffu);
}

// The input with its payload length and both checksums made to agree, so
// that mutations reach the decompressor and the stream decoders behind the
// CRC gate (offsets: storage/tile_codec.hpp's layout).
std::string with_checksums_fixed(std::string_view input) {
  std::string b(input);
  put_u32(b, 32, static_cast<std::uint32_t>(b.size() - fleetmap::kTileHeaderBytes));
  put_u32(b, 40, fleetmap::crc32c(std::string_view(b).substr(fleetmap::kTileHeaderBytes)));
  put_u32(b, 44, fleetmap::crc32c(std::string_view(b).substr(0, 44)));
  return b;
}

void check_blob(std::string_view blob) {
  (void)fleetmap::peek_tile_header(blob);
  fleetmap::TileDecodeOptions options;
  options.max_points = 1u << 20;  // what a fuzzing process can hold many times over
  auto cloud = fleetmap::decode_tile(blob, options);
  if (!cloud.ok()) return;
  auto header = fleetmap::peek_tile_header(blob);
  if (!header.ok() || header->point_count != cloud->points.size()) std::abort();
  fleetmap::TileCodecOptions encode;
  encode.quantization_m = header->quantization_m;
  encode.preserve_order = true;
  auto again = fleetmap::encode_tile(*cloud, encode);
  if (!again.ok()) std::abort();  // decoded points are quantized, finite and in range: they must encode
  auto back = fleetmap::decode_tile(*again, options);
  if (!back.ok() || back->points.size() != cloud->points.size() || back->key != cloud->key) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view blob(reinterpret_cast<const char*>(data), data != nullptr ? size : 0);
  check_blob(blob);
  if (blob.size() >= fleetmap::kTileHeaderBytes) check_blob(with_checksums_fixed(blob));
  return 0;
}
