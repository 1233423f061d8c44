#include "tools/cli_args.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <sstream>

#include <sys/stat.h>

#include "storage/open_store.hpp"

namespace fleetmap::tools {

Result<std::vector<double>> parse_number_list(const std::string& text, std::size_t min_count, std::size_t max_count,
                                              const std::string& what) {
  std::vector<double> values;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || end == item.c_str() || *end != '\0' || errno == ERANGE || !std::isfinite(v)) {
      return InvalidArgument(what + ": not a number: '" + item + "' in '" + text + "'");
    }
    values.push_back(v);
  }
  if (values.size() < min_count || values.size() > max_count) {
    return InvalidArgument(what + ": expected " +
                           (min_count == max_count ? std::to_string(min_count)
                                                   : std::to_string(min_count) + " to " + std::to_string(max_count)) +
                           " comma-separated numbers, got '" + text + "'");
  }
  return values;
}

Result<TileKey> parse_tile_key(const std::string& text) {
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<double> v, parse_number_list(text, 2, 2, "tile key IX,IY"));
  TileKey key;
  if (v[0] != std::floor(v[0]) || v[1] != std::floor(v[1]) || std::abs(v[0]) > TileKey::kMaxTileIndex ||
      std::abs(v[1]) > TileKey::kMaxTileIndex) {
    return InvalidArgument("tile key IX,IY must be two integers in range, got '" + text + "'");
  }
  key.ix = static_cast<std::int32_t>(v[0]);
  key.iy = static_cast<std::int32_t>(v[1]);
  return key;
}

Result<Box2d> parse_box(const std::string& text) {
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<double> v, parse_number_list(text, 4, 4, "box MINX,MINY,MAXX,MAXY"));
  if (v[0] > v[2] || v[1] > v[3]) return InvalidArgument("box MINX,MINY,MAXX,MAXY needs min <= max: '" + text + "'");
  return Box2d{v[0], v[1], v[2], v[3]};
}

Result<std::unique_ptr<TileStore>> open_store_uri(const std::string& uri, bool create) {
  const bool plain_path = uri.find("://") == std::string::npos;
  struct stat st {};
  if (plain_path && !create && ::stat(uri.c_str(), &st) != 0) {
    return NotFound("no map database at '" + uri + "' (import a map first)");
  }
  return open_store(uri);
}

std::string token_or_environment(const std::string& given) {
  if (!given.empty()) return given;
  const char* env = std::getenv("FLEETMAP_TOKEN");
  return env != nullptr ? env : "";
}

}  // namespace fleetmap::tools
