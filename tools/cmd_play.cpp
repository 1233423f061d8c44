// fleetmap play: replays a dataset as a robot's sensors would send it, over
// UDP, paced to the clock: Velodyne data packets (sensors/velodyne_sweep_
// encoder.hpp) to PORT, position packets with $GPRMC to --position-port
// (PORT+1), $GPGGA + $GPHDT per GNSS fix to --nmea-port (PORT+2), and IMU
// and wheel samples as sensors/sensor_datagram.hpp datagrams to
// --sensor-port (PORT+3). --rate 2 plays twice as fast, 0 as fast as the
// socket takes it. A live driver (or a test) can then decode it.
#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "sensors/nmea.hpp"
#include "sensors/sensor_datagram.hpp"
#include "sensors/velodyne_sweep_encoder.hpp"
#include "tools/commands.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/velodyne_export.hpp"

namespace fleetmap::tools {

namespace {

constexpr double kPi = 3.14159265358979323846;

struct PlayOptions {
  std::string dataset;
  std::string udp;
  std::string model = "VLP-16";
  double rate = 1.0;
  double duration_s = 0.0;
  double start_s = 0.0;  // skip the dataset's first seconds
  int position_port = 0, nmea_port = 0, sensor_port = 0;
};

class UdpSender {
 public:
  ~UdpSender() {
    if (fd_ >= 0) ::close(fd_);
  }
  Status open(const std::string& host) {
    addrinfo hints{};
    hints.ai_family = AF_INET;
    hints.ai_socktype = SOCK_DGRAM;
    addrinfo* res = nullptr;
    if (::getaddrinfo(host.c_str(), nullptr, &hints, &res) != 0 || !res)
      return InvalidArgument("play: cannot resolve host '" + host + "'");
    address_ = *reinterpret_cast<sockaddr_in*>(res->ai_addr);
    ::freeaddrinfo(res);
    fd_ = ::socket(AF_INET, SOCK_DGRAM, 0);
    if (fd_ < 0) return Unavailable("play: socket() failed");
    return Status::Ok();
  }
  Status send(int port, const std::uint8_t* bytes, std::size_t size) {
    sockaddr_in to = address_;
    to.sin_port = htons(static_cast<std::uint16_t>(port));
    if (::sendto(fd_, bytes, size, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to) != static_cast<ssize_t>(size))
      return Unavailable("play: sendto port " + std::to_string(port) + " failed");
    ++sent_;
    return Status::Ok();
  }
  std::uint64_t sent() const { return sent_; }

