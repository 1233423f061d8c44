// Real Velodyne captures (tests/data/lidar_utils_velodyne, README there):
// a VLP-16 capture of 84 data packets, imported as a dataset, and an HDL-32E
// capture of 91 data packets and 9 position packets, decoded packet by
// packet. The checks are physical: points per sweep for the sensor, every
// ring present, per-point times increasing and spanning one revolution,
// ranges within the sensor's limits, the rotation rate, and the NMEA fix at
// the place the capture's own RMC sentence names.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>
#include <vector>

#include "sensors/nmea.hpp"
#include "sensors/velodyne_model.hpp"
#include "sensors/velodyne_packet.hpp"
#include "sensors/velodyne_sweep_decoder.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/pcap_udp.hpp"
#include "tools/dataset/velodyne_import.hpp"

namespace fleetmap::dataset {
namespace {

namespace fs = std::filesystem;

const fs::path kData = fs::path(FLEETMAP_SHARED_DATA_DIR) / "lidar_utils_velodyne";

double range_of(const LidarPoint& p) { return std::sqrt(p.x_m * p.x_m + p.y_m * p.y_m + p.z_m * p.z_m); }

// Over the points of one sweep as stored (ring by ring, each in firing order).
struct PointStats {
  std::set<int> rings;
  std::size_t backwards = 0;  // a point earlier than the one before it on its ring
  double first_time_s = 1e9, last_time_s = -1e9, min_range_m = 1e9, max_range_m = 0.0;
};

PointStats stats_of(const std::vector<LidarPoint>& points) {
  PointStats s;
  std::map<int, float> last_on_ring;
  for (const LidarPoint& p : points) {
    s.rings.insert(p.ring);
    const auto it = last_on_ring.find(p.ring);
    if (it != last_on_ring.end() && p.time_offset_s < it->second) ++s.backwards;
    last_on_ring[p.ring] = p.time_offset_s;
    s.first_time_s = std::min(s.first_time_s, static_cast<double>(p.time_offset_s));
    s.last_time_s = std::max(s.last_time_s, static_cast<double>(p.time_offset_s));
    s.min_range_m = std::min(s.min_range_m, range_of(p));
    s.max_range_m = std::max(s.max_range_m, range_of(p));
  }
  return s;
}

TEST(RealVelodyneCapture, AVlp16SweepImportsWithTheSensorsGeometryAndTiming) {
  const fs::path capture = kData / "velodyne_vlp16.pcap";
  if (!fs::exists(capture)) GTEST_SKIP() << capture << " is absent";
  const fs::path out = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / ("real_vlp16_" + std::to_string(::getpid()));
  fs::remove_all(out);
  VelodyneImportOptions o;
  // The capture starts at azimuth 250.35 deg and turns 400 deg: one whole
  // sweep from 260 deg.
  o.cut_azimuth_deg = 260.0;
  const auto r = import_velodyne_pcap(capture.string(), out.string(), o);
  ASSERT_TRUE(r.ok()) << r.status();
  // Its packets carry the HDL-32E's product ID (0x21) but fire as a VLP-16
  // (24 firing sequences of 55.296 us per packet): the timing decides.
  EXPECT_EQ(r->model, "VLP-16");
  EXPECT_EQ(r->lidar.other_product_id, 84u);
  EXPECT_EQ(r->data_packets, 84u);
  // Written by VeloView's packet writer: the position packets' IPv4 length
  // is the data packets' (1234 bytes), the UDP length theirs.
  EXPECT_EQ(r->position_packets, 16u);
  EXPECT_EQ(r->pcap.ip_length_overstated, 16u);
  EXPECT_EQ(r->pcap.bad_headers, 0u);
  EXPECT_EQ(r->corrupt_packets, 0u);
  EXPECT_EQ(r->gnss, 0u);  // no GPS receiver on this sensor: the position packets hold no NMEA
  ASSERT_EQ(r->scans, 1u);

  auto ds = DatasetReader::open(out.string());
  ASSERT_TRUE(ds.ok()) << ds.status();
  const DatasetMetadata& md = ds->metadata();
  EXPECT_EQ(md.lidar.ring_count(), 16);
  EXPECT_DOUBLE_EQ(md.lidar.elevations_deg.front(), -15.0);
  EXPECT_DOUBLE_EQ(md.lidar.elevations_deg.back(), 15.0);
  // 4.76 deg per 1.327 ms packet: 600 rpm.
  EXPECT_NEAR(md.lidar.sweep_period_s, 0.1, 0.002);
  EXPECT_NEAR(md.lidar.azimuth_resolution_deg, 0.2, 0.005);
  // Recorded 2014-11-10 18:36:57 UTC (the host's clock); without GPS the
  // sensor's clock runs free, so only its hour comes from the host.
  EXPECT_NEAR(md.start_unix_s, 1415644617.0, 1800.0);

  auto scan = ds->scans().read(0);
  ASSERT_TRUE(scan.ok()) << scan.status();
  const auto& points = scan->points;
  // 16 lasers x 1800 firings at most (0.2 deg); open sky and glass return nothing.
  EXPECT_GT(points.size(), 10000u);
  EXPECT_LE(points.size(), 16u * 1810u);
  const PointStats stats = stats_of(points);
  EXPECT_EQ(stats.rings.size(), 16u);
  EXPECT_EQ(*stats.rings.begin(), 0);
  EXPECT_EQ(*stats.rings.rbegin(), 15);
  EXPECT_EQ(stats.backwards, 0u) << "per-point times go backwards within a ring";
  EXPECT_GE(stats.first_time_s, 0.0);
  // One turn: 0.1 s less the last firings' no-returns.
  EXPECT_NEAR(stats.last_time_s, 0.1, 0.006);
  const double min_range = stats.min_range_m, max_range = stats.max_range_m;
  // The VLP-16 measures from under a metre to 100 m (2 mm units).
  EXPECT_GT(min_range, 0.3);
  EXPECT_LT(max_range, 131.0);
  fs::remove_all(out);
}

TEST(RealVelodyneCapture, AnHdl32eCaptureDecodesWithItsRingsAndItsGprmcFix) {
  const fs::path capture = kData / "velodyne_vlp32.pcap";  // the upstream name; an HDL-32E (see the README)
  if (!fs::exists(capture)) GTEST_SKIP() << capture << " is absent";
  auto reader = PcapUdpReader::open(capture.string());
  ASSERT_TRUE(reader.ok()) << reader.status();
  sensors::VelodyneSweepDecoderOptions options;
  options.model = sensors::VelodyneModel::kHdl32e;
  sensors::VelodyneSweepDecoder decoder(options);
  std::vector<LidarScan> completed;
  std::vector<sensors::NmeaRmc> fixes;
  PcapUdpDatagram d;
  sensors::VelodyneDataPacket packet;
  sensors::VelodynePositionPacket position;
  std::size_t data_packets = 0;
  std::uint32_t first_us = 0, last_us = 0;
  for (;;) {
    auto more = reader->next(d);
    ASSERT_TRUE(more.ok()) << more.status();
    if (!*more) break;
    if (d.destination_port == 2368) {
      ASSERT_TRUE(sensors::decode_velodyne_data_packet(d.payload, d.size, packet).ok());
      EXPECT_EQ(packet.product_id, 0x21);  // HDL-32E
      if (data_packets++ == 0) first_us = packet.timestamp_us;
      last_us = packet.timestamp_us;
      ASSERT_TRUE(decoder.add(packet, 0.0, completed).ok());
    } else if (d.destination_port == 8308) {
      ASSERT_TRUE(sensors::decode_velodyne_position_packet(d.payload, d.size, position).ok());
      sensors::NmeaStreamParser parser;
      std::vector<sensors::NmeaMessage> messages;
      parser.feed(position.nmea, messages);
      parser.feed("\n", messages);
      EXPECT_EQ(parser.counters().checksum_errors, 0u);
      for (const auto& m : messages) {
        if (const auto* rmc = std::get_if<sensors::NmeaRmc>(&m)) fixes.push_back(*rmc);
      }
    }
  }
  EXPECT_EQ(data_packets, 91u);
  // The HDL-32E sends a packet every 12 x 46.08 us.
  EXPECT_NEAR(static_cast<double>(last_us - first_us) / (data_packets - 1), 552.96, 2.0);
  // 91 packets turn 216 deg from 221.7 deg: through the cut at 0 deg, so a
  // sweep closes there and the rest is flushed. Their points together:
  LidarScan rest;
  ASSERT_TRUE(decoder.flush(rest));
  ASSERT_EQ(completed.size(), 1u);
  std::vector<LidarPoint> all;
  for (const LidarScan* sweep : {&completed.front(), &rest}) {
    const PointStats stats = stats_of(sweep->points);
    EXPECT_EQ(stats.backwards, 0u) << "per-point times go backwards within a ring";
    for (LidarPoint p : sweep->points) {
      p.time_offset_s = static_cast<float>(sweep->stamp_s - completed.front().stamp_s + p.time_offset_s);
      all.push_back(p);
    }
  }
  const PointStats stats = stats_of(all);
  // 32 lasers x 12 blocks x 91 packets fired; on a road most return.
  EXPECT_GT(all.size(), 91u * 12u * 32u / 2u);
  EXPECT_LE(all.size(), 91u * 12u * 32u);
  EXPECT_EQ(stats.rings.size(), 32u);
  EXPECT_EQ(*stats.rings.rbegin(), 31);
  EXPECT_NEAR(stats.last_time_s - stats.first_time_s, 90 * 552.96e-6, 1e-3);
  // The HDL-32E ranges to 80-100 m by its data sheet; its format, to 131 m.
  EXPECT_GT(stats.min_range_m, 0.3);
  EXPECT_LT(stats.max_range_m, 131.0);

  // "$GPRMC,214616,A,3708.3443,N,12139.4299,W,009.7,040.6,111212,...": Morgan
  // Hill, California, 2012-12-11 21:46:16 UTC, driving at 9.7 knots.
  ASSERT_FALSE(fixes.empty());
  const sensors::NmeaRmc& fix = fixes.front();
  EXPECT_TRUE(fix.valid);
  ASSERT_TRUE(fix.has_position);
  EXPECT_NEAR(fix.lat_deg, 37.0 + 8.3443 / 60.0, 1e-7);
  EXPECT_NEAR(fix.lon_deg, -(121.0 + 39.4299 / 60.0), 1e-7);
  EXPECT_NEAR(fix.time.seconds_of_day(), 21 * 3600 + 46 * 60 + 16, 1e-6);
}

}  // namespace
}  // namespace fleetmap::dataset
