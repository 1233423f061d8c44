#include "tools/dataset/pcd_io.hpp"

#include <vector>

#include "mapserver/pcd_stream_reader.hpp"

namespace fleetmap::dataset {

Result<PcdHeader> read_pcd_file_header(const std::string& path) {
  PcdStreamReader::Settings settings;
  settings.buffer_bytes = 1 << 12;  // only the header is looked at
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<PcdStreamReader> reader, PcdStreamReader::open(path, settings));
  return reader->header();
}

PcdWriterSettings cloud_pcd_settings() {
  PcdWriterSettings s;
  s.double_xyz = false;
  s.with_intensity = true;
  s.comments = {"written by fleetmap"};
  return s;
}

Status write_scan_pcd(const std::string& path, const LidarScan& scan) {
  PcdWriterSettings settings = cloud_pcd_settings();
  settings.extra_fields = {{"ring", 'U', 2}, {"time", 'F', 4}};
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<PcdWriter> writer, PcdWriter::create(path, settings));
  // One sweep (~1e5 points): converted in one go, a command's cost, not a hot loop.
  std::vector<SourcePoint> points;
  std::vector<double> ring_time;
  points.reserve(scan.points.size());
  ring_time.reserve(2 * scan.points.size());
  for (const LidarPoint& p : scan.points) {
    points.push_back({p.x_m, p.y_m, p.z_m, p.intensity});
    ring_time.push_back(p.ring);
    ring_time.push_back(p.time_offset_s);
  }
  FLEETMAP_RETURN_IF_ERROR(writer->write(points.data(), ring_time.data(), points.size()));
  return writer->finish();
}

}  // namespace fleetmap::dataset
