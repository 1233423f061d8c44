// `fleetmap robot` end to end on loopback (docs/robot.md): a short simulated
// run is imported into a map store and served by a real `fleetmap serve`
// (token required); `fleetmap play` streams it as Velodyne packets, NMEA and
// IMU/wheel datagrams into a running `fleetmap robot`.
//   - At 1x, with bad datagrams of every kind mixed in and the map server
//     killed half way, the robot's trajectory is within 1 cm of the offline
//     `fleetmap localize` replay of the same data (the capture the packets
//     make, decoded by `dataset import-pcap`, with the GNSS fixes the robot
//     heard), the bad datagrams are counted by kind, the tile client is
//     offline at the end and poses kept coming; the latency p99 is read
//     from /metrics and reported.
//   - At 4x (faster on a machine quick enough to keep up at 4x) the matcher
//     falls behind: sweeps are skipped (counted) and the
//     robot keeps tracking the ground truth.
// clang-format off
#include <Eigen/Core>  // before httplib.h (its <resolv.h> defines _res, which breaks Eigen)
#include <gtest/gtest.h>
#include <httplib.h>
// clang-format on
#include <arpa/inet.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "localizer/trajectory_io.hpp"
#include "sensors/nmea.hpp"
#include "tests/sim/cli_test_run.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/sensor_csv.hpp"
#include "tools/sim/dataset_simulation.hpp"

namespace fleetmap {
namespace {

namespace fs = std::filesystem;
using sim::testing::read_text;
using sim::testing::run_command;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";
// Long enough that the localizer's first search (a few seconds, sweeps
// skipped meanwhile) leaves most of the 4x run to track.
constexpr double kRunSeconds = 30.0;

pid_t spawn(const std::vector<std::string>& args, const std::string& log) {
  const pid_t child = ::fork();
  if (child == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    std::vector<std::string> argv = args;
    std::vector<char*> raw;
    for (auto& a : argv) raw.push_back(a.data());
    raw.push_back(nullptr);
    ::execv(kFleetmap.c_str(), raw.data());
    ::_exit(127);
  }
  return child;
}

int wait_exit(pid_t child) {
  int status = 0;
  if (::waitpid(child, &status, 0) != child) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

// Waits for `pattern` in the log; its first group, or empty after 10 s.
std::smatch wait_for_log(const std::string& log, const std::regex& pattern) {
  std::smatch m;
  for (int i = 0; i < 500; ++i) {
    static std::string text;
    text = read_text(log);
    if (std::regex_search(text, m, pattern)) return m;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return m;
}

// A `fleetmap serve` on a free port, killed with the guard.
struct Server {
  pid_t pid = -1;
  int port = 0;
  ~Server() { kill(); }
  void kill() {
    if (pid > 0) {
      ::kill(pid, SIGKILL);
      wait_exit(pid);
      pid = -1;
    }
  }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(port); }
};

// A UDP socket nobody reads: where play's position packets go.
struct UdpSink {
  int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  int port = 0;
  UdpSink() {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
    socklen_t n = sizeof a;
    ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n);
    port = ntohs(a.sin_port);
  }
  ~UdpSink() { ::close(fd); }
};

void send_udp(int port, const std::string& bytes) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::sendto(fd, bytes.data(), bytes.size(), 0, reinterpret_cast<sockaddr*>(&a), sizeof a);
  ::close(fd);
}

// Prometheus samples by their full name with labels.
std::map<std::string, double> parse_metrics(const std::string& text) {
  std::map<std::string, double> out;
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t end = std::min(text.find('\n', start), text.size());
    const std::string line = text.substr(start, end - start);
    start = end + 1;
    if (line.empty() || line[0] == '#') continue;
    const std::size_t space = line.rfind(' ');
    out[line.substr(0, space)] = std::stod(line.substr(space + 1));
  }
  return out;
}

class RobotCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!fs::exists(kFleetmap)) return;
    dir_ = new std::string(fs::temp_directory_path() / ("fleetmap_robot_" + std::to_string(::getpid())));
    fs::create_directories(*dir_);
    sim::SimulationSettings s = sim::testing::short_cli_run(dataset());
    s.trajectory.duration_s = kRunSeconds;
    auto simulated = sim::run_simulation(s);
    ASSERT_TRUE(simulated.ok()) << simulated.status();
    ASSERT_EQ(run_command(kFleetmap.string() + " import --dataset " + dataset() + " --db " + db() + " --map sim > " +
                          file("import.txt") + " 2>&1"),
              0)
        << read_text(file("import.txt"));
    ASSERT_EQ(run_command(kFleetmap.string() + " token add robot1 --role robot --db " + db() + " --json > " +
                          file("token.json") + " 2>&1"),
              0)
        << read_text(file("token.json"));
    token_ = new std::string(nlohmann::json::parse(read_text(file("token.json")))["secret"].get<std::string>());
  }
  static void TearDownTestSuite() {
    if (dir_ == nullptr) return;
    std::error_code ec;
    if (std::getenv("FLEETMAP_KEEP_TEST_DIR") == nullptr) fs::remove_all(*dir_, ec);
    delete dir_;
    delete token_;
    dir_ = token_ = nullptr;
  }
  void SetUp() override {
    if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
    ASSERT_NE(token_, nullptr);
  }

  static std::string file(const std::string& name) { return *dir_ + "/" + name; }
  static std::string dataset() { return file("dataset"); }
  static std::string db() { return file("map.db"); }

  static void start_server(Server& server, const std::string& name) {
    const std::string log = file(name + "_serve.log");
    server.pid = spawn({"fleetmap", "serve", "--db", db(), "--listen", "127.0.0.1:0", "--access-log", "off"}, log);
    const std::smatch m = wait_for_log(log, std::regex("listening on http://127\\.0\\.0\\.1:([0-9]+)"));
    ASSERT_FALSE(m.empty()) << read_text(log);
    server.port = std::stoi(m[1]);
  }

  struct Robot {
    pid_t pid = -1;
    int lidar = 0, nmea = 0, sensor = 0, http = 0;
    std::string log;
  };
  static void start_robot(Robot& r, const Server& server, const std::string& name, double start_unix_s,
                          const std::vector<std::string>& options = {}) {
    r.log = file(name + "_robot.log");
    char epoch[64];
    std::snprintf(epoch, sizeof epoch, "%.6f", start_unix_s);
    std::vector<std::string> args = {"fleetmap",      "robot",
                                     "--server",      server.url(),
                                     "--map",         "sim",
                                     "--token",       *token_,
                                     "--rig",         dataset(),
                                     "--epoch-unix",  epoch,
                                     "--cut-azimuth", "180",
                                     "--listen",      "127.0.0.1",
                                     "--lidar-port",  "0",
                                     "--nmea-port",   "0",
                                     "--sensor-port", "0",
                                     "--http",        "127.0.0.1:0",
                                     "--threads",     "1",
                                     "--trajectory",  file(name + ".csv"),
                                     "--gnss-log",    file(name + "_gnss.csv")};
    args.insert(args.end(), options.begin(), options.end());
    r.pid = spawn(args, r.log);
    const std::smatch m =
        wait_for_log(r.log, std::regex("lidar udp ([0-9]+), nmea udp ([0-9]+), sensor udp ([0-9]+), http ([0-9]+)"));
    ASSERT_FALSE(m.empty()) << read_text(r.log);
    r.lidar = std::stoi(m[1]);
    r.nmea = std::stoi(m[2]);
    r.sensor = std::stoi(m[3]);
    r.http = std::stoi(m[4]);
  }
  static pid_t start_play(const Robot& r, const UdpSink& sink, const std::vector<std::string>& options,
                          const std::string& name) {
    std::vector<std::string> args = {"fleetmap",
                                     "play",
                                     dataset(),
                                     "--udp",
                                     "127.0.0.1:" + std::to_string(r.lidar),
                                     "--position-port",
                                     std::to_string(sink.port),
                                     "--nmea-port",
                                     std::to_string(r.nmea),
                                     "--sensor-port",
                                     std::to_string(r.sensor)};
    args.insert(args.end(), options.begin(), options.end());
    return spawn(args, file(name + "_play.log"));
  }
  // stamp_s of GET /pose (-1 without a pose).
  static double latest_pose_stamp_s(const Robot& r) {
    httplib::Client client("127.0.0.1", r.http);
    client.set_read_timeout(5, 0);
    auto res = client.Get("/pose");
    if (!res || res->status != 200) return -1.0;
    return nlohmann::json::parse(res->body)["stamp_s"].get<double>();
  }
  static std::map<std::string, double> metrics(const Robot& r) {
    httplib::Client client("127.0.0.1", r.http);
    client.set_read_timeout(5, 0);
    auto res = client.Get("/metrics");
    EXPECT_TRUE(res && res->status == 200);
    return res ? parse_metrics(res->body) : std::map<std::string, double>{};
  }

  static std::string* dir_;
  static std::string* token_;
};