 private:
  int fd_ = -1;
  sockaddr_in address_{};
  std::uint64_t sent_ = 0;
};

// One non-lidar message due at a time (seconds since the dataset's start).
struct Event {
  double stamp_s = 0.0;
  int kind = 0;  // 0 IMU, 1 wheel, 2 GNSS
  std::size_t index = 0;
};

Status run_play(const PlayOptions& o) {
  const auto colon = o.udp.rfind(':');
  if (colon == std::string::npos) return InvalidArgument("--udp must be HOST:PORT");
  const std::string host = o.udp.substr(0, colon);
  int port = 0;
  try {
    port = std::stoi(o.udp.substr(colon + 1));
  } catch (const std::exception&) {
    return InvalidArgument("--udp must be HOST:PORT");
  }
  const int position_port = o.position_port ? o.position_port : port + 1;
  const int nmea_port = o.nmea_port ? o.nmea_port : port + 2;
  const int sensor_port = o.sensor_port ? o.sensor_port : port + 3;
  for (int p : {port, position_port, nmea_port, sensor_port})
    if (p < 1 || p > 65535) return InvalidArgument("play: ports must be in [1, 65535]");
  if (!(o.rate >= 0.0) || !std::isfinite(o.rate)) return InvalidArgument("--rate must be >= 0");
  const auto model = sensors::velodyne_model_from_name(o.model);
  if (!model) return InvalidArgument("--model must be VLP-16, VLP-32C or HDL-32E");

  FLEETMAP_ASSIGN_OR_RETURN(const dataset::DatasetReader reader, dataset::DatasetReader::open(o.dataset));
  const dataset::DatasetMetadata& md = reader.metadata();
  FLEETMAP_RETURN_IF_ERROR(dataset::check_velodyne_rings(md.lidar.elevations_deg, *model).with_context("play"));
  UdpSender udp;
  FLEETMAP_RETURN_IF_ERROR(udp.open(host));

  std::vector<Event> events;
  if (!(o.start_s >= 0.0) || !std::isfinite(o.start_s)) return InvalidArgument("--start must be >= 0");
  const double begin_s = reader.start_s() + o.start_s;
  for (std::size_t i = 0; i < reader.imu().size(); ++i) events.push_back({reader.imu()[i].stamp_s, 0, i});
  for (std::size_t i = 0; i < reader.wheel().size(); ++i) events.push_back({reader.wheel()[i].stamp_s, 1, i});
  for (std::size_t i = 0; i < reader.gnss().size(); ++i) events.push_back({reader.gnss()[i].stamp_s, 2, i});
  events.erase(std::remove_if(events.begin(), events.end(), [&](const Event& e) { return e.stamp_s < begin_s; }),
               events.end());
  std::stable_sort(events.begin(), events.end(), [](const Event& a, const Event& b) { return a.stamp_s < b.stamp_s; });
  const double end_s = o.duration_s > 0.0 ? begin_s + o.duration_s : 1e300;

  const double t_first = begin_s;
  const auto wall0 = std::chrono::steady_clock::now();
  auto wait_until = [&](double stamp_s) {
    if (o.rate <= 0.0) return;
    const auto due = wall0 + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                 std::chrono::duration<double>((stamp_s - t_first) / o.rate));
    std::this_thread::sleep_until(due);
  };
  std::size_t next_event = 0;
  std::uint8_t buffer[sensors::kVelodynePositionPacketBytes];
  auto send_events_until = [&](double stamp_s) -> Status {
    for (; next_event < events.size() && events[next_event].stamp_s <= stamp_s; ++next_event) {
      const Event& e = events[next_event];
      if (e.stamp_s > end_s) continue;
      wait_until(e.stamp_s);
      if (e.kind == 0) {
        sensors::encode_imu_datagram(reader.imu()[e.index], buffer);
        FLEETMAP_RETURN_IF_ERROR(udp.send(sensor_port, buffer, sensors::kImuDatagramBytes));
      } else if (e.kind == 1) {
        sensors::encode_wheel_datagram(reader.wheel()[e.index], buffer);
        FLEETMAP_RETURN_IF_ERROR(udp.send(sensor_port, buffer, sensors::kWheelDatagramBytes));
      } else {
        const GnssFix& f = reader.gnss()[e.index];
        dataset::make_velodyne_position_packet(f, md.start_unix_s, buffer);
        FLEETMAP_RETURN_IF_ERROR(udp.send(position_port, buffer, sensors::kVelodynePositionPacketBytes));
        const double t = md.start_unix_s + f.stamp_s;
        sensors::NmeaGga gga;
        gga.time.second = std::fmod(t, 86400.0);  // seconds of the day; the formatter carries them
        gga.quality = 1;
        gga.satellites = 12;
        gga.has_position = true;
        gga.lat_deg = f.lat_deg;
        gga.lon_deg = f.lon_deg;
        gga.hdop = std::clamp(f.position_std_m / 2.5, 0.5, 99.0);
        gga.altitude_msl_m = f.alt_m;  // the dataset's height, geoid separation 0
        gga.geoid_separation_m = 0.0;
        std::string text = sensors::format_nmea_gga(gga);
        // ENU yaw (from east, counter-clockwise) -> true heading (from north, clockwise).
        if (f.heading_valid) text += sensors::format_nmea_hdt(90.0 - f.heading_rad * 180.0 / kPi);
        FLEETMAP_RETURN_IF_ERROR(udp.send(nmea_port, reinterpret_cast<const std::uint8_t*>(text.data()), text.size()));
      }
    }
    return Status::Ok();
  };

