#include "tools/dataset/velodyne_import.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string_view>
#include <vector>

#include "sensors/velodyne_packet.hpp"
#include "tools/dataset/dataset_writer.hpp"
#include "tools/dataset/partial_directory.hpp"
#include "tools/dataset/sensor_csv.hpp"

namespace fleetmap::dataset {

namespace {

namespace fs = std::filesystem;
using sensors::VelodyneDataPacket;
using sensors::VelodynePositionPacket;

// The sensor's µs-past-the-hour clock made absolute: the hour comes from the
// capture's clock once, then follows the sensor's timestamps across hours
// (position packets may arrive slightly out of order, hence "nearest").
class SensorClock {
 public:
  double hour_start(std::uint32_t timestamp_us, double capture_time_s) {
    const double in_hour = timestamp_us * 1e-6;
    if (!initialised_) {
      hour_ = std::round((capture_time_s - in_hour) / 3600.0) * 3600.0;
      last_ = hour_ + in_hour;
      initialised_ = true;
    }
    double t = hour_ + in_hour;
    if (t < last_ - 1800.0)
      hour_ += 3600.0;
    else if (t > last_ + 1800.0)
      hour_ -= 3600.0;
    t = hour_ + in_hour;
    last_ = std::max(last_, t);
    return hour_;
  }

 private:
  bool initialised_ = false;
  double hour_ = 0.0, last_ = 0.0;
};

// What the first data packets say about the sensor: the model of their
// product ID, and the model whose packet period (12 blocks, 6 firings of two
// blocks in dual mode; manuals §9.4) their timestamps' spacing matches. The
// timing is the physics; the ID can be absent (old HDL-32E firmware) or
// another model's (early VLP-16 firmware reports the HDL-32E's 0x21).
struct CaptureModel {
  std::uint8_t product_id = 0;
  std::optional<sensors::VelodyneModel> by_product_id, by_timing;
  double packet_interval_us = 0.0;  // the smallest spacing of the first packets
};

Result<CaptureModel> survey_model(const std::string& path, std::uint16_t data_port) {
  constexpr int kPackets = 32;
  constexpr double kTolerance = 0.02;  // the timestamps' 1 us against periods of 553 us and more
  FLEETMAP_ASSIGN_OR_RETURN(PcapUdpReader reader, PcapUdpReader::open(path));
  PcapUdpDatagram d;
  VelodyneDataPacket packet;
  CaptureModel seen;
  int packets = 0;
  bool dual = false;
  std::uint32_t previous_us = 0;
  while (packets < kPackets) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool more, reader.next(d));
    if (!more) break;
    if (d.destination_port != data_port) continue;
    if (!sensors::decode_velodyne_data_packet(d.payload, d.size, packet).ok()) continue;
    if (packets++ == 0) {
      seen.product_id = packet.product_id;
      seen.by_product_id = sensors::velodyne_model_from_product_id(packet.product_id);
      dual = packet.return_mode == static_cast<std::uint8_t>(sensors::VelodyneReturnMode::kDual);
    } else if (packet.timestamp_us > previous_us) {  // a later packet of the same hour
      const double gap = packet.timestamp_us - previous_us;
      if (seen.packet_interval_us == 0.0 || gap < seen.packet_interval_us) seen.packet_interval_us = gap;
    }
    previous_us = packet.timestamp_us;
  }
  if (packets == 0) {
    return InvalidArgument("pcap " + path + ": no Velodyne data packet (1206 bytes) on UDP port " +
                           std::to_string(data_port));
  }
  for (const auto model :
       {sensors::VelodyneModel::kVlp16, sensors::VelodyneModel::kVlp32c, sensors::VelodyneModel::kHdl32e}) {
    const double period_us = sensors::velodyne_spec(model).block_period_us() * (dual ? 6 : 12);
    if (std::abs(seen.packet_interval_us - period_us) < kTolerance * period_us) seen.by_timing = model;
  }
  return seen;
}

