// Fuzz target: the PLY path (fleetmap's header check, then PCL's reader) on
// arbitrary bytes. The header check must refuse every count the file cannot
// hold before PCL allocates for it.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "mapserver/ply_header.hpp"
#include "mapserver/ply_reader.hpp"
#include "tests/fuzz/drain_point_stream.hpp"
#include "tests/fuzz/fuzz_input_file.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto header = fleetmap::parse_ply_header(std::string_view(reinterpret_cast<const char*>(data), size));
  if (header.ok()) (void)fleetmap::check_ply_counts_fit(*header, size);
  const std::string& path = fleetmap::fuzz::write_input_file(data, size, ".ply");
  auto stream = fleetmap::open_ply_point_stream(path);
  if (!stream.ok()) return 0;
  fleetmap::fuzz::drain_point_stream(**stream);
  return 0;
}
