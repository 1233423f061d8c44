// dataset import-pcap on synthesised captures: a simulated VLP-16 with
// position packets and junk frames becomes a dataset that reads back; bad
// captures give clear errors and leave nothing at OUT.
#include "tools/dataset/velodyne_import.hpp"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "sensors/nmea.hpp"
#include "sensors/velodyne_sweep_encoder.hpp"
#include "tests/sensors/velodyne_test_util.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/pcap_udp.hpp"

namespace fleetmap::dataset {
namespace {

namespace fs = std::filesystem;
using sensors::VelodyneModel;

class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = (fs::temp_directory_path() / (std::string("fleetmap_pcap_") + info->name())).string();
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string operator/(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

struct CaptureOptions {
  std::uint16_t data_port = 2368;
  bool junk = true;           // wrong-size datagram, other port, ARP frame, IPv4 fragment
  bool garbage_nmea = false;  // position packets with bad checksums and noise
};

constexpr double kStartUnix = 1700000000.0;  // 2023-11-14 22:13:20 UTC
constexpr double kLat = 48.1173, kLon = 11.5167;

struct Capture {
  std::vector<sensors::testing::SimulatedFiring> firings;
  std::size_t fixes = 0;
};

// 2.5 revolutions of a VLP-16 starting at azimuth 0, a $GPRMC every 0.1 s
// moving north 1 m per fix, written as a capture.
Capture write_capture(const std::string& path, const CaptureOptions& o = {}) {
  const sim::World world = sensors::testing::velodyne_room();
  const sim::RayCaster scene = sim::testing::build_caster(world);
  const double t0 = kStartUnix + 0.25;
  const auto& spec = sensors::velodyne_spec(VelodyneModel::kVlp16);
  const int sequences = static_cast<int>(2.5 / (10.0 * spec.sequence_period_us * 1e-6));
  Capture c;
  c.firings = sensors::testing::simulate_velodyne_firings(scene, VelodyneModel::kVlp16, t0, 0.0, 10.0, sequences, 5);
  const LidarScan scan = sensors::testing::firings_to_scan(c.firings, VelodyneModel::kVlp16);
  sensors::VelodyneSweepEncoder encoder({}, t0, 0.0);
  std::vector<sensors::VelodyneEncodedPacket> packets;
  encoder.add(scan, scan.stamp_s, packets);
  encoder.flush(packets);

  auto writer = PcapUdpWriter::create(path);
  EXPECT_TRUE(writer.ok()) << writer.status();
  double next_fix = kStartUnix + 0.3;
  int fix_index = 0;
  for (std::size_t i = 0; i < packets.size(); ++i) {
    const auto& p = packets[i];
    while (next_fix <= p.timestamp_s) {
      sensors::NmeaRmc rmc;
      const double day = std::fmod(next_fix, 86400.0);
      rmc.time.hour = static_cast<int>(day / 3600);
      rmc.time.minute = static_cast<int>(std::fmod(day, 3600.0) / 60);
      rmc.time.second = std::fmod(day, 60.0);
      rmc.valid = true;
      rmc.has_position = true;
      rmc.lat_deg = kLat + fix_index * 1.0 / 111200.0;
      rmc.lon_deg = kLon;
      std::string text = sensors::format_nmea_rmc(rmc);
      if (o.garbage_nmea) text = (fix_index % 2 ? "\x01\x02noise" : "$GPRMC,1,2,3*00\r\n");
      std::uint8_t bytes[sensors::kVelodynePositionPacketBytes];
      const double hour = std::floor(next_fix / 3600) * 3600;
      sensors::encode_velodyne_position_packet(static_cast<std::uint32_t>(std::llround((next_fix - hour) * 1e6)), 2,
                                               text, bytes);
      // A few position packets echo the same fix, as a sensor does.
      for (int k = 0; k < 3; ++k) EXPECT_TRUE(writer->write(next_fix + k * 0.01, 8308, 8308, bytes, sizeof bytes).ok());
      next_fix += 0.1;
      ++fix_index;
    }
    EXPECT_TRUE(writer->write(p.timestamp_s, o.data_port, o.data_port, p.bytes.data(), p.bytes.size()).ok());
    if (o.junk && i == 10) {
      EXPECT_TRUE(writer->write(p.timestamp_s, 2368, 2368, p.bytes.data(), 1000).ok());  // wrong size
      EXPECT_TRUE(writer->write(p.timestamp_s, 5000, 9999, p.bytes.data(), 64).ok());    // another port
      std::uint8_t arp[42] = {};
      arp[12] = 0x08;
      arp[13] = 0x06;
      EXPECT_TRUE(writer->write_frame(p.timestamp_s, arp, sizeof arp).ok());
      // A copy of a data frame marked as a first fragment (more fragments).
      std::vector<std::uint8_t> frame(14 + 20 + 8 + 100, 0);
      frame[12] = 0x08;
      frame[14] = 0x45;
      frame[16] = 0;
      frame[17] = 128;
      frame[20] = 0x20;  // MF
      frame[23] = 17;
      EXPECT_TRUE(writer->write_frame(p.timestamp_s, frame.data(), frame.size()).ok());
    }
  }
  c.fixes = static_cast<std::size_t>(fix_index);
  EXPECT_TRUE(writer->close().ok());
  return c;
}

TEST(VelodyneImport, SimulatedCaptureBecomesADataset) {
  TempDir dir;
  const Capture cap = write_capture(dir / "run.pcap");
  const auto r = import_velodyne_pcap(dir / "run.pcap", dir / "out", {});
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->model, "VLP-16");  // from the product ID
  EXPECT_EQ(r->scans, 2u);        // two whole sweeps from azimuth 0; the last half one is dropped
  EXPECT_EQ(r->partial_sweeps_dropped, 1u);
  EXPECT_EQ(r->wrong_size, 1u);
  EXPECT_EQ(r->other_ports, 1u);
  EXPECT_EQ(r->pcap.not_ipv4, 1u);
  EXPECT_EQ(r->pcap.fragments, 1u);
  EXPECT_DOUBLE_EQ(r->start_unix_s, kStartUnix);
  EXPECT_FALSE(fs::exists(dir / "out.partial"));

  auto reader = DatasetReader::open(dir / "out");
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ(reader->metadata().lidar.model, "VLP-16");
  EXPECT_EQ(reader->metadata().lidar.ring_count(), 16);
  EXPECT_NEAR(reader->metadata().rates.lidar_hz, 10.0, 0.05);
  ASSERT_EQ(reader->scans().size(), 2u);
  // Sweep 0: the firings of the first revolution, in the same order within each ring.
  auto scan = reader->scans().read(0);
  ASSERT_TRUE(scan.ok()) << scan.status();
  EXPECT_NEAR(scan->stamp_s, 0.25, 1e-6);
  // The sweep ends where a block's azimuth (that of its first firing) wraps past 0.
  std::vector<std::vector<const sensors::testing::SimulatedFiring*>> by_ring(16);
  const auto& spec = sensors::velodyne_spec(VelodyneModel::kVlp16);
  const double block_s = spec.block_period_us() * 1e-6;
  for (const auto& f : cap.firings) {
    const double block_start = std::floor((f.time_s - (kStartUnix + 0.25)) / block_s + 1e-3) *
                               block_s;  // absolute times near 1.7e9 s carry 0.2 µs
    if (std::lround(360.0 * 10.0 * block_start * 100.0) < 36000) by_ring[spec.ring[f.laser]].push_back(&f);
  }
  std::size_t expected = 0;
  for (const auto& v : by_ring) expected += v.size();
  ASSERT_EQ(scan->points.size(), expected);
  std::vector<std::size_t> seen(16, 0);
  for (const LidarPoint& p : scan->points) {
    const auto& f = *by_ring[p.ring][seen[p.ring]++];
    const double x = p.x_m, y = p.y_m, z = p.z_m;
    // The dataset's own quantization (2 mm range, 2 pi / 65536 azimuth) on top of the packet's.
    EXPECT_NEAR(std::sqrt(x * x + y * y + z * z), f.range_m, 0.0021);
    EXPECT_NEAR(scan->stamp_s + static_cast<double>(p.time_offset_s), f.time_s - kStartUnix, 2e-6);
  }
  // GNSS from the position packets: one fix per RMC, not per echo.
  ASSERT_EQ(cap.fixes, 2u);
  ASSERT_EQ(reader->gnss().size(), cap.fixes);
  EXPECT_NEAR(reader->gnss()[0].stamp_s, 0.3, 1e-6);
  EXPECT_NEAR(reader->gnss()[1].lat_deg, kLat + 1.0 / 111200.0, 1e-9);
  EXPECT_NEAR(reader->gnss()[1].stamp_s, 0.4, 1e-6);
  EXPECT_FALSE(reader->gnss()[0].heading_valid);
  EXPECT_NEAR(reader->metadata().origin.lat_deg, kLat, 1e-9);
}

TEST(VelodyneImport, TruncatedCaptureNamesTheOffsetAndLeavesNothing) {
  TempDir dir;
  write_capture(dir / "run.pcap");
  const auto size = fs::file_size(dir / "run.pcap");
  fs::resize_file(dir / "run.pcap", size - 500);  // ends inside the last record
  const auto r = import_velodyne_pcap(dir / "run.pcap", dir / "out", {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss) << r.status();
  EXPECT_NE(r.status().message().find("truncated"), std::string::npos) << r.status();
  EXPECT_NE(r.status().message().find("byte"), std::string::npos) << r.status();
  EXPECT_FALSE(fs::exists(dir / "out"));
  EXPECT_FALSE(fs::exists(dir / "out.partial"));
}

TEST(VelodyneImport, DataOnAnotherPortNeedsThatPort) {
  TempDir dir;
  CaptureOptions o;
  o.data_port = 2369;
  o.junk = false;
  write_capture(dir / "run.pcap", o);
  const auto r = import_velodyne_pcap(dir / "run.pcap", dir / "out", {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("port 2368"), std::string::npos) << r.status();
  EXPECT_FALSE(fs::exists(dir / "out"));
  VelodyneImportOptions io;
  io.data_port = 2369;
  const auto ok = import_velodyne_pcap(dir / "run.pcap", dir / "out", io);
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->scans, 2u);
}

TEST(VelodyneImport, GarbageNmeaIsCountedAndGivesNoFix) {
  TempDir dir;
  CaptureOptions o;
  o.garbage_nmea = true;
  write_capture(dir / "run.pcap", o);
  const auto r = import_velodyne_pcap(dir / "run.pcap", dir / "out", {});
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->gnss, 0u);
  EXPECT_GT(r->nmea.checksum_errors, 0u);
  EXPECT_GT(r->nmea.garbage_bytes, 0u);
  EXPECT_FALSE(r->warnings.empty());
}

TEST(VelodyneImport, RefusesBadArgumentsAndFiles) {
  TempDir dir;
  write_capture(dir / "run.pcap");
  fs::create_directories(dir / "taken");
  std::ofstream(dir / "taken/keep.txt") << "x";
  const auto taken = import_velodyne_pcap(dir / "run.pcap", dir / "taken", {});
  EXPECT_EQ(taken.status().code(), StatusCode::kAlreadyExists) << taken.status();
  EXPECT_TRUE(fs::exists(dir / "taken/keep.txt"));

  VelodyneImportOptions wrong_model;
  wrong_model.model = VelodyneModel::kHdl32e;
  const auto model = import_velodyne_pcap(dir / "run.pcap", dir / "out", wrong_model);
  EXPECT_EQ(model.status().code(), StatusCode::kInvalidArgument) << model.status();
  EXPECT_NE(model.status().message().find("VLP-16"), std::string::npos) << model.status();
  EXPECT_FALSE(fs::exists(dir / "out"));

  VelodyneImportOptions last;
  last.returns = sensors::VelodyneReturnSelection::kLast;
  EXPECT_EQ(import_velodyne_pcap(dir / "run.pcap", dir / "out", last).status().code(), StatusCode::kFailedPrecondition);
  VelodyneImportOptions cut;
  cut.cut_azimuth_deg = 360.0;
  EXPECT_EQ(import_velodyne_pcap(dir / "run.pcap", dir / "out", cut).status().code(), StatusCode::kInvalidArgument);
  VelodyneImportOptions imu;
  imu.imu_csv = dir / "missing.csv";
  EXPECT_FALSE(import_velodyne_pcap(dir / "run.pcap", dir / "out", imu).ok());
  EXPECT_FALSE(fs::exists(dir / "out"));

  std::ofstream(dir / "not.pcap") << "this is not a capture file at all";
  EXPECT_EQ(import_velodyne_pcap(dir / "not.pcap", dir / "out", {}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(import_velodyne_pcap(dir / "absent.pcap", dir / "out", {}).status().code(), StatusCode::kNotFound);
}

int run_command(const std::string& command) {
  const int rc = std::system(command.c_str());
  return rc == -1 ? -1 : WEXITSTATUS(rc);
}

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The command line end to end: import, export the result again, import that,
// and `dataset info` on it; bad input exits non-zero with its message.
TEST(VelodyneImportCli, ImportsExportsAndReportsErrors) {
  TempDir dir;
  const std::string fm = std::string(FLEETMAP_BINARY_DIR) + "/tools/fleetmap";
  write_capture(dir / "run.pcap");
  ASSERT_EQ(run_command(fm + " dataset import-pcap " + (dir / "run.pcap") + " --out " + (dir / "a") + " --json > " +
                        (dir / "a.json")),
            0);
  EXPECT_NE(read_text(dir / "a.json").find("\"scans\": 2"), std::string::npos) << read_text(dir / "a.json");
  ASSERT_EQ(run_command(fm + " dataset export-pcap " + (dir / "a") + " --out " + (dir / "b.pcap") + " > /dev/null"), 0);
  ASSERT_EQ(run_command(fm + " dataset import-pcap " + (dir / "b.pcap") + " --out " + (dir / "b") + " > /dev/null"), 0);
  ASSERT_EQ(run_command(fm + " dataset info " + (dir / "b") + " > " + (dir / "info.txt")), 0);
  EXPECT_NE(read_text(dir / "info.txt").find("VLP-16"), std::string::npos) << read_text(dir / "info.txt");
  auto a = DatasetReader::open(dir / "a");
  auto b = DatasetReader::open(dir / "b");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(b->gnss().size(), a->gnss().size());
  ASSERT_GE(b->scans().size(), 1u);

  fs::resize_file(dir / "run.pcap", fs::file_size(dir / "run.pcap") - 700);
  EXPECT_EQ(run_command(fm + " dataset import-pcap " + (dir / "run.pcap") + " --out " + (dir / "c") + " 2> " +
                        (dir / "err.txt")),
            1);
  EXPECT_NE(read_text(dir / "err.txt").find("byte"), std::string::npos) << read_text(dir / "err.txt");
  EXPECT_FALSE(fs::exists(dir / "c"));
  EXPECT_EQ(run_command(fm + " dataset import-pcap " + (dir / "run.pcap") + " --out " + (dir / "c") +
                        " --model VLP-64 2> /dev/null"),
            2);
  EXPECT_EQ(run_command(fm + " dataset import-pcap " + (dir / "run.pcap") + " --out " + (dir / "c") +
                        " --return first 2> /dev/null"),
            2);
}

}  // namespace
}  // namespace fleetmap::dataset
