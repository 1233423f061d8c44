#include "tools/dataset/velodyne_export.hpp"

#include <cmath>
#include <vector>

#include "sensors/nmea.hpp"
#include "sensors/velodyne_packet.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/pcap_udp.hpp"

namespace fleetmap::dataset {

namespace {

struct PositionPacket {
  double time_s = 0.0;
  std::array<std::uint8_t, sensors::kVelodynePositionPacketBytes> bytes{};
};

std::uint32_t micros_past_hour(double t_s) {
  const double hour = std::floor(t_s / 3600.0) * 3600.0;
  return static_cast<std::uint32_t>(std::llround((t_s - hour) * 1e6) % sensors::kMicrosecondsPerHour);
}

// A civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
sensors::NmeaDate civil_from_days(long z) {
  z += 719468;
  const long era = (z >= 0 ? z : z - 146096) / 146097;
  const long doe = z - era * 146097;
  const long yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
  const long doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
  const long mp = (5 * doy + 2) / 153;
  sensors::NmeaDate d;
  d.day = static_cast<int>(doy - (153 * mp + 2) / 5 + 1);
  d.month = static_cast<int>(mp < 10 ? mp + 3 : mp - 9);
  d.year = static_cast<int>(yoe + era * 400 + (d.month <= 2 ? 1 : 0));
  return d;
}

}  // namespace

Status check_velodyne_rings(const std::vector<double>& ring_elevations_deg, sensors::VelodyneModel model) {
  const sensors::VelodyneModelSpec& spec = sensors::velodyne_spec(model);
  const std::vector<double> rings = spec.ring_elevations_deg();
  if (ring_elevations_deg.size() != rings.size())
    return InvalidArgument("the dataset's lidar has " + std::to_string(ring_elevations_deg.size()) + " rings, a " +
                           spec.name + " " + std::to_string(rings.size()));
  for (std::size_t r = 0; r < rings.size(); ++r) {
    if (std::abs(ring_elevations_deg[r] - rings[r]) > 0.01)
      return InvalidArgument("ring " + std::to_string(r) + " is at " + std::to_string(ring_elevations_deg[r]) +
                             " deg, a " + spec.name + "'s at " + std::to_string(rings[r]));
  }
  return Status::Ok();
}

void make_velodyne_position_packet(const GnssFix& f, double start_unix_s, std::uint8_t* out) {
  const double t = start_unix_s + f.stamp_s;
  sensors::NmeaRmc rmc;
  const double day_s = std::fmod(t, 86400.0);
  rmc.time.hour = static_cast<int>(day_s / 3600.0);
  rmc.time.minute = static_cast<int>(std::fmod(day_s, 3600.0) / 60.0);
  rmc.time.second = std::fmod(day_s, 60.0);
  rmc.valid = true;
  rmc.has_position = true;
  rmc.lat_deg = f.lat_deg;
  rmc.lon_deg = f.lon_deg;
  rmc.date = civil_from_days(static_cast<long>(std::floor(t / 86400.0)));
  sensors::encode_velodyne_position_packet(micros_past_hour(t), 2, sensors::format_nmea_rmc(rmc), out);
}

Result<VelodyneExportResult> export_velodyne_pcap(const std::string& dataset_dir, const std::string& pcap_path,
                                                  const VelodyneExportOptions& options) {
  FLEETMAP_ASSIGN_OR_RETURN(const DatasetReader reader, DatasetReader::open(dataset_dir));
  const DatasetMetadata& md = reader.metadata();
  FLEETMAP_RETURN_IF_ERROR(check_velodyne_rings(md.lidar.elevations_deg, options.model));
  if (reader.scans().size() == 0) return InvalidArgument("export-pcap: the dataset has no scans");

  std::vector<PositionPacket> positions;
  if (options.position_packets) {
    for (const GnssFix& f : reader.gnss()) {
      PositionPacket p;
      p.time_s = md.start_unix_s + f.stamp_s;
      make_velodyne_position_packet(f, md.start_unix_s, p.bytes.data());
      positions.push_back(p);
    }
  }

  FLEETMAP_ASSIGN_OR_RETURN(const LidarScan first, reader.scans().read(0));
  if (first.points.empty()) return InvalidArgument("export-pcap: the first scan has no points");
  const LidarPoint& p0 = first.points.front();
  const double first_firing = md.start_unix_s + first.stamp_s + static_cast<double>(p0.time_offset_s);
  VelodyneExportResult result;
  result.first_azimuth_deg = sensors::velodyne_azimuth_deg(p0);
  sensors::VelodyneSweepEncoderOptions eo;
  eo.model = options.model;
  eo.rotation_rate_hz = 1.0 / md.lidar.sweep_period_s;
  // The first point's laser fired at the first slot's time for its laser.
  sensors::VelodyneSweepEncoder encoder(eo, first_firing, result.first_azimuth_deg);

  FLEETMAP_ASSIGN_OR_RETURN(PcapUdpWriter writer, PcapUdpWriter::create(pcap_path));
  std::size_t next_position = 0;
  std::vector<sensors::VelodyneEncodedPacket> packets;
  auto write_packets = [&]() -> Status {
    for (const sensors::VelodyneEncodedPacket& p : packets) {
      for (; next_position < positions.size() && positions[next_position].time_s <= p.timestamp_s; ++next_position) {
        const PositionPacket& q = positions[next_position];
        FLEETMAP_RETURN_IF_ERROR(
            writer.write(q.time_s, options.position_port, options.position_port, q.bytes.data(), q.bytes.size()));
        ++result.position_packets;
      }
      FLEETMAP_RETURN_IF_ERROR(
          writer.write(p.timestamp_s, options.data_port, options.data_port, p.bytes.data(), p.bytes.size()));
    }
    packets.clear();
    return Status::Ok();
  };
  for (std::size_t i = 0; i < reader.scans().size(); ++i) {
    FLEETMAP_ASSIGN_OR_RETURN(const LidarScan scan, reader.scans().read(i));
    encoder.add(scan, md.start_unix_s + scan.stamp_s, packets);
    FLEETMAP_RETURN_IF_ERROR(write_packets());
    ++result.scans;
  }
  encoder.flush(packets);
  FLEETMAP_RETURN_IF_ERROR(write_packets());
  FLEETMAP_RETURN_IF_ERROR(writer.close());
  result.lidar = encoder.counters();
  return result;
}

}  // namespace fleetmap::dataset
