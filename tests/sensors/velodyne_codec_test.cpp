// Velodyne packets: byte layout, the manuals' timing tables, and simulated
// sweeps through encoder -> pcap -> decoder within the format's resolution.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "sensors/velodyne_packet.hpp"
#include "sensors/velodyne_sweep_decoder.hpp"
#include "sensors/velodyne_sweep_encoder.hpp"
#include "tests/sensors/velodyne_test_util.hpp"
#include "tools/dataset/pcap_udp.hpp"

namespace fleetmap::sensors {
namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("fleetmap_velodyne_" + name)).string();
}

VelodyneDataPacket sample_packet() {
  VelodyneDataPacket p;
  for (int b = 0; b < kVelodyneBlocksPerPacket; ++b) {
    auto& blk = p.blocks[static_cast<std::size_t>(b)];
    blk.azimuth_centideg = static_cast<std::uint16_t>(35990 + 40 * b) % 36000;
    for (int c = 0; c < kVelodyneChannelsPerBlock; ++c) {
      blk.distance[static_cast<std::size_t>(c)] = static_cast<std::uint16_t>(1000 + 97 * b + c);
      blk.intensity[static_cast<std::size_t>(c)] = static_cast<std::uint8_t>(3 * c + b);
    }
  }
  p.timestamp_us = 3599999000u;
  p.return_mode = 0x37;
  p.product_id = 0x22;
  return p;
}

TEST(VelodynePacket, LayoutMatchesTheManual) {
  const VelodyneDataPacket p = sample_packet();
  std::uint8_t bytes[kVelodyneDataPacketBytes];
  encode_velodyne_data_packet(p, bytes);
  // Block 1 at byte 100: flag FF EE, azimuth little-endian, first distance, its intensity.
  EXPECT_EQ(bytes[100], 0xFF);
  EXPECT_EQ(bytes[101], 0xEE);
  EXPECT_EQ(bytes[102] | (bytes[103] << 8), 30);  // (35990 + 40) % 36000
  EXPECT_EQ(bytes[104] | (bytes[105] << 8), 1097);
  EXPECT_EQ(bytes[106], 1);
  // Timestamp at 1200, factory bytes at 1204 (0x04DE - 42) and 1205.
  EXPECT_EQ(bytes[1200] | (bytes[1201] << 8) | (bytes[1202] << 16) | (static_cast<std::uint32_t>(bytes[1203]) << 24),
            3599999000u);
  EXPECT_EQ(bytes[1204], 0x37);
  EXPECT_EQ(bytes[1205], 0x22);
  VelodyneDataPacket back;
  ASSERT_TRUE(decode_velodyne_data_packet(bytes, sizeof bytes, back).ok());
  for (int b = 0; b < kVelodyneBlocksPerPacket; ++b) {
    EXPECT_EQ(back.blocks[b].azimuth_centideg, p.blocks[b].azimuth_centideg);
    EXPECT_EQ(back.blocks[b].distance, p.blocks[b].distance);
    EXPECT_EQ(back.blocks[b].intensity, p.blocks[b].intensity);
  }
  EXPECT_EQ(back.timestamp_us, p.timestamp_us);
  EXPECT_EQ(back.product_id, 0x22);
}

