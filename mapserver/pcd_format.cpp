#include "mapserver/pcd_format.hpp"

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <sstream>

namespace fleetmap {

const char* to_string(PcdDataFormat format) {
  switch (format) {
    case PcdDataFormat::kAscii: return "ascii";
    case PcdDataFormat::kBinary: return "binary";
    case PcdDataFormat::kBinaryCompressed: return "binary_compressed";
  }
  return "unknown";
}

std::optional<std::size_t> PcdHeader::find_field(const std::string& name) const {
  for (std::size_t i = 0; i < fields.size(); ++i) {
    if (fields[i].name == name) return i;
  }
  return std::nullopt;
}

namespace {

std::vector<std::string> split_words(const std::string& line) {
  std::vector<std::string> words;
  std::istringstream in(line);
  std::string w;
  while (in >> w) words.push_back(w);
  return words;
}

Result<std::uint64_t> parse_count(const std::string& text, const std::string& what) {
  if (text.empty() || text[0] == '-' || text[0] == '+') return InvalidArgument(what + ": not a count: '" + text + "'");
  errno = 0;
  char* end = nullptr;
  const unsigned long long v = std::strtoull(text.c_str(), &end, 10);
  if (end == text.c_str() || *end != '\0' || errno == ERANGE) {
    return InvalidArgument(what + ": not a count: '" + text + "'");
  }
  return static_cast<std::uint64_t>(v);
}

bool size_fits_type(char type, std::uint32_t size) {
  if (type == 'F') return size == 4 || size == 8;
  if (type == 'I' || type == 'U') return size == 1 || size == 2 || size == 4 || size == 8;
  return false;
}

}  // namespace

Result<PcdHeader> read_pcd_header(std::FILE* file) {
  PcdHeader h;
  std::vector<std::string> names, sizes, types, counts;
  bool have_width = false, have_points = false, have_data = false;
  std::size_t consumed = 0;
  int line_no = 0;
  std::string line;
  char buf[4096];

  while (!have_data) {
    // One physical line, of any length up to the header limit.
    line.clear();
    bool got_newline = false;
    while (std::fgets(buf, sizeof buf, file) != nullptr) {
      const std::size_t n = std::strlen(buf);
      consumed += n;
      if (consumed > kPcdMaxHeaderBytes) {
        return InvalidArgument("not a PCD file: no DATA line in the first " + std::to_string(kPcdMaxHeaderBytes) +
                               " bytes");
      }
      line.append(buf, n);
      if (n > 0 && buf[n - 1] == '\n') {
        got_newline = true;
        break;
      }
    }
    if (!got_newline && line.empty()) {
      return InvalidArgument("PCD header ends before its DATA line (after line " + std::to_string(line_no) + ")");
    }
    ++line_no;
    const std::string where = "PCD header line " + std::to_string(line_no);
    const std::vector<std::string> w = split_words(line);
    if (w.empty() || w[0][0] == '#') continue;
    const std::string& key = w[0];
    const std::vector<std::string> args(w.begin() + 1, w.end());

    if (key == "VERSION") {
      if (args.size() != 1) return InvalidArgument(where + ": VERSION takes one value");
      h.version = args[0];
    } else if (key == "FIELDS" || key == "COLUMNS") {
      names = args;
    } else if (key == "SIZE") {
      sizes = args;
    } else if (key == "TYPE") {
      types = args;
    } else if (key == "COUNT") {
      counts = args;
    } else if (key == "WIDTH") {
      if (args.size() != 1) return InvalidArgument(where + ": WIDTH takes one value");
      FLEETMAP_ASSIGN_OR_RETURN(h.width, parse_count(args[0], where));
      have_width = true;
    } else if (key == "HEIGHT") {
      if (args.size() != 1) return InvalidArgument(where + ": HEIGHT takes one value");
      FLEETMAP_ASSIGN_OR_RETURN(h.height, parse_count(args[0], where));
    } else if (key == "VIEWPOINT") {
      if (args.size() != 7) return InvalidArgument(where + ": VIEWPOINT takes 7 values");
      h.viewpoint.clear();
      for (std::size_t i = 0; i < args.size(); ++i) h.viewpoint += (i ? " " : "") + args[i];
    } else if (key == "POINTS") {
      if (args.size() != 1) return InvalidArgument(where + ": POINTS takes one value");
      FLEETMAP_ASSIGN_OR_RETURN(h.points, parse_count(args[0], where));
      have_points = true;
    } else if (key == "DATA") {
      if (args.size() != 1) return InvalidArgument(where + ": DATA takes one value");
      if (args[0] == "ascii") h.data = PcdDataFormat::kAscii;
      else if (args[0] == "binary") h.data = PcdDataFormat::kBinary;
      else if (args[0] == "binary_compressed") h.data = PcdDataFormat::kBinaryCompressed;
      else return InvalidArgument(where + ": unknown DATA format '" + args[0] + "'");
      have_data = true;
    } else {
      return InvalidArgument(where + ": not a PCD header keyword: '" + key + "'");
    }
  }

  if (names.empty()) return InvalidArgument("PCD header has no FIELDS line");
  if (names.size() > kPcdMaxFields) return InvalidArgument("PCD header has more than 256 fields");
  if (sizes.size() != names.size() || types.size() != names.size()) {
    return InvalidArgument("PCD header: FIELDS, SIZE and TYPE must list the same number of entries (" +
                           std::to_string(names.size()) + ", " + std::to_string(sizes.size()) + ", " +
                           std::to_string(types.size()) + ")");
  }
  if (!counts.empty() && counts.size() != names.size()) {
    return InvalidArgument("PCD header: COUNT must list one entry per field");
  }
  if (!have_width) return InvalidArgument("PCD header has no WIDTH line");

  std::size_t offset = 0;
  for (std::size_t i = 0; i < names.size(); ++i) {
    PcdField f;
    f.name = names[i];
    if (types[i].size() != 1) return InvalidArgument("PCD header: bad TYPE '" + types[i] + "'");
    f.type = types[i][0];
    FLEETMAP_ASSIGN_OR_RETURN(std::uint64_t size, parse_count(sizes[i], "PCD header SIZE"));
    std::uint64_t count = 1;
    if (!counts.empty()) {
      FLEETMAP_ASSIGN_OR_RETURN(count, parse_count(counts[i], "PCD header COUNT"));
    }
    if (size > 8 || !size_fits_type(f.type, static_cast<std::uint32_t>(size))) {
      return InvalidArgument("PCD header: field '" + f.name + "' has TYPE " + types[i] + " with SIZE " + sizes[i] +
                             " (F takes 4|8, I/U take 1|2|4|8)");
    }
    if (count == 0 || count > 65536) return InvalidArgument("PCD header: field '" + f.name + "' has a bad COUNT");
    f.size = static_cast<std::uint32_t>(size);
    f.count = static_cast<std::uint32_t>(count);
    f.offset = offset;
    offset += f.bytes();
    if (f.name != "_" && h.find_field(f.name)) {
      return InvalidArgument("PCD header: field '" + f.name + "' is listed twice");
    }
    h.fields.push_back(f);
  }
  h.row_bytes = offset;

  if (h.height == 0 && h.width != 0) return InvalidArgument("PCD header: HEIGHT is 0");
  if (h.height != 0 && h.width > std::numeric_limits<std::uint64_t>::max() / h.height) {
    return InvalidArgument("PCD header: WIDTH * HEIGHT overflows");
  }
  const std::uint64_t wh = h.width * h.height;
  if (!have_points) {
    h.points = wh;
  } else if (h.points != wh) {
    return InvalidArgument("PCD header: POINTS " + std::to_string(h.points) + " is not WIDTH * HEIGHT = " +
                           std::to_string(wh));
  }
  const long pos = std::ftell(file);
  if (pos < 0) return Internal("PCD header: cannot tell the file position");
  h.data_offset = static_cast<std::uint64_t>(pos);
  return h;
}

double decode_pcd_value(const std::uint8_t* p, char type, std::uint32_t size) {
  // memcpy into a typed local: data rows are not aligned.
  switch (type) {
    case 'F':
      if (size == 4) {
        float v;
        std::memcpy(&v, p, 4);
        return static_cast<double>(v);
      } else {
        double v;
        std::memcpy(&v, p, 8);
        return v;
      }
    case 'I':
      switch (size) {
        case 1: { std::int8_t v; std::memcpy(&v, p, 1); return v; }
        case 2: { std::int16_t v; std::memcpy(&v, p, 2); return v; }
        case 4: { std::int32_t v; std::memcpy(&v, p, 4); return v; }
        default: { std::int64_t v; std::memcpy(&v, p, 8); return static_cast<double>(v); }
      }
    default:
      switch (size) {
        case 1: return p[0];
        case 2: { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
        case 4: { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
        default: { std::uint64_t v; std::memcpy(&v, p, 8); return static_cast<double>(v); }
      }
  }
}

}  // namespace fleetmap
