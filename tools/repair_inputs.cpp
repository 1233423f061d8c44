#include "tools/repair_inputs.hpp"

#include <algorithm>

#include "mapserver/pcd_stream_reader.hpp"
#include "tools/cli_args.hpp"

namespace fleetmap::tools {

Result<std::vector<TileKey>> parse_tile_list(const std::string& text) {
  std::vector<TileKey> keys;
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t end = std::min(text.find(';', start), text.size());
    if (end > start) {
      FLEETMAP_ASSIGN_OR_RETURN(TileKey key, parse_tile_key(text.substr(start, end - start)));
      keys.push_back(key);
    }
    start = end + 1;
  }
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  if (keys.empty()) return InvalidArgument("--tiles names no tile");
  return keys;
}

Result<std::vector<Eigen::Vector3d>> read_cloud(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(auto reader, PcdStreamReader::open(path));
  std::vector<Eigen::Vector3d> pts;
  std::vector<SourcePoint> buf(1 << 16);
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(std::size_t n, reader->read(buf.data(), buf.size()));
    if (n == 0) break;
    for (std::size_t i = 0; i < n; ++i) pts.emplace_back(buf[i].x, buf[i].y, buf[i].z);
  }
  return pts;
}

}  // namespace fleetmap::tools
