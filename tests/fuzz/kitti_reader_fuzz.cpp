// Fuzz target: the KITTI .bin reader on arbitrary bytes (size checks,
// non-finite values, ring and time recovery from any float).
#include <cstddef>
#include <cstdint>

#include "tests/fuzz/fuzz_input_file.hpp"
#include "tools/dataset/kitti_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = fleetmap::fuzz::write_input_file(data, size, ".bin");
  auto scan = fleetmap::dataset::read_kitti_bin(path);
  if (scan.ok()) {
    for (const fleetmap::LidarPoint& p : scan->points) {
      if (p.ring >= 64) __builtin_trap();  // a ring the model does not have
    }
  }
  return 0;
}