TEST(VelodynePacket, RefusesBadBytes) {
  std::uint8_t bytes[kVelodyneDataPacketBytes + 1];
  encode_velodyne_data_packet(sample_packet(), bytes);
  VelodyneDataPacket out;
  EXPECT_EQ(decode_velodyne_data_packet(bytes, 1205, out).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(decode_velodyne_data_packet(bytes, 1207, out).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(decode_velodyne_data_packet(bytes, 0, out).code(), StatusCode::kInvalidArgument);

  std::uint8_t bad[kVelodyneDataPacketBytes];
  std::copy(bytes, bytes + kVelodyneDataPacketBytes, bad);
  bad[501] = 0xDD;  // block 5's flag
  const Status flag = decode_velodyne_data_packet(bad, sizeof bad, out);
  EXPECT_EQ(flag.code(), StatusCode::kDataLoss);
  EXPECT_NE(flag.message().find("block 5"), std::string::npos) << flag;

  std::copy(bytes, bytes + kVelodyneDataPacketBytes, bad);
  bad[202] = 0x40;  // block 2 azimuth 0x9c40 = 40000
  bad[203] = 0x9c;
  EXPECT_EQ(decode_velodyne_data_packet(bad, sizeof bad, out).code(), StatusCode::kDataLoss);

  std::copy(bytes, bytes + kVelodyneDataPacketBytes, bad);
  bad[1203] = 0xF0;  // timestamp beyond 3.6e9 µs
  EXPECT_EQ(decode_velodyne_data_packet(bad, sizeof bad, out).code(), StatusCode::kDataLoss);

  std::copy(bytes, bytes + kVelodyneDataPacketBytes, bad);
  bad[1204] = 0x3A;
  EXPECT_EQ(decode_velodyne_data_packet(bad, sizeof bad, out).code(), StatusCode::kDataLoss);
  bad[1204] = 0x00;  // pre-factory-byte firmware: strongest
  ASSERT_TRUE(decode_velodyne_data_packet(bad, sizeof bad, out).ok());
  EXPECT_EQ(out.return_mode, 0x37);
}

TEST(VelodynePacket, PositionPacketCarriesTheSentence) {
  const std::string rmc = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A\r\n";
  std::uint8_t bytes[kVelodynePositionPacketBytes];
  encode_velodyne_position_packet(1234567u, 2, rmc, bytes);
  EXPECT_EQ(bytes[198] | (bytes[199] << 8) | (bytes[200] << 16), 1234567);
  EXPECT_EQ(bytes[202], 2);
  EXPECT_EQ(bytes[206], '$');
  VelodynePositionPacket p;
  ASSERT_TRUE(decode_velodyne_position_packet(bytes, sizeof bytes, p).ok());
  EXPECT_EQ(p.timestamp_us, 1234567u);
  EXPECT_EQ(p.pps_status, 2);
  EXPECT_EQ(p.nmea, rmc);
  EXPECT_EQ(decode_velodyne_position_packet(bytes, 511, p).code(), StatusCode::kInvalidArgument);
  // No NUL anywhere: the view stops at the payload's end.
  std::fill(bytes + 206, bytes + 512, 'x');
  ASSERT_TRUE(decode_velodyne_position_packet(bytes, sizeof bytes, p).ok());
  EXPECT_EQ(p.nmea.size(), 306u);
}

TEST(VelodyneTiming, TablesMatchTheManuals) {
  const VelodyneModelSpec& vlp16 = velodyne_spec(VelodyneModel::kVlp16);
  // VLP-16 manual §9.4: (55.296 * sequence) + (2.304 * laser); sequence = 2 * block + channel / 16.
  EXPECT_DOUBLE_EQ(velodyne_firing_offset_us(vlp16, 0, 0, false), 0.0);
  EXPECT_DOUBLE_EQ(velodyne_firing_offset_us(vlp16, 0, 15, false), 34.56);
  EXPECT_DOUBLE_EQ(velodyne_firing_offset_us(vlp16, 0, 16, false), 55.296);
  EXPECT_DOUBLE_EQ(velodyne_firing_offset_us(vlp16, 11, 31, false), 23 * 55.296 + 15 * 2.304);  // 1306.368
  EXPECT_DOUBLE_EQ(velodyne_firing_offset_us(vlp16, 3, 17, true), 3 * 55.296 + 2.304);  // dual: block 3 = firing 1
  EXPECT_EQ(vlp16.ring[0], 0);                                                          // -15 deg
  EXPECT_EQ(vlp16.ring[1], 8);                                                          // +1 deg
  EXPECT_EQ(vlp16.ring[15], 15);                                                        // +15 deg
  const VelodyneModelSpec& vlp32 = velodyne_spec(VelodyneModel::kVlp32c);
  // VLP-32C manual §9.4: lasers fire in pairs every 2.304 µs, one block per 55.296 µs sequence.
  EXPECT_DOUBLE_EQ(velodyne_firing_offset_us(vlp32, 0, 1, false), 0.0);
  EXPECT_DOUBLE_EQ(velodyne_firing_offset_us(vlp32, 0, 2, false), 2.304);
  EXPECT_DOUBLE_EQ(velodyne_firing_offset_us(vlp32, 5, 31, false), 5 * 55.296 + 15 * 2.304);
  EXPECT_EQ(vlp32.ring[0], 0);    // -25 deg
  EXPECT_EQ(vlp32.ring[29], 31);  // +15 deg
  EXPECT_DOUBLE_EQ(vlp32.distance_step_m, 0.004);
  const VelodyneModelSpec& hdl = velodyne_spec(VelodyneModel::kHdl32e);
  // HDL-32E manual Appendix E: -542.592 + 46.08 * block + 1.152 * DSR.
  EXPECT_NEAR(velodyne_firing_offset_us(hdl, 0, 0, false), -542.592, 1e-9);
  EXPECT_NEAR(velodyne_firing_offset_us(hdl, 7, 20, false), -542.592 + 7 * 46.08 + 20 * 1.152, 1e-9);
  EXPECT_NEAR(velodyne_firing_offset_us(hdl, 11, 31, false), 0.0, 1e-9);
  EXPECT_EQ(hdl.ring[0], 0);    // -30.67
  EXPECT_EQ(hdl.ring[31], 31);  // +10.67
  EXPECT_EQ(hdl.ring[15], 23);  // 0 deg: 23 lasers below it
}

struct RoundTrip {
  std::vector<testing::SimulatedFiring> firings;
  std::vector<LidarScan> sweeps;
  VelodyneEncodeCounters encoded;
  VelodyneDecodeCounters decoded;
};

// Two revolutions simulated, encoded, written to a pcap, read
// back and decoded.
RoundTrip simulate_encode_decode(VelodyneModel model, double cut_azimuth_deg) {
  const VelodyneModelSpec& spec = velodyne_spec(model);
  const sim::World world = testing::velodyne_room();
  const sim::RayCaster scene = sim::testing::build_caster(world);
  const double rate_hz = 10.0, t0 = 10800.0 - 0.05, az0 = 250.0;  // crosses an hour boundary
  const int sequences = static_cast<int>(2.0 / (rate_hz * spec.sequence_period_us * 1e-6));
  RoundTrip rt;
  rt.firings = testing::simulate_velodyne_firings(scene, model, t0, az0, rate_hz, sequences, 11);
  const LidarScan scan = testing::firings_to_scan(rt.firings, model);

  VelodyneSweepEncoderOptions eo;
  eo.model = model;
  eo.rotation_rate_hz = rate_hz;
  VelodyneSweepEncoder encoder(eo, t0, az0);
  std::vector<VelodyneEncodedPacket> packets;
  encoder.add(scan, scan.stamp_s, packets);
  encoder.flush(packets);
  rt.encoded = encoder.counters();

  const std::string path = temp_path(std::string(spec.name) + ".pcap");
  {
    auto writer = dataset::PcapUdpWriter::create(path);
    EXPECT_TRUE(writer.ok()) << writer.status();
    for (const VelodyneEncodedPacket& p : packets)
      EXPECT_TRUE(writer->write(p.timestamp_s, 2368, 2368, p.bytes.data(), p.bytes.size()).ok());
    EXPECT_TRUE(writer->close().ok());
  }
  VelodyneSweepDecoderOptions dopt;
  dopt.model = model;
  dopt.cut_azimuth_deg = cut_azimuth_deg;
  VelodyneSweepDecoder decoder(dopt);
  auto reader = dataset::PcapUdpReader::open(path);
  EXPECT_TRUE(reader.ok()) << reader.status();
  dataset::PcapUdpDatagram d;
  double hour = -1.0;
  while (true) {
    auto more = reader->next(d);
    EXPECT_TRUE(more.ok()) << more.status();
    if (!more.ok() || !*more) break;
    VelodyneDataPacket packet;
    EXPECT_TRUE(decode_velodyne_data_packet(d.payload, d.size, packet).ok());
    // The hour from the capture's clock, as the importer does.
    hour = std::round((d.capture_time_s - packet.timestamp_us * 1e-6) / 3600.0) * 3600.0;
    EXPECT_TRUE(decoder.add(packet, hour, rt.sweeps).ok());
  }
  LidarScan last;
  if (decoder.flush(last)) rt.sweeps.push_back(std::move(last));
  rt.decoded = decoder.counters();
  std::filesystem::remove(path);
  return rt;
}

class VelodyneRoundTrip : public ::testing::TestWithParam<VelodyneModel> {};

TEST_P(VelodyneRoundTrip, SimulatedSweepsDecodeWithinTheFormatResolution) {
  const VelodyneModel model = GetParam();
  const VelodyneModelSpec& spec = velodyne_spec(model);
  const RoundTrip rt = simulate_encode_decode(model, 90.0);
  ASSERT_GT(rt.firings.size(), 10000u);
  EXPECT_EQ(rt.encoded.points, rt.firings.size());
  EXPECT_EQ(rt.encoded.collisions, 0u);
  EXPECT_EQ(rt.encoded.late, 0u);
  EXPECT_EQ(rt.encoded.bad_points, 0u);
  // 250 deg start, cut at 90: a partial sweep, a whole one, a partial one.
  ASSERT_EQ(rt.sweeps.size(), 3u);
  std::vector<const LidarPoint*> points;
  std::vector<double> times;
  for (const LidarScan& s : rt.sweeps) {
    for (const LidarPoint& p : s.points) {
      points.push_back(&p);
      times.push_back(s.stamp_s + static_cast<double>(p.time_offset_s));
    }
  }
  ASSERT_EQ(points.size(), rt.firings.size());
  double worst_range = 0, worst_azimuth = 0, worst_time = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const testing::SimulatedFiring& f = rt.firings[i];
    const LidarPoint& p = *points[i];
    const double x = p.x_m, y = p.y_m, z = p.z_m;
    const double r = std::sqrt(x * x + y * y + z * z);
    ASSERT_EQ(p.ring, spec.ring[static_cast<std::size_t>(f.laser)]) << i;
    EXPECT_EQ(p.intensity, f.intensity) << i;
    // Range: half a distance unit (plus float rounding of the point).
    worst_range = std::max(worst_range, std::abs(r - f.range_m));
    EXPECT_LE(std::abs(r - f.range_m), spec.distance_step_m / 2 + 2e-5 * r) << i;
    // Elevation: the laser's.
    EXPECT_NEAR(std::asin(z / r) * kRadToDeg, spec.elevation_deg[static_cast<std::size_t>(f.laser)], 1e-3) << i;
    // Azimuth: the block's 0.01 deg (half of it rounded away) plus the
    // packet's mean step's rounding (0.01 deg over its 11 steps, times the
    // point's fraction of the block): within the format's 0.01 deg.
    double az_err = std::fmod(velodyne_azimuth_deg(p) - f.azimuth_deg, 360.0);
    if (az_err > 180) az_err -= 360;
    if (az_err < -180) az_err += 360;
    worst_azimuth = std::max(worst_azimuth, std::abs(az_err));
    EXPECT_LE(std::abs(az_err), 0.01) << i;
    // Time: the timestamp's 1 µs.
    worst_time = std::max(worst_time, std::abs(times[i] - f.time_s));
    EXPECT_LE(std::abs(times[i] - f.time_s), 0.5e-6 + 1e-8) << i;
  }
  std::printf("%s: %zu points, worst range %.4f mm, azimuth %.4f deg, time %.3f us\n", spec.name, points.size(),
              worst_range * 1e3, worst_azimuth, worst_time * 1e6);
  // The whole sweep starts at the cut and spans one revolution.
  const LidarScan& whole = rt.sweeps[1];
  EXPECT_NEAR(velodyne_azimuth_deg(whole.points.front()) - spec.azimuth_offset_deg[0], 90.0,
              360.0 * 10.0 * spec.block_period_us() * 1e-6 + 4.3);
  EXPECT_NEAR(whole.points.back().time_offset_s, 0.1, 0.001);
}

INSTANTIATE_TEST_SUITE_P(Models, VelodyneRoundTrip,
                         ::testing::Values(VelodyneModel::kVlp16, VelodyneModel::kVlp32c, VelodyneModel::kHdl32e),
                         [](const ::testing::TestParamInfo<VelodyneModel>& param_info) {
                           std::string n = velodyne_spec(param_info.param).name;
                           n.erase(std::remove(n.begin(), n.end(), '-'), n.end());
                           return n;
                         });

double range_of(const LidarPoint& p) {
  const double x = p.x_m, y = p.y_m, z = p.z_m;
  return std::sqrt(x * x + y * y + z * z);
}

// A simulator-style sweep: 1800 columns per revolution sharing one azimuth,
// rings 2.304 µs apart; the sensor fires 1808.4 sequences per revolution.
TEST(VelodyneEncoder, CoarserSweepKeepsEveryPointWithinASlot) {
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  const VelodyneModelSpec& spec = velodyne_spec(VelodyneModel::kVlp16);
  LidarScan scan;
  scan.stamp_s = 50.0;
  for (int col = 0; col < 1800; ++col) {
    for (int ring = 0; ring < 16; ++ring) {
      const double az = col * 0.2 * kDeg, el = (-15.0 + 2 * ring) * kDeg, r = 5.0 + 0.01 * col;
      LidarPoint p;
      p.x_m = static_cast<float>(r * std::cos(el) * std::cos(az));
      p.y_m = static_cast<float>(-r * std::cos(el) * std::sin(az));
      p.z_m = static_cast<float>(r * std::sin(el));
      p.ring = static_cast<std::uint16_t>(ring);
      p.time_offset_s = static_cast<float>(col / 18000.0 + ring * 2.304e-6);
      scan.points.push_back(p);
    }
  }
  VelodyneSweepEncoder encoder({}, 50.0, 0.0);
  std::vector<VelodyneEncodedPacket> packets;
  encoder.add(scan, scan.stamp_s, packets);
  encoder.flush(packets);
  EXPECT_EQ(encoder.counters().points, scan.points.size());
  EXPECT_EQ(encoder.counters().collisions, 0u);
  VelodyneSweepDecoderOptions o;
  o.cut_azimuth_deg = 359.0;
  VelodyneSweepDecoder decoder(o);
  std::vector<LidarScan> sweeps;
  for (const auto& e : packets) {
    VelodyneDataPacket p;
    ASSERT_TRUE(decode_velodyne_data_packet(e.bytes.data(), e.bytes.size(), p).ok());
    ASSERT_TRUE(decoder.add(p, 0.0, sweeps).ok());
  }
  LidarScan last;
  if (decoder.flush(last)) sweeps.push_back(last);
  std::size_t n = 0;
  std::vector<int> column_of_ring(16, 0);
  const double slot_deg = 360.0 * 10.0 * spec.sequence_period_us * 1e-6;
  for (const LidarScan& s : sweeps) {
    for (const LidarPoint& p : s.points) {
      // In firing order, ring by ring, the columns come back in order, each
      // within one slot of its azimuth (half a slot unless it was moved).
      const int col = column_of_ring[p.ring]++;
      double err = velodyne_azimuth_deg(p) - col * 0.2;
      if (err > 180) err -= 360;
      EXPECT_LE(std::abs(err), slot_deg + 0.015) << n;
      EXPECT_NEAR(range_of(p), 5.0 + 0.01 * col, 0.0011) << n;
      ++n;
    }
  }
  EXPECT_EQ(n, scan.points.size());
}

VelodyneDataPacket dual_packet() {
  VelodyneDataPacket p;
  p.return_mode = 0x39;
  p.product_id = 0x22;
  p.timestamp_us = 1000;
  for (int b = 0; b < kVelodyneBlocksPerPacket; ++b)
    p.blocks[static_cast<std::size_t>(b)].azimuth_centideg = static_cast<std::uint16_t>(1000 + 40 * (b / 2));
  // Channel 0: last 10 m dim, strongest 20 m bright. Channel 1: one return
  // (both blocks equal). Channel 2: last is the strongest (brighter), the
  // odd block holds the second strongest. Channel 3: no return.
  for (int pair = 0; pair < 6; ++pair) {
    auto& last = p.blocks[static_cast<std::size_t>(2 * pair)];
    auto& strong = p.blocks[static_cast<std::size_t>(2 * pair + 1)];
    last.distance[0] = 10000 / 2;
    last.intensity[0] = 10;
    strong.distance[0] = 20000 / 2;
    strong.intensity[0] = 200;
    last.distance[1] = strong.distance[1] = 5000 / 2;
    last.intensity[1] = strong.intensity[1] = 50;
    last.distance[2] = 30000 / 2;
    last.intensity[2] = 90;
    strong.distance[2] = 8000 / 2;
    strong.intensity[2] = 40;
  }
  return p;
}

std::vector<LidarPoint> decode_one(const VelodyneDataPacket& p, VelodyneReturnSelection sel, Status* status = nullptr,
                                   VelodyneDecodeCounters* counters = nullptr) {
  VelodyneSweepDecoderOptions o;
  o.returns = sel;
  VelodyneSweepDecoder d(o);
  std::vector<LidarScan> done;
  const Status s = d.add(p, 0.0, done);
  if (status) *status = s;
  LidarScan last;
  if (d.flush(last)) done.push_back(last);
  if (counters) *counters = d.counters();
  std::vector<LidarPoint> out;
  for (const LidarScan& scan : done) out.insert(out.end(), scan.points.begin(), scan.points.end());
  return out;
}

TEST(VelodyneDualReturn, SelectsLastStrongestOrBoth) {
  const VelodyneDataPacket p = dual_packet();
  const auto last = decode_one(p, VelodyneReturnSelection::kLast);
  ASSERT_EQ(last.size(), 6u * 3);
  EXPECT_NEAR(range_of(last[0]), 10.0, 1e-3);
  EXPECT_NEAR(range_of(last[2]), 30.0, 1e-3);
  const auto strongest = decode_one(p, VelodyneReturnSelection::kStrongest);
  ASSERT_EQ(strongest.size(), 6u * 3);
  EXPECT_NEAR(range_of(strongest[0]), 20.0, 1e-3);  // the brighter odd block
  EXPECT_NEAR(range_of(strongest[1]), 5.0, 1e-3);
  EXPECT_NEAR(range_of(strongest[2]), 30.0, 1e-3);  // the last return was the strongest
  VelodyneDecodeCounters c;
  const auto both = decode_one(p, VelodyneReturnSelection::kDual, nullptr, &c);
  ASSERT_EQ(both.size(), 6u * 5);  // channel 1's repeated return once
  EXPECT_EQ(c.dual_duplicates, 6u);
  // A pair is one firing: both returns have the same time.
  EXPECT_EQ(both[0].time_offset_s, both[1].time_offset_s);
}

TEST(VelodyneDecoder, RefusesTheWrongModelAndAbsentReturns) {
  VelodyneDataPacket p = sample_packet();
  Status s;
  decode_one(p, VelodyneReturnSelection::kLast, &s);  // a strongest-return packet
  EXPECT_EQ(s.code(), StatusCode::kFailedPrecondition) << s;
  decode_one(p, VelodyneReturnSelection::kDual, &s);
  EXPECT_EQ(s.code(), StatusCode::kFailedPrecondition) << s;
  decode_one(p, VelodyneReturnSelection::kStrongest, &s);
  EXPECT_TRUE(s.ok()) << s;
  p.product_id = 0x28;  // a VLP-32C's packet for a VLP-16 decoder
  decode_one(p, VelodyneReturnSelection::kAuto, &s);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find("VLP-32C"), std::string::npos) << s;
}

