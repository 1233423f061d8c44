#include "mapserver/map_exporter.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <sstream>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "mapserver/pcd_writer.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {

namespace {

bool valid_latlon_box(const LatLonBox& b) {
  return std::isfinite(b.lat1_deg) && std::isfinite(b.lat2_deg) && std::isfinite(b.lon1_deg) &&
         std::isfinite(b.lon2_deg) && std::abs(b.lat1_deg) <= 90 && std::abs(b.lat2_deg) <= 90 &&
         std::abs(b.lon1_deg) <= 180 && std::abs(b.lon2_deg) <= 180;
}

}  // namespace

Result<Box2d> latlon_box_to_map(const MapFrame& frame, const LatLonBox& box) {
  if (!valid_latlon_box(box)) return InvalidArgument("lat/lon box out of range");
  const double lat0 = std::min(box.lat1_deg, box.lat2_deg), lat1 = std::max(box.lat1_deg, box.lat2_deg);
  const double lon0 = std::min(box.lon1_deg, box.lon2_deg), lon1 = std::max(box.lon1_deg, box.lon2_deg);
  Box2d out{1e300, 1e300, -1e300, -1e300};
  // Edges sampled densely: parallels bow outward in the tangent plane, so the
  // corners alone would miss the middle of the northern/southern edges.
  constexpr int kSamples = 64;
  for (int i = 0; i <= kSamples; ++i) {
    const double t = static_cast<double>(i) / kSamples;
    const double lat = lat0 + t * (lat1 - lat0), lon = lon0 + t * (lon1 - lon0);
    for (const Wgs84& g : {Wgs84{lat, lon0, frame.origin().alt_m}, Wgs84{lat, lon1, frame.origin().alt_m},
                           Wgs84{lat0, lon, frame.origin().alt_m}, Wgs84{lat1, lon, frame.origin().alt_m}}) {
      const Eigen::Vector3d p = frame.to_map(g);
      out.min_x = std::min(out.min_x, p.x());
      out.min_y = std::min(out.min_y, p.y());
      out.max_x = std::max(out.max_x, p.x());
      out.max_y = std::max(out.max_y, p.y());
    }
  }
  // A metre of margin covers the bow between samples and points' heights.
  out.min_x -= 1.0;
  out.min_y -= 1.0;
  out.max_x += 1.0;
  out.max_y += 1.0;
  return out;
}

