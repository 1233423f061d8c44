#include "api/pcd_writer.hpp"

#include <algorithm>
#include <memory>
#include <sstream>
#include <vector>

#include "mapserver/pcd_writer.hpp"

namespace fleetmap::api {

Result<std::string> write_pcd_binary(const TileCloud& cloud, const TileOriginMap& tile_origin, PcdFrame frame) {
  PcdWriterSettings settings;
  settings.double_xyz = false;
  settings.with_intensity = true;
  settings.comments = {"fleetmap tile (" + std::to_string(cloud.key.ix) + "," + std::to_string(cloud.key.iy) +
                       "), frame " + (frame == PcdFrame::kMap ? "map" : "tile")};
  if (frame == PcdFrame::kTile) {
    std::ostringstream viewpoint;
    viewpoint.precision(17);
    viewpoint << tile_origin.x_m << ' ' << tile_origin.y_m << ' ' << tile_origin.z_m << " 1 0 0 0";
    settings.viewpoint = viewpoint.str();
  }
  constexpr std::size_t kChunkPoints = 4096;  // conversion chunk and writer buffer
  settings.buffer_bytes = kChunkPoints * 16;
  settings.reserve_points = cloud.points.size();
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<PcdWriter> writer, PcdWriter::create_in_memory(settings));

  // The offset is added in double, then rounded once to float by the writer.
  const double ox = frame == PcdFrame::kMap ? tile_origin.x_m : 0.0;
  const double oy = frame == PcdFrame::kMap ? tile_origin.y_m : 0.0;
  const double oz = frame == PcdFrame::kMap ? tile_origin.z_m : 0.0;
  std::vector<SourcePoint> chunk;
  chunk.reserve(std::min(kChunkPoints, cloud.points.size()));
  for (std::size_t begin = 0; begin < cloud.points.size(); begin += kChunkPoints) {
    const std::size_t end = std::min(begin + kChunkPoints, cloud.points.size());
    chunk.clear();
    for (std::size_t i = begin; i < end; ++i) {
      const TilePoint& p = cloud.points[i];
      chunk.push_back({ox + static_cast<double>(p.x_m), oy + static_cast<double>(p.y_m),
                       oz + static_cast<double>(p.z_m), cloud.has_intensity ? p.intensity : 0.0f});
    }
    FLEETMAP_RETURN_IF_ERROR(writer->write(chunk.data(), chunk.size()));
  }
  FLEETMAP_RETURN_IF_ERROR(writer->finish());
  return writer->release_bytes();
}

}  // namespace fleetmap::api