std::string describe(const CaptureModel& seen) {
  char text[160];
  std::snprintf(text, sizeof text, "product ID 0x%02x (%s), a packet every %.1f us", seen.product_id,
                seen.by_product_id ? sensors::velodyne_spec(*seen.by_product_id).name : "unknown",
                seen.packet_interval_us);
  return text;
}

// The model to decode with: --model, else the timing, else the product ID.
Result<sensors::VelodyneModel> choose_model(const std::string& path, const CaptureModel& seen,
                                            const std::optional<sensors::VelodyneModel>& asked,
                                            std::vector<std::string>& warnings) {
  if (asked) {
    if (seen.by_timing && *seen.by_timing != *asked) {
      return InvalidArgument("pcap " + path + ": " + describe(seen) + " fires as a " +
                             sensors::velodyne_spec(*seen.by_timing).name + ", not a " +
                             sensors::velodyne_spec(*asked).name + " (--model)");
    }
    if (seen.by_timing && seen.by_product_id != asked)
      warnings.push_back(describe(seen) + ": decoded as the --model " + sensors::velodyne_spec(*asked).name);
    return *asked;
  }
  if (seen.by_timing) {
    if (seen.by_product_id != seen.by_timing) {
      warnings.push_back(describe(seen) + ": decoded as a " + sensors::velodyne_spec(*seen.by_timing).name +
                         ", whose timing that is");
    }
    return *seen.by_timing;
  }
  if (seen.product_id == 0)
    return InvalidArgument("pcap " + path + ": the data packets carry no product ID (old firmware): give --model");
  if (!seen.by_product_id)
    return InvalidArgument("pcap " + path + ": product ID " + std::to_string(seen.product_id) +
                           " is not a VLP-16, VLP-32C or HDL-32E");
  return *seen.by_product_id;
}

GnssFix fix_from_rmc(const sensors::NmeaRmc& rmc, double stamp_s, double std_m, double alt_m) {
  GnssFix f;
  f.stamp_s = stamp_s;
  f.lat_deg = rmc.lat_deg;
  f.lon_deg = rmc.lon_deg;
  f.alt_m = alt_m;          // an RMC has no altitude
  f.heading_valid = false;  // course over ground is not the vehicle's heading
  f.heading_rad = 0.0;
  f.position_std_m = std_m;
  f.heading_std_rad = 3.14159265358979323846;
  return f;
}

}  // namespace

