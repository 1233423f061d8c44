#include "tools/robot/robot_runtime.hpp"

#include <chrono>
#include <cmath>
#include <fstream>
#include <memory>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>
#include <vector>

#include "api/report_uploader.hpp"
#include "api/tile_client.hpp"
#include "localizer/localizer_pipeline.hpp"
#include "localizer/trajectory_io.hpp"
#include "mapserver/map_frame.hpp"
#include "tools/cli_args.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/dataset/csv_table.hpp"
#include "tools/dataset/sensor_csv.hpp"
#include "tools/motion_prefetcher.hpp"
#include "tools/partial_output_file.hpp"
#include "tools/robot/input_queue.hpp"
#include "tools/robot/latency_recorder.hpp"
#include "tools/robot/lidar_receiver.hpp"
#include "tools/robot/nmea_receiver.hpp"
#include "tools/robot/pose_board.hpp"
#include "tools/robot/pose_http_server.hpp"
#include "tools/robot/robot_metrics.hpp"
#include "tools/robot/robot_settings.hpp"
#include "tools/robot/sensor_datagram_receiver.hpp"

namespace fleetmap::tools::robot {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(SteadyTime from) { return std::chrono::duration<double>(Clock::now() - from).count(); }

Status validate(const RobotOptions& o) {
  if (o.server.empty()) return InvalidArgument("--server (or robot.server) is required: the map server's URL");
  if (o.rig.empty() && !o.rig_in_file) {
    return InvalidArgument(
        "--rig (or the file's robot.rig or [robot.sensors]) is required: a dataset directory or metadata.json of the "
        "rig");
  }
  if (o.threads < 0 || o.threads > 64) return InvalidArgument("--threads must be in [0, 64]");
  if (o.sweep_queue < 1 || o.sweep_queue > 64) return InvalidArgument("--sweep-queue must be in [1, 64]");
  if (o.aux_queue < 100 || o.aux_queue > 1000000) return InvalidArgument("--aux-queue must be in [100, 1000000]");
  if (!(o.aux_wait_s >= 0.0 && o.aux_wait_s <= 1.0)) return InvalidArgument("--aux-wait must be in [0, 1] s");
  if (!(o.max_clock_offset_s > 0.0 && o.max_clock_offset_s <= 3600.0))
    return InvalidArgument("--max-clock-offset must be in (0, 3600] s");
  if (!(o.clock_reanchor_after_s > 0.0 && o.clock_reanchor_after_s <= 3600.0))
    return InvalidArgument("--clock-reanchor-after must be in (0, 3600] s");
  if (!(o.cut_azimuth_deg >= 0.0 && o.cut_azimuth_deg < 360.0))
    return InvalidArgument("--cut-azimuth must be in [0, 360)");
  if (!(o.duration_s >= 0.0) || !std::isfinite(o.duration_s)) return InvalidArgument("--duration must be >= 0");
  if (!(o.hdop_to_std_m > 0.0 && o.hdop_to_std_m < 100.0)) return InvalidArgument("--hdop-std must be in (0, 100) m");
  if (!(o.gnss_heading_std_deg > 0.0 && o.gnss_heading_std_deg <= 180.0))
    return InvalidArgument("--gnss-heading-std must be in (0, 180] deg");
  for (int port : {o.lidar_port, o.nmea_port, o.sensor_port})
    if (port < -1 || port > 65535) return InvalidArgument("ports must be in [0, 65535] (-1: off)");
  if (o.lidar_port < 0) return InvalidArgument("--lidar-port is required: the localizer matches lidar sweeps");
  if (!sensors::velodyne_model_from_name(o.velodyne_model))
    return InvalidArgument("--velodyne-model must be VLP-16, VLP-32C or HDL-32E");
  return Status::Ok();
}

// What the matcher thread publishes for /metrics (the Localizer itself is
// the matcher's alone).
struct MatcherState {
  MapWindowStatus map;
  bool have_pose = false;
  LocalizerStatus status = LocalizerStatus::kInitializing;
  bool alarm = false;
  std::uint64_t poses = 0, input_errors = 0, restarts = 0;
  std::array<std::uint64_t, 5> status_counts{};
  double processing_last_s = 0.0;
};

}  // namespace

