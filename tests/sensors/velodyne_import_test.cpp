// dataset import-pcap on synthesised captures: a simulated VLP-16 with
// position packets and junk frames becomes a dataset that reads back; bad
// captures give clear errors and leave nothing at OUT.
#include "tools/dataset/velodyne_import.hpp"

#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "sensors/nmea.hpp"
#include "sensors/sensor_datagram.hpp"
#include "sensors/velodyne_sweep_decoder.hpp"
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

// Four UDP sockets on consecutive loopback ports, as `play` addresses them.
class LoopbackPorts {
 public:
  LoopbackPorts() {
    for (int attempt = 0; attempt < 50 && fds_.empty(); ++attempt) {
      std::vector<int> fds;
      int base = 0;
      for (int k = 0; k < 4; ++k) {
        const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
        const int big = 4 << 20;
        ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
        sockaddr_in a{};
        a.sin_family = AF_INET;
        a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        a.sin_port = htons(static_cast<std::uint16_t>(k == 0 ? 0 : base + k));
        if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || (k == 0 && base + 3 > 65535)) {
          ::close(fd);
          break;
        }
        if (k == 0) {
          socklen_t len = sizeof a;
          ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
          base = ntohs(a.sin_port);
        }
        fds.push_back(fd);
      }
      if (fds.size() == 4) {
        fds_ = fds;
        base_ = base;
      } else {
        for (int fd : fds) ::close(fd);
      }
    }
  }
  ~LoopbackPorts() {
    for (int fd : fds_) ::close(fd);
  }
  int base() const { return base_; }
  bool ok() const { return fds_.size() == 4; }
  // Every datagram waiting on socket k.
  std::vector<std::vector<std::uint8_t>> drain(int k) const {
    std::vector<std::vector<std::uint8_t>> out;
    std::uint8_t buf[2048];
    while (true) {
      const ssize_t n = ::recv(fds_[static_cast<std::size_t>(k)], buf, sizeof buf, MSG_DONTWAIT);
      if (n < 0) break;
      out.emplace_back(buf, buf + n);
    }
    return out;
  }

 private:
  std::vector<int> fds_;
  int base_ = 0;
};