std::string* RobotCli::dir_ = nullptr;
std::string* RobotCli::token_ = nullptr;

std::string extrinsic_arg(const dataset::Extrinsic& e) {
  char text[256];
  std::snprintf(text, sizeof text, "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", e.translation_m.x(),
                e.translation_m.y(), e.translation_m.z(), e.rotation.x(), e.rotation.y(), e.rotation.z(),
                e.rotation.w());
  return text;
}

TEST_F(RobotCli, RealTimeMatchesTheOfflineReplayThroughBadPacketsAndAServerOutage) {
  auto meta = dataset::read_dataset_metadata(dataset());
  ASSERT_TRUE(meta.ok()) << meta.status();
  Server server;
  start_server(server, "rt");
  Robot robot;
  // As a replay does, each sweep waits for its map window: the same targets
  // as offline, sweep for sweep.
  start_robot(robot, server, "rt", meta->start_unix_s, {"--wait-for-tiles"});
  UdpSink sink;
  const pid_t play = start_play(robot, sink, {"--rate", "1"}, "rt");

  // Bad datagrams of every kind while the run goes on.
  std::this_thread::sleep_for(std::chrono::seconds(3));
  send_udp(robot.lidar, std::string(100, '\xff'));  // truncated
  send_udp(robot.lidar, std::string(1206, '\0'));   // bad block flags
  send_udp(robot.nmea, "not nmea at all\r\n");      // garbage
  send_udp(robot.nmea, "$GPGGA,000000.00,0000.0000000,N,00000.0000000,E,1,12,0.50,0.000,M,0.000,M,,*00\r\n");
  send_udp(robot.nmea, "$GPGGA,99,bad*7A\r\n");   // checksum error or malformed
  send_udp(robot.sensor, std::string(10, '\0'));  // wrong size
  send_udp(robot.sensor, std::string(64, 'x'));   // bad magic
  // The map server goes away half way: the robot goes on with its cached tiles.
  std::this_thread::sleep_for(std::chrono::duration<double>(kRunSeconds / 2 - 3));
  server.kill();
  ASSERT_EQ(wait_exit(play), 0) << read_text(file("rt_play.log"));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto m = metrics(robot);
  ::kill(robot.pid, SIGTERM);
  ASSERT_EQ(wait_exit(robot.pid), 0) << read_text(robot.log);

  const double p99_ms = 1e3 * m.at("fleetmap_robot_latency_seconds{quantile=\"0.99\"}");
  RecordProperty("latency_p99_ms", std::to_string(p99_ms));
  std::printf("robot 1x: latency p50 %.1f ms, p99 %.1f ms, max %.1f ms; %g sweeps, %g skipped\n",
              1e3 * m.at("fleetmap_robot_latency_seconds{quantile=\"0.5\"}"), p99_ms,
              1e3 * m.at("fleetmap_robot_latency_max_seconds"), m.at("fleetmap_robot_sweeps_total"),
              m.at("fleetmap_robot_sweeps_skipped_total"));
  EXPECT_GT(m.at("fleetmap_robot_latency_seconds_count"), 0.0);
  EXPECT_EQ(m.at("fleetmap_robot_bad_packets_total{kind=\"lidar_wrong_size\"}"), 1.0);
  EXPECT_EQ(m.at("fleetmap_robot_bad_packets_total{kind=\"lidar_corrupt\"}"), 1.0);
  EXPECT_GE(m.at("fleetmap_robot_bad_packets_total{kind=\"nmea_checksum\"}") +
                m.at("fleetmap_robot_bad_packets_total{kind=\"nmea_malformed\"}"),
            2.0);
  EXPECT_GT(m.at("fleetmap_robot_bad_packets_total{kind=\"nmea_garbage_bytes\"}"), 0.0);
  EXPECT_EQ(m.at("fleetmap_robot_bad_packets_total{kind=\"sensor_malformed\"}"), 2.0);
  EXPECT_EQ(m.at("fleetmap_robot_map_server_online"), 0.0) << "the server was killed";
  EXPECT_GT(m.at("fleetmap_robot_map_window_tiles{state=\"resident\"}"), 0.0);

  // The offline replay of the same data: the capture play's packets make,
  // decoded by import-pcap, with the IMU, wheel and the GNSS the robot heard.
  const std::string fm = kFleetmap.string();
  ASSERT_EQ(run_command(fm + " dataset export-pcap " + dataset() + " --out " + file("run.pcap") + " > " +
                        file("export.txt") + " 2>&1"),
            0)
      << read_text(file("export.txt"));
  char origin[128], start[64];
  std::snprintf(origin, sizeof origin, "%.17g,%.17g,%.17g", meta->origin.lat_deg, meta->origin.lon_deg,
                meta->origin.alt_m);
  std::snprintf(start, sizeof start, "%.6f", meta->start_unix_s);
  ASSERT_EQ(run_command(fm + " dataset import-pcap " + file("run.pcap") + " --out " + file("ref") +
                        " --cut-azimuth 180 --start-unix " + start + " --origin " + origin + " --imu " + dataset() +
                        "/imu.csv --wheel " + dataset() + "/wheel.csv --gnss " + file("rt_gnss.csv") +
                        " --lidar-to-base " + extrinsic_arg(meta->lidar_to_base) + " --imu-to-base " +
                        extrinsic_arg(meta->imu_to_base) + " > " + file("import_pcap.txt") + " 2>&1"),
            0)
      << read_text(file("import_pcap.txt"));
  // The first match (a search around the first fix) takes seconds; live,
  // the sweeps meanwhile are skipped, as they must be. The replay hides
  // them too, so that both filters see the same sweeps.
  auto live = read_trajectory(file("rt.csv"));
  ASSERT_TRUE(live.ok()) << live.status();
  ASSERT_GE(live->poses.size(), 2u);
  // A pose is stamped at its sweep's end; --drop-scans takes sweep stamps.
  const double period_s = meta->lidar.sweep_period_s;
  const double first_s = live->poses[0].stamp_s - period_s, running_from_s = live->poses[1].stamp_s;
  char skipped[64];
  std::snprintf(skipped, sizeof skipped, "%.6f,%.6f", first_s + 0.01, running_from_s - period_s - first_s - 0.02);
  ASSERT_EQ(run_command(fm + " localize --dataset " + file("ref") + " --db " + db() +
                        " --map sim --method ndt++ --threads 1 --drop-scans " + skipped + " --out " + file("ref.csv") +
                        " > " + file("localize.txt") + " 2>&1"),
            0)
      << read_text(file("localize.txt"));

  auto gnss_heard = dataset::read_gnss_csv(file("rt_gnss.csv"));
  auto gnss_sent = dataset::read_gnss_csv(dataset() + "/gnss.csv");
  ASSERT_TRUE(gnss_heard.ok() && gnss_sent.ok());
  EXPECT_EQ(gnss_heard->size(), gnss_sent->size()) << "every fix reached the localizer";
  std::printf("robot 1x: %g GNSS fixes came after their sweep\n", m.at("fleetmap_robot_gnss_late_total"));

  auto offline = read_trajectory(file("ref.csv"));
  ASSERT_TRUE(offline.ok()) << offline.status();
  std::map<long long, const PoseEstimate*> by_stamp;
  for (const PoseEstimate& e : offline->poses) by_stamp[std::llround(e.stamp_s * 1e5)] = &e;
  std::size_t matched = 0, tracking = 0;
  double worst_m = 0.0;
  for (const PoseEstimate& e : live->poses) {
    auto it = by_stamp.find(std::llround(e.stamp_s * 1e5));
    if (it == by_stamp.end()) continue;
    ++matched;
    tracking += e.status == LocalizerStatus::kTracking ? 1 : 0;
    worst_m = std::max(worst_m, (e.position_m - it->second->position_m).norm());
  }
  // From the second pose on, 1x leaves time for every sweep.
  std::size_t offline_running = 0;
  for (const PoseEstimate& e : offline->poses) offline_running += e.stamp_s >= running_from_s ? 1 : 0;
  std::printf(
      "robot 1x: %zu live poses, %zu offline (%zu from %.1f s on), %zu on the same sweeps, worst difference %.4f m\n",
      live->poses.size(), offline->poses.size(), offline_running, running_from_s, matched, worst_m);
  EXPECT_GE(matched + 1, live->poses.size()) << "every live pose is one of the offline replay's sweeps";
  EXPECT_GE(matched, offline_running * 95 / 100) << "the robot skipped or lost sweeps at 1x";
  EXPECT_GT(tracking, matched * 9 / 10);
  EXPECT_LE(worst_m, 0.01);
}