Result<RobotRunSummary> run_robot(const RobotOptions& o, const SettingsFile* file, const std::atomic<bool>& stop,
                                  void (*on_ready)(const std::string& line)) {
  FLEETMAP_RETURN_IF_ERROR(validate(o));
  // The defaults with what the rig states < the settings file < the flags given.
  FLEETMAP_ASSIGN_OR_RETURN(const LocalizerMethod method, robot_method(o, file));
  const auto model = sensors::velodyne_model_from_name(o.velodyne_model);
  const dataset::DatasetMetadata& rig = o.rig_metadata;
  const double epoch_unix_s =
      o.epoch_unix_s >= 0.0
          ? o.epoch_unix_s
          : std::floor(std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count());
  FLEETMAP_ASSIGN_OR_RETURN(LocalizerSettings settings, robot_localizer_settings(o, method, file));
  settings.mismatch.unix_offset_s = epoch_unix_s;

  api::TileClientSettings ts;
  ts.server_url = o.server;
  ts.map_name = o.map;
  ts.token = token_or_environment(o.token);
  ts.disk_cache_dir = o.cache_dir;
  ts.prefetch_corridor_m = settings.window.load_radius_m;
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<api::TileClient> tiles, api::TileClient::connect(std::move(ts)));
  FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(tiles->map().origin));
  MotionPrefetcher prefetcher(*tiles, /*horizon_s=*/10.0, settings.window.replan_distance_m);

  std::unique_ptr<api::ReportUploader> uploader;
  if (settings.detect_mismatch) {
    api::ReportUploaderSettings us;
    us.server_url = o.server;
    us.map_name = o.map;
    us.token = token_or_environment(o.token);
    us.queue_path = !o.report_queue.empty() ? o.report_queue
                    : !o.trajectory.empty() ? o.trajectory + ".reports.sqlite"
                                            : std::string("robot_reports.sqlite");
    FLEETMAP_ASSIGN_OR_RETURN(uploader, api::ReportUploader::open(std::move(us)));
    uploader->start();
  }
  std::atomic<std::uint64_t> report_errors{0};
  auto make_localizer = [&]() -> Result<std::unique_ptr<Localizer>> {
    FLEETMAP_ASSIGN_OR_RETURN(auto localizer, Localizer::create(settings, frame, tiles.get()));
    if (uploader) {
      localizer->set_report_sink([&](const MismatchReport& r) {
        if (!uploader->enqueue(r).ok()) ++report_errors;
      });
    }
    return localizer;
  };
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<Localizer> localizer, make_localizer());

  std::optional<PartialOutputFile> trajectory;
  if (!o.trajectory.empty()) {
    trajectory.emplace(o.trajectory);
    FLEETMAP_RETURN_IF_ERROR(trajectory->status());
    write_trajectory_header(trajectory->stream(), TrajectoryFormat::kCsv, method_name(method));
  }
  std::optional<dataset::CsvWriter> gnss_log;
  if (!o.gnss_log.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(gnss_log, dataset::CsvWriter::create(o.gnss_log, dataset::gnss_columns()));
  }

  // Inputs.
  const SteadyTime start = Clock::now();
  SensorClock clock(ClockSettings{o.max_clock_offset_s, o.clock_reanchor_after_s}, start);
  InputQueue queue(static_cast<std::size_t>(o.sweep_queue), static_cast<std::size_t>(o.aux_queue));
  InputCounters counters;
  constexpr double kReceiveTimeoutS = 0.1;
  sensors::VelodyneSweepDecoderOptions decoder_options;
  decoder_options.model = *model;
  decoder_options.cut_azimuth_deg = o.cut_azimuth_deg;
  decoder_options.max_range_m = rig.lidar.max_range_m;
  FLEETMAP_ASSIGN_OR_RETURN(UdpSocket lidar_socket, UdpSocket::bind(o.listen_host, o.lidar_port, kReceiveTimeoutS));
  const int lidar_port = lidar_socket.port();
  LidarReceiver lidar(std::move(lidar_socket), decoder_options, epoch_unix_s, clock, queue, counters);
  NmeaFixSettings fix_settings;
  fix_settings.epoch_unix_s = epoch_unix_s;
  fix_settings.hdop_to_std_m = o.hdop_to_std_m;
  fix_settings.heading_std_rad = o.gnss_heading_std_deg * 3.14159265358979323846 / 180.0;
  std::unique_ptr<NmeaReceiver> nmea, nmea_device;
  int nmea_port = -1, sensor_port = -1;
  if (o.nmea_port >= 0) {
    FLEETMAP_ASSIGN_OR_RETURN(UdpSocket s, UdpSocket::bind(o.listen_host, o.nmea_port, kReceiveTimeoutS));
    nmea_port = s.port();
    nmea = std::make_unique<NmeaReceiver>(std::move(s), fix_settings, clock, queue, counters);
  }
  if (!o.nmea_device.empty())
    nmea_device = std::make_unique<NmeaReceiver>(o.nmea_device, fix_settings, clock, queue, counters);
  std::unique_ptr<SensorDatagramReceiver> sensor;
  if (o.sensor_port >= 0) {
    FLEETMAP_ASSIGN_OR_RETURN(UdpSocket s, UdpSocket::bind(o.listen_host, o.sensor_port, kReceiveTimeoutS));
    sensor_port = s.port();
    sensor = std::make_unique<SensorDatagramReceiver>(std::move(s), clock, queue, counters);
  }

  // Outputs.
  std::optional<UdpSocket> pose_udp;
  if (!o.pose_udp.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(const auto hp, parse_host_port(o.pose_udp, "--pose-udp"));
    FLEETMAP_ASSIGN_OR_RETURN(pose_udp, UdpSocket::connect(hp.first, hp.second));
  }
  PoseBoard board;
  LatencyRecorder latency;
  std::mutex state_mutex;
  MatcherState state;
  auto snapshot = [&]() {
    RobotMetricsSnapshot m;
    m.latency_p50_s = latency.quantile(0.5);
    m.latency_p90_s = latency.quantile(0.9);
    m.latency_p99_s = latency.quantile(0.99);
    m.latency_max_s = latency.max_s();
    m.latency_sum_s = latency.sum_s();
    m.latency_count = latency.count();
    m.sweep_queue_depth = queue.sweep_depth();
    m.aux_queue_depth = queue.aux_depth();
    m.queue = queue.counters();
    sensors::NmeaCounters nc = nmea ? nmea->counters() : sensors::NmeaCounters{};
    if (nmea_device) {
      const sensors::NmeaCounters d = nmea_device->counters();
      nc.checksum_errors += d.checksum_errors;
      nc.malformed += d.malformed;
      nc.unsupported += d.unsupported;
      nc.garbage_bytes += d.garbage_bytes;
    }
    m.bad_packets = {{{"lidar_wrong_size", counters.lidar_wrong_size.load()},
                      {"lidar_corrupt", counters.lidar_corrupt.load()},
                      {"lidar_wrong_model", counters.lidar_wrong_model.load()},
                      {"lidar_reordered", lidar.decode_counters().reordered_packets},
                      {"lidar_clock", counters.lidar_clock_dropped.load()},
                      {"nmea_checksum", nc.checksum_errors},
                      {"nmea_malformed", nc.malformed},
                      {"nmea_unsupported", nc.unsupported},
                      {"nmea_garbage_bytes", nc.garbage_bytes},
                      {"sensor_malformed", counters.sensor_malformed.load()},
                      {"aux_clock", counters.aux_clock_dropped.load()},
                      {"oversized", counters.oversized.load()}}};
    m.lidar_packets = counters.lidar_packets.load();
    m.sweeps_decoded = counters.sweeps.load();
    m.gnss_fixes = counters.nmea_fixes.load();
    m.imu_samples = counters.imu_samples.load();
    m.wheel_samples = counters.wheel_samples.load();
    m.clock = clock.counters();
    {
      std::lock_guard<std::mutex> lock(state_mutex);
      m.localizer_restarts = state.restarts;
      m.input_errors = state.input_errors;
      m.poses = state.poses;
      m.status_counts = state.status_counts;
      m.have_pose = state.have_pose;
      m.status = state.status;
      m.divergence_alarm = state.alarm;
      m.map = state.map;
      m.processing_last_s = state.processing_last_s;
    }
    m.server_online = !tiles->degraded();
    m.tiles = tiles->stats();
    if (uploader) {
      const api::ReportUploaderStats us = uploader->stats();
      m.reports_enqueued = us.enqueued;
      m.reports_delivered = us.delivered;
    }
    m.uptime_s = seconds_since(start);
    return m;
  };
  PoseHttpServer http(board, [&] { return format_prometheus(snapshot()); });
  int http_port = -1;
  if (!o.http.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(const auto hp, parse_host_port(o.http, "--http"));
    FLEETMAP_RETURN_IF_ERROR(http.start(hp.first, hp.second));
    http_port = http.port();
  }

  // The matcher: one thread owns the Localizer.
  std::atomic<bool> matcher_failed{false};
  Status matcher_status;
  std::thread matcher([&] {
    TimedSweep sweep;
    std::vector<AuxMessage> aux;
    std::uint64_t reanchors_seen = 0;
    double gnss_logged_until_s = -1e300;
    auto count_error = [&](const Status& st) {
      if (st.ok()) return;
      std::lock_guard<std::mutex> lock(state_mutex);
      ++state.input_errors;
    };
    auto deliver = [&](const std::vector<AuxMessage>& messages) {
      for (const AuxMessage& m : messages) {
        if (const auto* imu = std::get_if<ImuSample>(&m)) {
          count_error(localizer->on_imu(*imu));
        } else if (const auto* wheel = std::get_if<WheelSpeed>(&m)) {
          count_error(localizer->on_wheel(*wheel));
        } else if (const auto* fix = std::get_if<GnssFix>(&m)) {
          count_error(localizer->on_gnss(*fix));
          if (gnss_log && fix->stamp_s > gnss_logged_until_s) {
            double row[16];
            dataset::to_row(*fix, row);
            (void)gnss_log->append(row);
            gnss_logged_until_s = fix->stamp_s;
          }
        }
      }
      (void)localizer->take_estimates();  // the pose is published per sweep
    };
    while (queue.take(rig.lidar.sweep_period_s, o.aux_wait_s, sweep, aux)) {
      if (const std::uint64_t r = clock.reanchors(); r != reanchors_seen) {
        // The timeline moved: the filter's history is in the old one.
        reanchors_seen = r;
        Result<std::unique_ptr<Localizer>> fresh = make_localizer();
        if (!fresh.ok()) {
          matcher_status = fresh.status();
          matcher_failed = true;
          return;
        }
        localizer = std::move(fresh).value();
        std::lock_guard<std::mutex> lock(state_mutex);
        ++state.restarts;
      }
      deliver(aux);
      count_error(localizer->on_scan(sweep.scan));
      for (const PoseEstimate& e : localizer->take_estimates()) {
        const double latency_s = seconds_since(sweep.completed_at);
        const std::string line = board.publish(e, latency_s);
        if (pose_udp) (void)pose_udp->send(line.data(), line.size());
        latency.record(latency_s);
        prefetcher.on_estimate(e);
        if (trajectory) write_trajectory_row(trajectory->stream(), TrajectoryFormat::kCsv, e);
        std::lock_guard<std::mutex> lock(state_mutex);
        ++state.poses;
        ++state.status_counts[static_cast<int>(e.status)];
        state.have_pose = true;
        state.status = e.status;
        state.alarm = e.divergence_alarm;
        state.processing_last_s = e.processing_s;
      }
      const MapWindowStatus ms = localizer->map_status();
      std::lock_guard<std::mutex> lock(state_mutex);
      state.map = ms;
    }
    // What came after the last sweep, as a replay delivers it at its end.
    queue.drain_aux(aux);
    deliver(aux);
  });

  lidar.start();
  if (nmea) (void)nmea->start();  // UDP: cannot fail once bound
  if (nmea_device) {
    const Status st = nmea_device->start();
    if (!st.ok()) {
      queue.close();
      matcher.join();
      return st;
    }
  }
  if (sensor) sensor->start();
  if (on_ready) {
    on_ready("robot ready: lidar udp " + std::to_string(lidar_port) + ", nmea udp " + std::to_string(nmea_port) +
             ", sensor udp " + std::to_string(sensor_port) + ", http " + std::to_string(http_port));
  }
  const SteadyTime ready = Clock::now();
  while (!stop && !matcher_failed && (o.duration_s <= 0.0 || seconds_since(ready) < o.duration_s))
    std::this_thread::sleep_for(std::chrono::milliseconds(20));

  // Inputs first, then the matcher finishes the sweep in hand.
  lidar.stop();
  if (nmea) nmea->stop();
  if (nmea_device) nmea_device->stop();
  if (sensor) sensor->stop();
  queue.close();
  matcher.join();
  board.close();
  if (matcher_failed) return matcher_status;
  localizer->finish_mismatch();
  if (uploader) {
    (void)uploader->flush();  // what the server did not take stays queued on disk
    uploader->stop();
  }
  http.stop();

  RobotRunSummary summary;
  const RobotMetricsSnapshot m = snapshot();
  summary.sweeps = m.queue.sweeps_in;
  summary.skipped = m.queue.sweeps_skipped;
  summary.poses = m.poses;
  for (const auto& [kind, count] : m.bad_packets) summary.bad_packets += kind ? count : 0;
  summary.latency_p50_s = m.latency_p50_s;
  summary.latency_p99_s = m.latency_p99_s;
  summary.latency_max_s = m.latency_max_s;
  summary.wall_s = seconds_since(ready);
  if (gnss_log) FLEETMAP_RETURN_IF_ERROR(gnss_log->finish());
  if (trajectory) {
    if (m.poses == 0) return FailedPrecondition("no pose was estimated; " + o.trajectory + " not written");
    FLEETMAP_RETURN_IF_ERROR(trajectory->commit());
  }
  return summary;
}

}  // namespace fleetmap::tools::robot
