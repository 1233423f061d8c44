// The PLY header (Turk's polygon file format: "ply", a format line, then
// `element NAME COUNT` each followed by its `property TYPE NAME` or
// `property list COUNT_TYPE ITEM_TYPE NAME` lines, up to `end_header`) as a
// value, parsed without PCL, so that the counts a file declares can be checked
// against its size before any reader allocates for them. PCL's PLY reader
// trusts `element vertex N`: a negative or huge N made it allocate without
// bound or abort (issue 17).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap {

enum class PlyFormat { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::size_t properties = 0;
  // The fewest bytes one item can take in the file: binary, the sum of its
  // scalar sizes (a list counts its length field only); ascii, one character
  // and one separator per property.
  std::uint64_t min_item_bytes = 0;
};

struct PlyHeader {
  PlyFormat format = PlyFormat::kAscii;
  std::vector<PlyElement> elements;
  std::uint64_t header_bytes = 0;  // up to and including end_header's newline
};

// Limits that keep a hostile header from looping or allocating without bound.
inline constexpr std::size_t kPlyMaxHeaderBytes = 1 << 16;
inline constexpr std::size_t kPlyMaxElements = 64;
inline constexpr std::size_t kPlyMaxProperties = 256;

// Parses the header at the start of `bytes` (which may hold more: the data).
// kInvalidArgument naming the line for anything that is not a PLY header.
Result<PlyHeader> parse_ply_header(std::string_view bytes);

// kInvalidArgument when the items the header declares cannot fit in the
// `file_bytes - header_bytes` bytes after it.
Status check_ply_counts_fit(const PlyHeader& header, std::uint64_t file_bytes);

// Reads the header of the file at `path` and checks its counts against the
// file's size; errors name the file.
Result<PlyHeader> read_ply_file_header(const std::string& path);

}  // namespace fleetmap