TEST_F(RobotCli, AtFourTimesRealTimeSkipsSweepsAndKeepsTracking) {
  auto meta = dataset::read_dataset_metadata(dataset());
  ASSERT_TRUE(meta.ok()) << meta.status();
  Server server;
  start_server(server, "fast");
  Robot robot;
  UdpSink poses_out;  // the robot's --pose-udp
  start_robot(robot, server, "fast", meta->start_unix_s, {"--pose-udp", "127.0.0.1:" + std::to_string(poses_out.port)});
  UdpSink sink;
  // The first seconds at 1x, so that the first search is over; then the
  // rest of the run at 4x, its stamps carrying on where 1x stopped.
  const std::string warm_up_s = "12";
  const pid_t warm_up = start_play(robot, sink, {"--rate", "1", "--duration", warm_up_s}, "warm");
  ASSERT_EQ(wait_exit(warm_up), 0) << read_text(file("warm_play.log"));
  const auto before = metrics(robot);
  // The outputs while it tracks: /pose, two events of /pose/stream, the UDP lines.
  {
    httplib::Client client("127.0.0.1", robot.http);
    client.set_read_timeout(5, 0);
    auto pose = client.Get("/pose");
    ASSERT_TRUE(pose && pose->status == 200);
    const auto j = nlohmann::json::parse(pose->body);
    EXPECT_EQ(j["status"], "tracking");
    EXPECT_EQ(j["position_m"].size(), 3u);
  }
  // 4x, or faster when this machine matches a sweep in under a quarter of
  // its period: fast enough that the matcher cannot take every sweep.
  const double period_s = meta->lidar.sweep_period_s;
  const double rate = std::max(4.0, 3.0 * period_s / before.at("fleetmap_robot_latency_seconds{quantile=\"0.5\"}"));
  const pid_t play = start_play(robot, sink, {"--rate", std::to_string(rate), "--start", warm_up_s}, "fast");
  {
    httplib::Client client("127.0.0.1", robot.http);
    client.set_read_timeout(5, 0);
    std::string events;
    auto streamed = client.Get("/pose/stream", [&](const char* data, std::size_t n) {
      events.append(data, n);
      return events.find("data: ", events.find("data: ") + 1) == std::string::npos;  // stop after two
    });
    std::size_t count = 0;
    for (std::size_t at = events.find("data: {"); at != std::string::npos; at = events.find("data: {", at + 1)) ++count;
    EXPECT_GE(count, 1u) << events;
  }
  double max_depth = 0.0;
  int status = 0;
  while (::waitpid(play, &status, WNOHANG) == 0) {
    max_depth = std::max(max_depth, metrics(robot).at("fleetmap_robot_queue_depth{queue=\"sweeps\"}"));
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << read_text(file("fast_play.log"));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto m = metrics(robot);
  ::kill(robot.pid, SIGTERM);
  ASSERT_EQ(wait_exit(robot.pid), 0) << read_text(robot.log);
  std::size_t udp_lines = 0;
  char datagram[4096];
  for (ssize_t n; (n = ::recv(poses_out.fd, datagram, sizeof datagram, MSG_DONTWAIT)) > 0;) {
    const auto j = nlohmann::json::parse(std::string(datagram, static_cast<std::size_t>(n)));
    udp_lines += j.contains("seq") && j.contains("covariance_xy_yaw") ? 1 : 0;
  }
  EXPECT_GT(udp_lines, 10u) << "a JSON line per pose on --pose-udp";
  auto delta = [&](const char* name) { return m.at(name) - before.at(name); };
  const double sweeps = delta("fleetmap_robot_sweeps_total");
  const double skipped = delta("fleetmap_robot_sweeps_skipped_total");
  const double poses = delta("fleetmap_robot_poses_total");
  std::printf("robot %.1fx: %g sweeps, %g skipped, %g poses; latency p99 %.1f ms\n", rate, sweeps, skipped, poses,
              1e3 * m.at("fleetmap_robot_latency_seconds{quantile=\"0.99\"}"));
  EXPECT_GT(skipped, 0.0) << "at " << rate << "x the matcher cannot take every sweep";
  EXPECT_GT(poses, 0.0);
  EXPECT_NEAR(sweeps, skipped + poses, 2.0) << "every sweep is matched or counted as skipped";
  EXPECT_LE(max_depth, 2.0) << "the sweep queue stays within --sweep-queue";

  auto live = read_trajectory(file("fast.csv"));
  auto truth = dataset::read_ground_truth_csv(dataset() + "/ground_truth.csv");
  ASSERT_TRUE(live.ok()) << live.status();
  ASSERT_TRUE(truth.ok()) << truth.status();
  std::size_t tracking = 0, checked = 0;
  double worst_m = 0.0;
  for (const PoseEstimate& e : live->poses) {
    if (e.status != LocalizerStatus::kTracking) continue;
    ++tracking;
    // The truth pose nearest in time (100 Hz).
    auto it = std::lower_bound(truth->begin(), truth->end(), e.stamp_s,
                               [](const PoseStamped& p, double t) { return p.stamp_s < t; });
    if (it == truth->end()) continue;
    ++checked;
    worst_m = std::max(worst_m, (it->position_m - e.position_m).head<2>().norm());
  }
  std::printf("robot fast: %zu poses, %zu tracking, worst horizontal error %.3f m\n", live->poses.size(), tracking,
              worst_m);
  EXPECT_GE(live->poses.size(), 10u) << "it keeps localizing after its first search";
  EXPECT_GT(tracking, live->poses.size() * 8 / 10);
  EXPECT_GT(checked, 0u);
  EXPECT_LT(worst_m, 0.5);
}

// Live mismatch reports reach the server through the outbox while the run
// goes on (not only at the final flush): the tiles in view are judged and
// their reports (ok ones at most every 5 s per tile) are delivered.
TEST_F(RobotCli, MismatchReportsReachTheServerWhileLive) {
  auto meta = dataset::read_dataset_metadata(dataset());
  ASSERT_TRUE(meta.ok()) << meta.status();
  Server server;
  start_server(server, "reports");
  Robot robot;
  start_robot(robot, server, "reports", meta->start_unix_s,
              {"--detect-mismatch", "--robot-id", "live-robot", "--report-queue", file("reports_outbox.sqlite")});
  UdpSink sink;
  const pid_t play = start_play(robot, sink, {"--rate", "1", "--duration", "10"}, "reports");
  ASSERT_EQ(wait_exit(play), 0) << read_text(file("reports_play.log"));
  // Delivered while live: read before the robot is told to stop.
  double delivered = 0.0;
  for (int i = 0; i < 50 && delivered == 0.0; ++i) {
    delivered = metrics(robot).at("fleetmap_robot_reports_delivered_total");
    if (delivered == 0.0) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  httplib::Client client("127.0.0.1", server.port);
  client.set_read_timeout(5, 0);
  client.set_bearer_token_auth(*token_);
  auto listed = client.Get("/api/v1/maps/sim/reports?limit=1000");
  ::kill(robot.pid, SIGTERM);
  ASSERT_EQ(wait_exit(robot.pid), 0) << read_text(robot.log);
  EXPECT_GT(delivered, 0.0) << "no report was delivered while the robot ran";
  ASSERT_TRUE(listed && listed->status == 200) << (listed ? listed->body : "no response");
  const auto reports = nlohmann::json::parse(listed->body)["reports"];
  ASSERT_FALSE(reports.empty()) << listed->body;
  EXPECT_GE(static_cast<double>(reports.size()), delivered);
  for (const auto& r : reports) EXPECT_EQ(r["robot_id"], "live-robot") << r.dump();
}

// A clock jump: the same recording played again from its start, so every
// sensor's stamps step back together. The streams go offset, the clock
// re-anchors after --clock-reanchor-after, the localizer restarts on the
// new timeline, and poses come again.
TEST_F(RobotCli, ASensorClockJumpReanchorsAndRestartsTheLocalizer) {
  auto meta = dataset::read_dataset_metadata(dataset());
  ASSERT_TRUE(meta.ok()) << meta.status();
  Server server;
  start_server(server, "jump");
  Robot robot;
  start_robot(robot, server, "jump", meta->start_unix_s, {"--clock-reanchor-after", "1"});
  UdpSink sink;
  const pid_t first = start_play(robot, sink, {"--rate", "1", "--start", "10", "--duration", "6"}, "jump_first");
  ASSERT_EQ(wait_exit(first), 0) << read_text(file("jump_first_play.log"));
  const auto before = metrics(robot);
  const double stamp_before_s = latest_pose_stamp_s(robot);
  EXPECT_GT(stamp_before_s, 12.0);
  EXPECT_EQ(before.at("fleetmap_robot_localizer_restarts_total"), 0.0);
  EXPECT_GT(before.at("fleetmap_robot_poses_total"), 0.0);
  // 10 s back in time.
  const pid_t second = start_play(robot, sink, {"--rate", "1", "--duration", "8"}, "jump_second");
  ASSERT_EQ(wait_exit(second), 0) << read_text(file("jump_second_play.log"));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto m = metrics(robot);
  const double stamp_after_s = latest_pose_stamp_s(robot);
  ::kill(robot.pid, SIGTERM);
  ASSERT_EQ(wait_exit(robot.pid), 0) << read_text(robot.log);
  EXPECT_LT(stamp_after_s, 9.0) << "the latest pose is of the new timeline";
  EXPECT_GT(m.at("fleetmap_robot_clock_total{stream=\"lidar\",verdict=\"offset\"}"), 0.0);
  double reanchors = 0.0;
  for (const char* stream : {"lidar", "imu", "wheel", "gnss"}) {
    reanchors += m.at(std::string("fleetmap_robot_clock_total{stream=\"") + stream + "\",verdict=\"reanchored\"}");
  }
  EXPECT_EQ(reanchors, 1.0) << "one jump, one re-anchor";
  EXPECT_EQ(m.at("fleetmap_robot_localizer_restarts_total"), 1.0);
  EXPECT_GT(m.at("fleetmap_robot_poses_total"), before.at("fleetmap_robot_poses_total"))
      << "poses again on the new timeline";
}

}  // namespace
}  // namespace fleetmap
