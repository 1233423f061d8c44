#include "mapserver/ply_header.hpp"

#include <sys/stat.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <limits>
#include <optional>

namespace fleetmap {

namespace {

std::vector<std::string_view> split_words(std::string_view line) {
  std::vector<std::string_view> words;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    const std::size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t' && line[i] != '\r') ++i;
    if (i > start) words.push_back(line.substr(start, i - start));
  }
  return words;
}

// Bytes of a PLY scalar type, by either of its names (PLY 1.0 and the sized aliases).
std::optional<std::uint64_t> scalar_bytes(std::string_view type) {
  if (type == "char" || type == "uchar" || type == "int8" || type == "uint8") return 1;
  if (type == "short" || type == "ushort" || type == "int16" || type == "uint16") return 2;
  if (type == "int" || type == "uint" || type == "int32" || type == "uint32" || type == "float" || type == "float32") {
    return 4;
  }
  if (type == "double" || type == "float64") return 8;
  return std::nullopt;
}

// Digits only: "-5" and "+5" are not counts, and neither is anything past 2^63.
std::optional<std::uint64_t> parse_count(std::string_view text) {
  if (text.empty() || text.size() > 19) return std::nullopt;
  std::uint64_t v = 0;
  for (const char c : text) {
    if (c < '0' || c > '9') return std::nullopt;
    v = v * 10 + static_cast<std::uint64_t>(c - '0');
  }
  return v;
}

}  // namespace

Result<PlyHeader> parse_ply_header(std::string_view bytes) {
  PlyHeader h;
  bool have_format = false;
  std::size_t pos = 0;
  int line_no = 0;
  std::size_t properties = 0;
  while (true) {
    const std::size_t eol = bytes.find('\n', pos);
    if (eol == std::string_view::npos || eol >= kPlyMaxHeaderBytes) {
      return InvalidArgument("not a PLY file: no end_header line in the first " + std::to_string(kPlyMaxHeaderBytes) +
                             " bytes");
    }
    const std::string_view line = bytes.substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    const std::string where = "PLY header line " + std::to_string(line_no);
    const std::vector<std::string_view> w = split_words(line);
    if (line_no == 1) {
      if (w.size() != 1 || w[0] != "ply") return InvalidArgument("not a PLY file: the first line is not 'ply'");
      continue;
    }
    if (w.empty()) continue;
    const std::string_view key = w[0];
    if (key == "comment" || key == "obj_info") continue;
    if (key == "end_header") {
      if (!have_format) return InvalidArgument("PLY header has no format line");
      h.header_bytes = pos;
      return h;
    }
    if (key == "format") {
      if (w.size() != 3) return InvalidArgument(where + ": format takes a type and a version");
      if (w[1] == "ascii")
        h.format = PlyFormat::kAscii;
      else if (w[1] == "binary_little_endian")
        h.format = PlyFormat::kBinaryLittleEndian;
      else if (w[1] == "binary_big_endian")
        h.format = PlyFormat::kBinaryBigEndian;
      else
        return InvalidArgument(where + ": unknown format '" + std::string(w[1]) + "'");
      have_format = true;
    } else if (key == "element") {
      if (w.size() != 3) return InvalidArgument(where + ": element takes a name and a count");
      const auto count = parse_count(w[2]);
      if (!count)
        return InvalidArgument(where + ": element " + std::string(w[1]) + " has a bad count '" + std::string(w[2]) +
                               "' (a whole number from 0 to 2^63 is needed)");
      if (h.elements.size() >= kPlyMaxElements) {
        return InvalidArgument(where + ": more than " + std::to_string(kPlyMaxElements) + " elements");
      }
      h.elements.push_back(PlyElement{std::string(w[1]), *count, 0, 0});
    } else if (key == "property") {
      if (h.elements.empty()) return InvalidArgument(where + ": property before any element");
      if (++properties > kPlyMaxProperties) {
        return InvalidArgument(where + ": more than " + std::to_string(kPlyMaxProperties) + " properties");
      }
      PlyElement& e = h.elements.back();
      std::optional<std::uint64_t> bytes_min;
      if (w.size() == 5 && w[1] == "list") {
        // The length field alone: a list may be empty.
        bytes_min = scalar_bytes(w[2]);
        if (bytes_min && !scalar_bytes(w[3])) bytes_min.reset();
      } else if (w.size() == 3) {
        bytes_min = scalar_bytes(w[1]);
      } else {
        return InvalidArgument(where + ": property takes TYPE NAME or list COUNT_TYPE ITEM_TYPE NAME");
      }
      if (!bytes_min) return InvalidArgument(where + ": unknown property type in '" + std::string(line) + "'");
      ++e.properties;
      e.min_item_bytes += h.format == PlyFormat::kAscii ? 2 : *bytes_min;
    } else {
      return InvalidArgument(where + ": not a PLY header keyword: '" + std::string(key) + "'");
    }
  }
}

Status check_ply_counts_fit(const PlyHeader& header, std::uint64_t file_bytes) {
  const std::uint64_t data_bytes = file_bytes > header.header_bytes ? file_bytes - header.header_bytes : 0;
  std::uint64_t needed = 0;
  for (const PlyElement& e : header.elements) {
    if (e.count == 0) continue;
    if (e.properties == 0) return InvalidArgument("PLY element " + e.name + " declares items but no properties");
    if (e.count > (std::numeric_limits<std::uint64_t>::max() - needed) / e.min_item_bytes ||
        needed + e.count * e.min_item_bytes > data_bytes) {
      return InvalidArgument("PLY element " + e.name + " declares " + std::to_string(e.count) + " items of at least " +
                             std::to_string(e.min_item_bytes) + " bytes, more than the " + std::to_string(data_bytes) +
                             " data bytes of the file hold");
    }
    needed += e.count * e.min_item_bytes;
  }
  return Status::Ok();
}

Result<PlyHeader> read_ply_file_header(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return NotFound("cannot open '" + path + "': " + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) return InvalidArgument("'" + path + "' is not a regular file");
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return NotFound("cannot open '" + path + "': " + std::strerror(errno));
  std::string head(kPlyMaxHeaderBytes, '\0');
  head.resize(std::fread(head.data(), 1, head.size(), f));
  std::fclose(f);
  auto header = parse_ply_header(head);
  if (!header.ok()) return header.status().with_context(path);
  FLEETMAP_RETURN_IF_ERROR(check_ply_counts_fit(*header, static_cast<std::uint64_t>(st.st_size)).with_context(path));
  return header;
}

}  // namespace fleetmap