TEST(VelodyneDecoder, DropsReorderedPacketsAndCountsMissingReturns) {
  VelodyneSweepDecoder d({});
  VelodyneDataPacket p = sample_packet();
  p.timestamp_us = 5000;
  p.blocks[0].distance[3] = 0;
  std::vector<LidarScan> done;
  ASSERT_TRUE(d.add(p, 0.0, done).ok());
  p.timestamp_us = 4000;  // earlier: a reordered datagram
  ASSERT_TRUE(d.add(p, 0.0, done).ok());
  EXPECT_EQ(d.counters().packets, 1u);
  EXPECT_EQ(d.counters().reordered_packets, 1u);
  EXPECT_EQ(d.counters().no_return, 1u);
  EXPECT_EQ(d.counters().points, 12u * 32 - 1);
}

TEST(VelodyneDecoder, StoppedMotorStillCutsSweeps) {
  VelodyneSweepDecoderOptions o;
  o.max_sweep_duration_s = 0.05;
  VelodyneSweepDecoder d(o);
  VelodyneDataPacket p = sample_packet();
  for (auto& b : p.blocks) b.azimuth_centideg = 4500;  // never reaches the cut
  std::vector<LidarScan> done;
  for (int k = 0; k < 200; ++k) {
    p.timestamp_us = static_cast<std::uint32_t>(1000 + 1327 * k);
    ASSERT_TRUE(d.add(p, 0.0, done).ok());
  }
  EXPECT_GE(done.size(), 4u);
  EXPECT_EQ(d.counters().forced_cuts, done.size());
  for (const LidarScan& s : done) EXPECT_LE(s.points.back().time_offset_s, 0.052f);
}

}  // namespace
}  // namespace fleetmap::sensors
