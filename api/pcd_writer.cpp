#include "api/pcd_writer.hpp"

#include <cstring>
#include <sstream>

namespace fleetmap::api {

std::string write_pcd_binary(const TileCloud& cloud, const TileOriginMap& tile_origin, PcdFrame frame) {
  const std::size_t n = cloud.points.size();
  std::ostringstream header;
  header.precision(17);
  header << "# .PCD v0.7 - fleetmap tile (" << cloud.key.ix << "," << cloud.key.iy << "), frame "
         << (frame == PcdFrame::kMap ? "map" : "tile") << "\n"
         << "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
         << "WIDTH " << n << "\nHEIGHT 1\n";
  if (frame == PcdFrame::kTile) {
    header << "VIEWPOINT " << tile_origin.x_m << ' ' << tile_origin.y_m << ' ' << tile_origin.z_m << " 1 0 0 0\n";
  } else {
    header << "VIEWPOINT 0 0 0 1 0 0 0\n";
  }
  header << "POINTS " << n << "\nDATA binary\n";

  std::string out = header.str();
  const std::size_t header_bytes = out.size();
  out.resize(header_bytes + n * 4 * sizeof(float));
  char* dst = out.data() + header_bytes;
  // The offset is added in double, then rounded once to float.
  const double ox = frame == PcdFrame::kMap ? tile_origin.x_m : 0.0;
  const double oy = frame == PcdFrame::kMap ? tile_origin.y_m : 0.0;
  const double oz = frame == PcdFrame::kMap ? tile_origin.z_m : 0.0;
  for (const TilePoint& p : cloud.points) {
    const float values[4] = {static_cast<float>(ox + static_cast<double>(p.x_m)),
                             static_cast<float>(oy + static_cast<double>(p.y_m)),
                             static_cast<float>(oz + static_cast<double>(p.z_m)),
                             cloud.has_intensity ? p.intensity : 0.0f};
    std::memcpy(dst, values, sizeof(values));
    dst += sizeof(values);
  }
  return out;
}

}  // namespace fleetmap::api