// `fleetmap play` on loopback: what arrives decodes back to the dataset.
TEST(FleetmapPlay, LoopbackDatagramsDecodeBackToTheDataset) {
  TempDir dir;
  const std::string fm = std::string(FLEETMAP_BINARY_DIR) + "/tools/fleetmap";
  write_capture(dir / "run.pcap");
  {
    std::ofstream imu(dir / "imu.csv");
    imu << "stamp_s,gyro_x_radps,gyro_y_radps,gyro_z_radps,acc_x_mps2,acc_y_mps2,acc_z_mps2\n";
    for (int i = 0; i < 25; ++i) imu << 0.26 + 0.01 * i << ",0.001," << -0.002 * i << ",0.3,0.1,-0.2,9.81\n";
    std::ofstream wheel(dir / "wheel.csv");
    wheel << "stamp_s,speed_mps\n";
    for (int i = 0; i < 12; ++i) wheel << 0.26 + 0.02 * i << "," << 1.0 + 0.125 * i << "\n";
  }
  VelodyneImportOptions io;
  io.imu_csv = dir / "imu.csv";
  io.wheel_csv = dir / "wheel.csv";
  ASSERT_TRUE(import_velodyne_pcap(dir / "run.pcap", dir / "a", io).ok());
  auto reader = DatasetReader::open(dir / "a");
  ASSERT_TRUE(reader.ok()) << reader.status();

  LoopbackPorts ports;
  ASSERT_TRUE(ports.ok());
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(run_command(fm + " play " + (dir / "a") + " --udp 127.0.0.1:" + std::to_string(ports.base()) +
                        " --rate 1 > /dev/null"),
            0);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // Paced: the recording spans 0.25 .. 0.49 s.
  EXPECT_GE(wall_s, 0.2);

  // Lidar: the packets decode to the dataset's sweeps.
  sensors::VelodyneSweepDecoder decoder({});
  std::vector<LidarScan> sweeps;
  const auto data = ports.drain(0);
  ASSERT_GT(data.size(), 100u);
  for (const auto& d : data) {
    sensors::VelodyneDataPacket p;
    ASSERT_TRUE(sensors::decode_velodyne_data_packet(d.data(), d.size(), p).ok());
    const double hour = std::floor(kStartUnix / 3600) * 3600 - reader->metadata().start_unix_s;
    ASSERT_TRUE(decoder.add(p, hour, sweeps).ok());
  }
  LidarScan last;
  if (decoder.flush(last)) sweeps.push_back(last);
  // Sweep boundaries are the receiver's (its cut azimuth); the points, ring
  // by ring in time order, must be the dataset's.
  using Timed = std::pair<double, LidarPoint>;
  std::vector<std::vector<Timed>> sent(16), received(16);
  for (std::size_t i = 0; i < reader->scans().size(); ++i) {
    auto scan = reader->scans().read(i);
    ASSERT_TRUE(scan.ok());
    for (const LidarPoint& p : scan->points)
      sent[p.ring].emplace_back(scan->stamp_s + static_cast<double>(p.time_offset_s), p);
  }
  for (const LidarScan& sweep : sweeps)
    for (const LidarPoint& p : sweep.points)
      received[p.ring].emplace_back(sweep.stamp_s + static_cast<double>(p.time_offset_s), p);
  const auto range = [](const LidarPoint& x) { return std::hypot(double{x.x_m}, double{x.y_m}, double{x.z_m}); };
  for (int ring = 0; ring < 16; ++ring) {
    ASSERT_EQ(received[ring].size(), sent[ring].size()) << ring;
    for (std::size_t k = 0; k < sent[ring].size(); ++k) {
      const auto& [t_sent, q] = sent[ring][k];
      const auto& [t_received, p] = received[ring][k];
      // The dataset's quantization, then the packets' again; in azimuth also
      // the replay's rotation phase, taken from the first point (its own
      // 0.0056 deg decoding and 0.003 deg dataset rounding).
      EXPECT_NEAR(range(p), range(q), 0.0025);
      double az = sensors::velodyne_azimuth_deg(p) - sensors::velodyne_azimuth_deg(q);
      if (az > 180) az -= 360;
      if (az < -180) az += 360;
      EXPECT_LE(std::abs(az), 0.03);
      EXPECT_NEAR(t_received, t_sent, 2e-6);
    }
  }
  // GNSS: one position packet and one GGA per fix.
  const auto position = ports.drain(1);
  const auto nmea = ports.drain(2);
  ASSERT_EQ(position.size(), reader->gnss().size());
  ASSERT_EQ(nmea.size(), reader->gnss().size());
  for (std::size_t i = 0; i < nmea.size(); ++i) {
    const auto m = sensors::parse_nmea_sentence(std::string(nmea[i].begin(), nmea[i].end()));
    ASSERT_TRUE(m.ok()) << m.status();
    const auto& gga = std::get<sensors::NmeaGga>(*m);
    EXPECT_NEAR(gga.lat_deg, reader->gnss()[i].lat_deg, 1e-8);
    EXPECT_NEAR(gga.lon_deg, reader->gnss()[i].lon_deg, 1e-8);
    sensors::VelodynePositionPacket pp;
    ASSERT_TRUE(sensors::decode_velodyne_position_packet(position[i].data(), position[i].size(), pp).ok());
    EXPECT_TRUE(sensors::parse_nmea_sentence(pp.nmea).ok());
  }
  // IMU and wheel: exact.
  std::size_t imu = 0, wheel = 0;
  for (const auto& d : ports.drain(3)) {
    const auto m = sensors::decode_sensor_datagram(d.data(), d.size());
    ASSERT_TRUE(m.ok()) << m.status();
    if (const auto* s = std::get_if<ImuSample>(&*m)) {
      const ImuSample& r = reader->imu()[imu++];
      EXPECT_EQ(s->stamp_s, r.stamp_s);
      EXPECT_EQ(s->angular_velocity_radps, r.angular_velocity_radps);
      EXPECT_EQ(s->linear_acceleration_mps2, r.linear_acceleration_mps2);
    } else {
      const WheelSpeed& w = std::get<WheelSpeed>(*m);
      EXPECT_EQ(w.stamp_s, reader->wheel()[wheel].stamp_s);
      EXPECT_EQ(w.speed_mps, reader->wheel()[wheel++].speed_mps);
    }
  }
  EXPECT_EQ(imu, reader->imu().size());
  EXPECT_EQ(wheel, reader->wheel().size());
  std::uint8_t bad[24] = {'F', 'M', 'S', 'D', 1, 7};
  EXPECT_EQ(sensors::decode_sensor_datagram(bad, sizeof bad).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(sensors::decode_sensor_datagram(bad, 10).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap::dataset