Result<VelodyneImportResult> import_velodyne_pcap(const std::string& pcap_path, const std::string& out_dir,
                                                  const VelodyneImportOptions& options) {
  if (out_dir.empty()) return InvalidArgument("import-pcap: --out is empty");
  if (!(options.cut_azimuth_deg >= 0.0 && options.cut_azimuth_deg < 360.0))
    return InvalidArgument("import-pcap: --cut-azimuth must be in [0, 360)");
  if (options.data_port == options.position_port)
    return InvalidArgument("import-pcap: the data and position ports must differ");
  std::error_code ec;
  const bool out_exists = fs::exists(out_dir, ec);
  if (out_exists && !options.overwrite)
    return AlreadyExists("import-pcap: " + out_dir + " exists; choose another directory or --overwrite");

  VelodyneImportResult result;
  FLEETMAP_ASSIGN_OR_RETURN(const CaptureModel seen, survey_model(pcap_path, options.data_port));
  FLEETMAP_ASSIGN_OR_RETURN(const sensors::VelodyneModel model_id,
                            choose_model(pcap_path, seen, options.model, result.warnings));
  const sensors::VelodyneModelSpec& spec = sensors::velodyne_spec(model_id);
  result.model = spec.name;

  // The side files first: a bad one fails before any work.
  std::vector<ImuSample> imu;
  std::vector<GnssFix> gnss;
  std::vector<WheelSpeed> wheel;
  std::vector<PoseStamped> truth;
  if (!options.imu_csv.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(imu, read_imu_csv(options.imu_csv));
  }
  if (!options.gnss_csv.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(gnss, read_gnss_csv(options.gnss_csv));
  }
  if (!options.wheel_csv.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(wheel, read_wheel_csv(options.wheel_csv));
  }
  if (!options.ground_truth_csv.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(truth, read_ground_truth_csv(options.ground_truth_csv));
  }
  if (!options.prior_map_pcd.empty() && !fs::is_regular_file(options.prior_map_pcd, ec))
    return NotFound("import-pcap: prior map " + options.prior_map_pcd + ": no such file");

  DatasetMetadata metadata;
  metadata.description = std::string("Velodyne ") + spec.name + " capture " + pcap_path;
  metadata.lidar.model = spec.name;
  metadata.lidar.elevations_deg = spec.ring_elevations_deg();
  metadata.lidar.min_range_m = options.min_range_m;
  metadata.lidar.max_range_m = spec.distance_step_m * 65535.0 * 0.99;
  metadata.scenario.simulated = false;
  if (options.origin) metadata.origin = *options.origin;
  if (options.lidar_to_base) metadata.lidar_to_base = *options.lidar_to_base;
  if (options.imu_to_base) metadata.imu_to_base = *options.imu_to_base;

  const std::string partial_dir = out_dir + ".partial";
  fs::remove_all(partial_dir, ec);
  dataset::PartialDirectory partial_guard(partial_dir);
  FLEETMAP_ASSIGN_OR_RETURN(DatasetWriter writer, DatasetWriter::create(partial_dir, metadata));

  sensors::VelodyneSweepDecoderOptions decoder_options;
  decoder_options.model = model_id;
  decoder_options.cut_azimuth_deg = options.cut_azimuth_deg;
  decoder_options.returns = options.returns;
  decoder_options.min_range_m = options.min_range_m;
  decoder_options.max_range_m = metadata.lidar.max_range_m;
  // Another model's product ID is decoded only when the timing says it is this model.
  decoder_options.model_overrides_product_id = seen.by_timing == model_id && seen.by_product_id != model_id;
  sensors::VelodyneSweepDecoder decoder(decoder_options);

  FLEETMAP_ASSIGN_OR_RETURN(PcapUdpReader reader, PcapUdpReader::open(pcap_path));
  SensorClock clock;
  std::optional<double> start_unix = options.start_unix_s;
  bool first_sweep = true;
  bool leading_sweep_complete = false;
  std::vector<LidarScan> completed;
  std::vector<GnssFix> rmc_fixes;
  double last_rmc_time_of_day = -1.0;
  double first_scan_s = 0.0, last_time_s = 0.0;
  const double cut_centideg = options.cut_azimuth_deg * 100.0;

  auto write_sweeps = [&]() -> Status {
    for (LidarScan& scan : completed) {
      if (first_sweep) {
        first_sweep = false;
        if (!leading_sweep_complete) {
          ++result.partial_sweeps_dropped;
          continue;
        }
      }
      if (scan.stamp_s < 0.0)
        return InvalidArgument("import-pcap: a sweep starts before --start-unix (stamp " +
                               std::to_string(scan.stamp_s) + " s)");
      if (result.scans == 0) first_scan_s = scan.stamp_s;
      result.points += scan.points.size();
      FLEETMAP_RETURN_IF_ERROR(writer.add(scan).with_context("import-pcap: scan " + std::to_string(result.scans)));
      ++result.scans;
      last_time_s = std::max(last_time_s, scan.stamp_s);
    }
    completed.clear();
    return Status::Ok();
  };

  PcapUdpDatagram d;
  VelodyneDataPacket packet;
  VelodynePositionPacket position;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool more, reader.next(d));
    if (!more) break;
    if (d.destination_port == options.data_port) {
      if (d.size != sensors::kVelodyneDataPacketBytes) {
        ++result.wrong_size;
        continue;
      }
      if (!sensors::decode_velodyne_data_packet(d.payload, d.size, packet).ok()) {
        ++result.corrupt_packets;
        continue;
      }
      ++result.data_packets;
      const double hour = clock.hour_start(packet.timestamp_us, d.capture_time_s);
      if (!start_unix) start_unix = std::floor(hour + packet.timestamp_us * 1e-6);
      if (result.data_packets == 1) {
        // The first sweep is whole only when the capture starts at the cut.
        const double gap = std::fmod(packet.blocks[0].azimuth_centideg - cut_centideg + 36000.0, 36000.0);
        leading_sweep_complete = gap < 100.0;
      }
      FLEETMAP_RETURN_IF_ERROR(
          decoder.add(packet, hour - *start_unix, completed)
              .with_context("import-pcap: " + pcap_path + " record at byte " + std::to_string(d.record_offset)));
      FLEETMAP_RETURN_IF_ERROR(write_sweeps());
    } else if (d.destination_port == options.position_port) {
      if (d.size != sensors::kVelodynePositionPacketBytes) {
        ++result.wrong_size;
        continue;
      }
      if (!sensors::decode_velodyne_position_packet(d.payload, d.size, position).ok()) {
        ++result.corrupt_packets;
        continue;
      }
      ++result.position_packets;
      if (!options.gnss_csv.empty() || !start_unix) continue;  // fixes before the first data packet are dropped
      const double hour = clock.hour_start(position.timestamp_us, d.capture_time_s);
      std::vector<sensors::NmeaMessage> messages;
      sensors::NmeaStreamParser parser;
      parser.feed(position.nmea, messages);
      parser.feed("\n", messages);
      const sensors::NmeaCounters& c = parser.counters();
      result.nmea.sentences += c.sentences;
      result.nmea.checksum_errors += c.checksum_errors;
      result.nmea.malformed += c.malformed;
      result.nmea.unsupported += c.unsupported;
      result.nmea.garbage_bytes += c.garbage_bytes;
      for (const sensors::NmeaMessage& m : messages) {
        const auto* rmc = std::get_if<sensors::NmeaRmc>(&m);
        if (!rmc || !rmc->valid || !rmc->has_position) continue;
        const double tod = rmc->time.seconds_of_day();
        if (tod == last_rmc_time_of_day) continue;  // the same fix echoed by the next packets
        last_rmc_time_of_day = tod;
        // PPS locked: the sensor's clock is UTC, so the fix's own time
        // (minutes and seconds past the hour) is exact; else the packet's.
        double fix_abs = hour + position.timestamp_us * 1e-6;
        if (position.pps_status == 2) {
          const double in_hour = std::fmod(tod, 3600.0);
          fix_abs = hour + in_hour;
          if (fix_abs - (hour + position.timestamp_us * 1e-6) > 1800.0) fix_abs -= 3600.0;
          if ((hour + position.timestamp_us * 1e-6) - fix_abs > 1800.0) fix_abs += 3600.0;
        }
        const double stamp = fix_abs - *start_unix;
        if (stamp < 0.0 || (!rmc_fixes.empty() && stamp <= rmc_fixes.back().stamp_s)) continue;
        rmc_fixes.push_back(
            fix_from_rmc(*rmc, stamp, options.rmc_position_std_m, options.origin ? options.origin->alt_m : 0.0));
      }
    } else {
      ++result.other_ports;
    }
  }
  LidarScan last;
  if (decoder.flush(last)) ++result.partial_sweeps_dropped;  // ends before the cut: not a whole sweep
  if (result.scans == 0)
    return InvalidArgument("import-pcap: " + pcap_path + " holds no whole sweep (" +
                           std::to_string(result.data_packets) + " data packets on port " +
                           std::to_string(options.data_port) + ")");
  result.pcap = reader.counters();
  result.lidar = decoder.counters();
  result.start_unix_s = *start_unix;

  if (options.gnss_csv.empty()) gnss = std::move(rmc_fixes);
  for (const ImuSample& m : imu) FLEETMAP_RETURN_IF_ERROR(writer.add(m));
  for (const GnssFix& m : gnss) FLEETMAP_RETURN_IF_ERROR(writer.add(m));
  for (const WheelSpeed& m : wheel) FLEETMAP_RETURN_IF_ERROR(writer.add(m));
  for (const PoseStamped& m : truth) FLEETMAP_RETURN_IF_ERROR(writer.add_ground_truth(m));
  result.imu = imu.size();
  result.gnss = gnss.size();
  result.wheel = wheel.size();
  result.ground_truth = truth.size();
  if (imu.empty()) result.warnings.push_back("no IMU: give --imu FILE");
  if (gnss.empty()) result.warnings.push_back("no GNSS: no valid $GPRMC in the position packets and no --gnss");

  DatasetMetadata& md = writer.metadata();
  if (!options.origin) {
    if (!gnss.empty()) {
      md.origin = {gnss.front().lat_deg, gnss.front().lon_deg, gnss.front().alt_m};
    } else {
      result.warnings.push_back("no georeference: origin 0, 0 (give --origin)");
    }
  }
  md.start_unix_s = *start_unix;
  double end_s = last_time_s + 0.1;
  if (!imu.empty()) end_s = std::max(end_s, imu.back().stamp_s);
  if (!gnss.empty()) end_s = std::max(end_s, gnss.back().stamp_s);
  md.duration_s = end_s;
  result.duration_s = end_s;
  const double lidar_span = last_time_s - first_scan_s;
  if (result.scans >= 2 && lidar_span > 0.0) md.rates.lidar_hz = (result.scans - 1) / lidar_span;
  // The sweep period from the rotation itself: sweep stamps fall on firing
  // blocks, so their spacing is off by up to a block.
  const double turns_per_s = decoder.mean_rotation_rate_hz();
  if (turns_per_s > 0.0) {
    md.lidar.sweep_period_s = 1.0 / turns_per_s;
    md.lidar.azimuth_resolution_deg = 360.0 * spec.sequence_period_us * 1e-6 * turns_per_s;
  }
  auto rate = [](std::size_t n, double first, double last_s, double fallback) {
    return n >= 2 && last_s > first ? (n - 1) / (last_s - first) : fallback;
  };
  if (!imu.empty()) md.rates.imu_hz = rate(imu.size(), imu.front().stamp_s, imu.back().stamp_s, md.rates.imu_hz);
  if (!gnss.empty()) md.rates.gnss_hz = rate(gnss.size(), gnss.front().stamp_s, gnss.back().stamp_s, 1.0);
  if (!wheel.empty())
    md.rates.wheel_hz = rate(wheel.size(), wheel.front().stamp_s, wheel.back().stamp_s, md.rates.wheel_hz);
  if (!truth.empty())
    md.rates.ground_truth_hz =
        rate(truth.size(), truth.front().stamp_s, truth.back().stamp_s, md.rates.ground_truth_hz);
  if (!options.prior_map_pcd.empty()) {
    fs::copy_file(options.prior_map_pcd, writer.path(files::kPriorMap), fs::copy_options::overwrite_existing, ec);
    if (ec) return Internal("import-pcap: copying the prior map: " + ec.message());
  }
  FLEETMAP_RETURN_IF_ERROR(writer.finish());

  if (out_exists) {
    fs::remove_all(out_dir, ec);
    if (ec) return Internal("import-pcap: removing the old " + out_dir + ": " + ec.message());
  }
  fs::rename(partial_dir, out_dir, ec);
  if (ec) return Internal("import-pcap: renaming " + partial_dir + " to " + out_dir + ": " + ec.message());
  partial_guard.release();
  return result;
}

}  // namespace fleetmap::dataset