Result<ExportReport> export_map(TileStore& store, const std::string& out_path, const ExportSettings& settings) {
  const auto t0 = std::chrono::steady_clock::now();
  ExportReport report;
  report.frame = settings.frame;
  FLEETMAP_ASSIGN_OR_RETURN(report.map, store.map_info(settings.map_name));
  const MapInfo& map = report.map;
  FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(map.origin));
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(map.tile_size_m));

  // Which tiles: the intersection of the boxes given (none: the whole map).
  std::optional<Box2d> query = settings.box_m;
  if (query && !(query->min_x <= query->max_x && query->min_y <= query->max_y)) {
    return InvalidArgument("export box must have min <= max");
  }
  std::optional<LatLonBox> latlon = settings.box_latlon;
  if (latlon) {
    FLEETMAP_ASSIGN_OR_RETURN(Box2d b, latlon_box_to_map(frame, *latlon));
    if (query) {
      b = Box2d{std::max(b.min_x, query->min_x), std::max(b.min_y, query->min_y), std::min(b.max_x, query->max_x),
                std::min(b.max_y, query->max_y)};
      if (b.min_x > b.max_x || b.min_y > b.max_y) b = Box2d{0, 0, 0, 0};
    }
    query = b;
    latlon = LatLonBox{std::min(latlon->lat1_deg, latlon->lat2_deg), std::min(latlon->lon1_deg, latlon->lon2_deg),
                       std::max(latlon->lat1_deg, latlon->lat2_deg), std::max(latlon->lon1_deg, latlon->lon2_deg)};
  }
  std::optional<TileKeyRange> range;
  if (query) {
    FLEETMAP_ASSIGN_OR_RETURN(range, grid.key_range(*query));
  }
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileVersionInfo> heads, store.list_heads(map.id, range));
  if (heads.size() > settings.max_tiles) {
    return ResourceExhausted("export would read " + std::to_string(heads.size()) + " tiles (limit " +
                             std::to_string(settings.max_tiles) + "); give a smaller box");
  }

  // Field precision, decided before the header is written (see the header).
  if (settings.frame == ExportFrame::kUtm) {
    report.double_xyz = true;
    FLEETMAP_ASSIGN_OR_RETURN(UtmCoordinate at_origin, frame.to_utm(Eigen::Vector3d::Zero(), settings.utm_zone));
    report.utm_zone = at_origin.zone;
    report.utm_northern = at_origin.northern;
  } else {
    for (const TileVersionInfo& h : heads) {
      const Box2d b = grid.bounds(h.key);
      const double reach = std::max({std::abs(b.min_x), std::abs(b.max_x), std::abs(b.min_y), std::abs(b.max_y)});
      if (reach > kExportFloatLimitM) report.double_xyz = true;
    }
  }

  PcdWriterSettings ws;
  ws.double_xyz = report.double_xyz;
  ws.with_intensity = true;
  {
    std::ostringstream c;
    c.precision(12);
    c << "fleetmap export map=" << map.name << " origin=" << map.origin.lat_deg << "," << map.origin.lon_deg << ","
      << map.origin.alt_m;
    if (settings.frame == ExportFrame::kUtm) {
      c << " frame=utm zone=" << report.utm_zone << (report.utm_northern ? "N" : "S");
    } else {
      c << " frame=enu";
    }
    ws.comments.push_back(c.str());
  }
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<PcdWriter> writer, PcdWriter::create(out_path, ws));

  std::vector<SourcePoint> points;
  std::vector<std::uint8_t> keep;
  for (const TileVersionInfo& h : heads) {
    FLEETMAP_ASSIGN_OR_RETURN(TileBlob blob, store.read_head(map.id, h.key));
    auto decoded = decode_tile(blob.bytes);
    if (!decoded.ok()) {
      return decoded.status().with_context("tile " + std::to_string(h.key.ix) + "," + std::to_string(h.key.iy));
    }
    const TileCloud& cloud = decoded.value();
    const Eigen::Vector3d o = grid.origin(h.key);
    points.resize(cloud.points.size());
    keep.assign(cloud.points.size(), 1);
    std::atomic<bool> conversion_failed{false};
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 2048),
                      [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        const TilePoint& tp = cloud.points[i];
        SourcePoint& p = points[i];
        // Tile-relative float + tile origin in double: the absolute map point.
        p.x = o.x() + static_cast<double>(tp.x_m);
        p.y = o.y() + static_cast<double>(tp.y_m);
        p.z = static_cast<double>(tp.z_m);
        p.intensity = tp.intensity;
        if (settings.box_m && !settings.box_m->contains(p.x, p.y)) {
          keep[i] = 0;
          continue;
        }
        const Eigen::Vector3d m(p.x, p.y, p.z);
        if (latlon) {
          const Wgs84 g = frame.to_wgs84(m);
          if (g.lat_deg < latlon->lat1_deg || g.lat_deg >= latlon->lat2_deg || g.lon_deg < latlon->lon1_deg ||
              g.lon_deg >= latlon->lon2_deg) {
            keep[i] = 0;
            continue;
          }
        }
        if (settings.frame == ExportFrame::kUtm) {
          auto u = frame.to_utm(m, report.utm_zone);
          if (!u.ok()) {
            conversion_failed = true;
            continue;
          }
          p.x = u->easting_m;
          p.y = u->northing_m;
          p.z = u->alt_m;
        }
      }
    });
    if (conversion_failed) return InvalidArgument("a point of tile " + std::to_string(h.key.ix) + "," +
                                                  std::to_string(h.key.iy) + " has no UTM coordinate in that zone");
    std::size_t kept = 0;
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (keep[i]) points[kept++] = points[i];
    }
    FLEETMAP_RETURN_IF_ERROR(writer->write(points.data(), kept));
    report.tiles_read += 1;
  }
  FLEETMAP_RETURN_IF_ERROR(writer->finish());
  report.points_written = writer->points_written();
  report.bytes_written = writer->bytes_written();
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

}  // namespace fleetmap
