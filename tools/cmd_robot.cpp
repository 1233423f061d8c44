// fleetmap robot: the live localizer (docs/robot.md). Velodyne packets, NMEA
// and IMU/wheel datagrams arrive on UDP; tiles come from the map server
// through the robot's cache; poses leave as JSON lines over UDP and on a
// local HTTP endpoint with /metrics. --duration or SIGINT/SIGTERM end the
// run; the trajectory is written like `fleetmap localize` writes it. The
// settings file's [robot] tables hold every option below but the token,
// the method (its [localize] method), threads and per-run outputs.
#include <pthread.h>
#include <signal.h>

#include <atomic>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>
#include <thread>

#include "tools/commands.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/robot/robot_runtime.hpp"
#include "tools/robot/robot_settings.hpp"

namespace fleetmap::tools {

namespace {

void print_ready(const std::string& line) { std::cerr << "fleetmap " << line << std::endl; }

// The defaults < the rig < the settings file < the flags given: the file
// goes over the parsed options, then every flag given is applied again
// (CLI11 keeps what it parsed; its callback writes it into the option's
// variable), as `fleetmap serve` does.
Status resolve_options(CLI::App& cmd, robot::RobotOptions& o, std::optional<SettingsFile>& file) {
  if (!o.config.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(file, SettingsFile::read(o.config));
  }
  // The method first: a wrong one is a usage error, whatever the rig.
  FLEETMAP_RETURN_IF_ERROR(robot::robot_method(o, file ? &*file : nullptr).status());
  FLEETMAP_RETURN_IF_ERROR(robot::apply_rig_and_file(o.rig, file ? &*file : nullptr, o));
  if (file) {
    for (CLI::Option* option : cmd.get_options()) {
      if (option->count() > 0) option->run_callback();
    }
  }
  return Status::Ok();
}

Status run_robot_command(CLI::App& cmd, robot::RobotOptions& o) {
  std::optional<SettingsFile> file;
  FLEETMAP_RETURN_IF_ERROR(resolve_options(cmd, o, file));
  // Signals go to one waiting thread (as in `fleetmap serve`): blocked here,
  // before any other thread exists, so every thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGUSR1);  // our own "run ended, stop waiting"
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  std::atomic<bool> stop{false};
  std::thread signal_waiter([&stop, signals] {
    int received = 0;
    sigwait(&signals, &received);
    if (received != SIGUSR1)
      std::cerr << "fleetmap robot: " << (received == SIGINT ? "SIGINT" : "SIGTERM") << ", stopping" << std::endl;
    stop = true;
  });
  Result<robot::RobotRunSummary> r = robot::run_robot(o, file ? &*file : nullptr, stop, &print_ready);
  pthread_kill(signal_waiter.native_handle(), SIGUSR1);
  signal_waiter.join();
  if (!r.ok()) return r.status();
  std::printf(
      "robot: %llu sweeps, %llu skipped, %llu poses, %llu bad packets in %.1f s; latency p50 %.1f ms, p99 %.1f ms, "
      "max %.1f ms\n",
      static_cast<unsigned long long>(r->sweeps), static_cast<unsigned long long>(r->skipped),
      static_cast<unsigned long long>(r->poses), static_cast<unsigned long long>(r->bad_packets), r->wall_s,
      1e3 * r->latency_p50_s, 1e3 * r->latency_p99_s, 1e3 * r->latency_max_s);
  return Status::Ok();
}

}  // namespace

void add_robot_command(CLI::App& app, CommandContext& ctx) {
  auto o = std::make_shared<robot::RobotOptions>();
  CLI::App* cmd = app.add_subcommand("robot", "Localize live from UDP sensor traffic against a map server");
  cmd->add_option("--server", o->server, "Map server URL (http://HOST:PORT; or the file's robot.server)");
  cmd->add_option("--map", o->map, "Map name on the server");
  cmd->add_option("--token", o->token, "Bearer token (default: $FLEETMAP_TOKEN)");
  cmd->add_option("--cache-dir", o->cache_dir, "On-disk tile cache (kept across runs; serves tiles offline)");
  cmd->add_option("--rig", o->rig,
                  "Dataset directory or metadata.json describing the rig (extrinsics, sweep period); the file's "
                  "[robot.sensors] goes over it");
  cmd->add_option("--method", o->method, "ndt+ | ndt++ | ndt++w (default: the --config file's, else ndt++)");
  cmd->add_option("--config", o->config,
                  "Settings file (TOML, docs/configuration.md; `fleetmap config dump --for robot` prints one): "
                  "[robot] and [localize] tables; flags win");
  cmd->add_option("--threads", o->threads, "Matcher threads (0: all cores)");
  cmd->add_flag("--wait-for-tiles", o->wait_for_tiles,
                "Block each sweep on map-window updates, as a replay does (deterministic, slower)");
  cmd->add_option("--listen", o->listen_host, "Address the UDP inputs bind to");
  cmd->add_option("--lidar-port", o->lidar_port, "UDP port of the Velodyne data packets (0: any free port)");
  cmd->add_option("--nmea-port", o->nmea_port, "UDP port of NMEA sentences (-1: off, 0: any free port)");
  cmd->add_option("--sensor-port", o->sensor_port, "UDP port of IMU/wheel datagrams (-1: off, 0: any free port)");
  cmd->add_option("--nmea-device", o->nmea_device, "Serial device (or file) of NMEA sentences");
  cmd->add_option("--velodyne-model", o->velodyne_model, "VLP-16, VLP-32C or HDL-32E");
  cmd->add_option("--cut-azimuth", o->cut_azimuth_deg, "Azimuth where a sweep starts, deg (as import-pcap)");
  cmd->add_option("--epoch-unix", o->epoch_unix_s, "Unix time of stamp 0 (default: the start, to the second)");
  cmd->add_option("--max-clock-offset", o->max_clock_offset_s,
                  "Stamps further than this from sensor time are dropped, s");
  cmd->add_option("--clock-reanchor-after", o->clock_reanchor_after_s,
                  "Re-anchor the clock after every stream stayed offset this long, s");
  cmd->add_option("--hdop-std", o->hdop_to_std_m, "GGA 1-sigma per unit of HDOP, m");
  cmd->add_option("--gnss-heading-std", o->gnss_heading_std_deg, "1-sigma of an HDT/THS heading, deg");
  cmd->add_option("--sweep-queue", o->sweep_queue, "Complete sweeps that may wait for the matcher");
  cmd->add_option("--aux-queue", o->aux_queue, "IMU/wheel/GNSS messages that may wait");
  cmd->add_option("--aux-wait", o->aux_wait_s, "Longest wait of a sweep for the IMU to pass its end, s");
  cmd->add_option("--pose-udp", o->pose_udp, "HOST:PORT to send each pose to as a JSON line");
  cmd->add_option("--http", o->http, "HOST:PORT of /pose, /pose/stream and /metrics (e.g. 127.0.0.1:8090)");
  cmd->add_option("--trajectory", o->trajectory, "Write the trajectory here at the end (CSV, as localize)");
  cmd->add_option("--gnss-log", o->gnss_log, "Write the GNSS fixes the localizer got (gnss.csv format)");
  cmd->add_flag("--detect-mismatch", o->detect_mismatch, "Judge map tiles and send reports through the outbox");
  cmd->add_option("--robot-id", o->robot_id, "Robot name in mismatch reports");
  cmd->add_option("--report-queue", o->report_queue, "Outbox file (default TRAJECTORY.reports.sqlite)");
  cmd->add_option("--duration", o->duration_s, "Stop after this many seconds (0: at SIGINT/SIGTERM)");
  cmd->callback([o, cmd, &ctx] {
    const Status s = run_robot_command(*cmd, *o);
    if (!s.ok()) ctx.exit_code = report_failure("robot", s);
  });
}

}  // namespace fleetmap::tools