  std::size_t scans = 0;
  std::size_t first_scan = reader.scans().lower_bound(begin_s);
  if (first_scan < reader.scans().size()) {
    FLEETMAP_ASSIGN_OR_RETURN(const LidarScan first, reader.scans().read(first_scan));
    const double first_firing = md.start_unix_s + first.stamp_s +
                                (first.points.empty() ? 0.0 : static_cast<double>(first.points[0].time_offset_s));
    sensors::VelodyneSweepEncoderOptions eo;
    eo.model = *model;
    eo.rotation_rate_hz = 1.0 / md.lidar.sweep_period_s;
    sensors::VelodyneSweepEncoder encoder(eo, first_firing,
                                          first.points.empty() ? 0.0 : sensors::velodyne_azimuth_deg(first.points[0]));
    std::vector<sensors::VelodyneEncodedPacket> packets;
    auto send_packets = [&]() -> Status {
      for (const auto& p : packets) {
        const double stamp = p.timestamp_s - md.start_unix_s;
        FLEETMAP_RETURN_IF_ERROR(send_events_until(stamp));
        wait_until(stamp);
        FLEETMAP_RETURN_IF_ERROR(udp.send(port, p.bytes.data(), p.bytes.size()));
      }
      packets.clear();
      return Status::Ok();
    };
    for (std::size_t i = first_scan; i < reader.scans().size(); ++i) {
      FLEETMAP_ASSIGN_OR_RETURN(const LidarScan scan, reader.scans().read(i));
      if (scan.stamp_s > end_s) break;
      encoder.add(scan, md.start_unix_s + scan.stamp_s, packets);
      FLEETMAP_RETURN_IF_ERROR(send_packets());
      ++scans;
    }
    encoder.flush(packets);
    FLEETMAP_RETURN_IF_ERROR(send_packets());
  }
  FLEETMAP_RETURN_IF_ERROR(send_events_until(1e300));
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  std::printf("%s -> %s: %zu scans, %llu datagrams in %.2f s (data %d, position %d, nmea %d, imu/wheel %d)\n",
              o.dataset.c_str(), host.c_str(), scans, static_cast<unsigned long long>(udp.sent()), wall_s, port,
              position_port, nmea_port, sensor_port);
  return Status::Ok();
}

}  // namespace

void add_play_command(CLI::App& app, CommandContext& ctx) {
  auto opts = std::make_shared<PlayOptions>();
  CLI::App* cmd = app.add_subcommand("play", "Replay a dataset as UDP sensor traffic (Velodyne, NMEA, IMU/wheel)");
  cmd->add_option("dataset", opts->dataset, "Dataset directory")->required();
  cmd->add_option("--udp", opts->udp, "HOST:PORT of the Velodyne data packets")->required();
  cmd->add_option("--rate", opts->rate, "Playback speed (1 = real time, 0 = as fast as possible)");
  cmd->add_option("--model", opts->model, "Velodyne model whose packets to send (its rings must be the dataset's)");
  cmd->add_option("--duration", opts->duration_s, "Play only this many seconds (0: all)");
  cmd->add_option("--start", opts->start_s, "Skip the dataset's first seconds (sensor stamps unchanged)");
  cmd->add_option("--position-port", opts->position_port, "Position packets ($GPRMC) (default PORT+1)");
  cmd->add_option("--nmea-port", opts->nmea_port, "$GPGGA/$GPHDT datagrams (default PORT+2)");
  cmd->add_option("--sensor-port", opts->sensor_port, "IMU and wheel datagrams (default PORT+3)");
  cmd->callback([opts, &ctx] {
    const Status s = run_play(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("play", s);
  });
}

}  // namespace fleetmap::tools
