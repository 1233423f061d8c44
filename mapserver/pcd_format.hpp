// The PCD file header (PCL's Point Cloud Data format, versions 0.5-0.7) as a
// value, and its parser. Shared by the streaming reader and the writer.
//
//   # comment lines
//   VERSION 0.7
//   FIELDS x y z intensity      names; "_" is PCL's padding field
//   SIZE 4 4 4 4                bytes per element: F 4|8, I/U 1|2|4|8
//   TYPE F F F F
//   COUNT 1 1 1 1               elements per field (optional, default 1)
//   WIDTH 101080
//   HEIGHT 1                    (optional, default 1)
//   VIEWPOINT 0 0 0 1 0 0 0     (optional)
//   POINTS 101080               must equal WIDTH * HEIGHT
//   DATA binary                 ascii | binary | binary_compressed; data follows
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap {

enum class PcdDataFormat { kAscii, kBinary, kBinaryCompressed };
const char* to_string(PcdDataFormat format);

struct PcdField {
  std::string name;
  char type = 'F';          // 'F' float, 'I' signed, 'U' unsigned
  std::uint32_t size = 4;   // bytes per element
  std::uint32_t count = 1;  // elements
  std::size_t offset = 0;   // byte offset of the field in a binary row
  std::size_t bytes() const { return static_cast<std::size_t>(size) * count; }
};

struct PcdHeader {
  std::string version = "0.7";
  std::vector<PcdField> fields;
  std::uint64_t width = 0;
  std::uint64_t height = 1;
  std::uint64_t points = 0;
  std::string viewpoint = "0 0 0 1 0 0 0";
  PcdDataFormat data = PcdDataFormat::kBinary;
  std::size_t row_bytes = 0;     // sum of field bytes (a binary row)
  std::uint64_t data_offset = 0; // where the data starts in the file

  // Index into `fields`, or nullopt.
  std::optional<std::size_t> find_field(const std::string& name) const;
};

// Limits that keep a hostile header from allocating or looping without bound.
inline constexpr std::size_t kPcdMaxHeaderBytes = 1 << 16;
inline constexpr std::size_t kPcdMaxFields = 256;

// Reads and validates the header from the current position of `file`, leaving
// it at the first data byte. kInvalidArgument names the line that is wrong.
Result<PcdHeader> read_pcd_header(std::FILE* file);

// Decodes one element of a field's type at `p` (no alignment needed) to double.
double decode_pcd_value(const std::uint8_t* p, char type, std::uint32_t size);

}  // namespace fleetmap
