// Fuzz target: PcdStreamReader (header, ascii / binary / binary_compressed
// data) on arbitrary bytes. Whatever the bytes, the reader must answer with a
// Status, allocate within a bound of the file's size and never read out of
// bounds (AddressSanitizer in the FLEETMAP_FUZZ build).
#include <cstddef>
#include <cstdint>

#include "mapserver/pcd_stream_reader.hpp"
#include "tests/fuzz/drain_point_stream.hpp"
#include "tests/fuzz/fuzz_input_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = fleetmap::fuzz::write_input_file(data, size, ".pcd");
  fleetmap::PcdStreamReader::Settings settings;
  settings.buffer_bytes = 1 << 16;
  settings.max_compressed_payload_bytes = std::size_t{64} << 20;
  auto reader = fleetmap::PcdStreamReader::open(path, settings);
  if (!reader.ok()) return 0;
  fleetmap::fuzz::drain_point_stream(**reader);
  return 0;
}
