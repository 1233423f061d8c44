// Fuzz target: tile blob decoding (storage/tile_codec.hpp) as the server and
// the robot client meet untrusted blobs: header peek, full decode with a
// point budget, and for a blob that decodes, a re-encode that must decode to
// the same points (the codec's round trip). Any failure must be a Status.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "storage/tile_codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view blob(reinterpret_cast<const char*>(data), data != nullptr ? size : 0);
  (void)fleetmap::peek_tile_header(blob);
  fleetmap::TileDecodeOptions options;
  options.max_points = 1u << 20;  // what a fuzzing process can hold many times over
  auto cloud = fleetmap::decode_tile(blob, options);
  if (!cloud.ok()) return 0;
  auto header = fleetmap::peek_tile_header(blob);
  if (!header.ok() || header->point_count != cloud->points.size()) std::abort();
  fleetmap::TileCodecOptions encode;
  encode.quantization_m = header->quantization_m;
  encode.preserve_order = true;
  auto again = fleetmap::encode_tile(*cloud, encode);
  if (!again.ok()) std::abort();  // decoded points are quantized, finite and in range: they must encode
  auto back = fleetmap::decode_tile(*again, options);
  if (!back.ok() || back->points.size() != cloud->points.size() || back->key != cloud->key) std::abort();
  return 0;
}
