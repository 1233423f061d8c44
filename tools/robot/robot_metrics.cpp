#include "tools/robot/robot_metrics.hpp"

#include <cstdio>

namespace fleetmap::tools::robot {

namespace {

class Exposition {
 public:
  void family(const char* name, const char* type, const char* help) {
    text_ += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " " + type + "\n";
  }
  void sample(const std::string& name_and_labels, double value) {
    char number[64];
    std::snprintf(number, sizeof number, "%.9g", value);
    text_ += name_and_labels + " " + number + "\n";
  }
  void gauge(const char* name, const char* help, double value) {
    family(name, "gauge", help);
    sample(name, value);
  }
  void counter(const char* name, const char* help, double value) {
    family(name, "counter", help);
    sample(name, value);
  }
  std::string take() { return std::move(text_); }

 private:
  std::string text_;
};

}  // namespace

std::string format_prometheus(const RobotMetricsSnapshot& m) {
  Exposition e;
  const std::string lat = "fleetmap_robot_latency_seconds";
  e.family(
      lat.c_str(), "summary",
      "End-to-end latency, arrival of a sweep's last packet to its pose out (quantiles over the last 4096 sweeps)");
  e.sample(lat + "{quantile=\"0.5\"}", m.latency_p50_s);
  e.sample(lat + "{quantile=\"0.9\"}", m.latency_p90_s);
  e.sample(lat + "{quantile=\"0.99\"}", m.latency_p99_s);
  e.sample(lat + "_sum", m.latency_sum_s);
  e.sample(lat + "_count", static_cast<double>(m.latency_count));
  e.gauge("fleetmap_robot_latency_max_seconds", "Largest end-to-end latency of the run", m.latency_max_s);
  e.gauge("fleetmap_robot_match_seconds", "Matcher time on the last sweep", m.processing_last_s);

  e.family("fleetmap_robot_queue_depth", "gauge", "Messages waiting for the matcher");
  e.sample("fleetmap_robot_queue_depth{queue=\"sweeps\"}", static_cast<double>(m.sweep_queue_depth));
  e.sample("fleetmap_robot_queue_depth{queue=\"aux\"}", static_cast<double>(m.aux_queue_depth));
  e.counter("fleetmap_robot_sweeps_total", "Complete sweeps decoded and queued",
            static_cast<double>(m.queue.sweeps_in));
  e.counter("fleetmap_robot_sweeps_skipped_total", "Sweeps skipped because the matcher was behind",
            static_cast<double>(m.queue.sweeps_skipped));
  e.family("fleetmap_robot_dropped_messages_total", "counter", "IMU/wheel/GNSS messages dropped by the queue");
  e.sample("fleetmap_robot_dropped_messages_total{reason=\"queue_full\"}", static_cast<double>(m.queue.aux_dropped));
  e.sample("fleetmap_robot_dropped_messages_total{reason=\"late\"}", static_cast<double>(m.queue.aux_late));
  e.counter("fleetmap_robot_gnss_late_total", "GNSS fixes that came after their sweep (delivered with the next one)",
            static_cast<double>(m.queue.gnss_late));

  e.family("fleetmap_robot_bad_packets_total", "counter", "Input datagrams counted and dropped, by kind");
  for (const auto& [kind, count] : m.bad_packets) {
    if (kind != nullptr) e.sample(std::string("fleetmap_robot_bad_packets_total{kind=\"") + kind + "\"}", count);
  }
  e.family("fleetmap_robot_input_total", "counter", "Good input, by kind");
  e.sample("fleetmap_robot_input_total{kind=\"lidar_packet\"}", static_cast<double>(m.lidar_packets));
  e.sample("fleetmap_robot_input_total{kind=\"gnss_fix\"}", static_cast<double>(m.gnss_fixes));
  e.sample("fleetmap_robot_input_total{kind=\"imu\"}", static_cast<double>(m.imu_samples));
  e.sample("fleetmap_robot_input_total{kind=\"wheel\"}", static_cast<double>(m.wheel_samples));
  e.family("fleetmap_robot_clock_total", "counter", "Clock policy verdicts per stream (docs/robot.md, Clocks)");
  for (int i = 0; i < kSensorStreamCount; ++i) {
    const std::string s = stream_name(static_cast<SensorStreamId>(i));
    e.sample("fleetmap_robot_clock_total{stream=\"" + s + "\",verdict=\"accepted\"}", m.clock[i].accepted);
    e.sample("fleetmap_robot_clock_total{stream=\"" + s + "\",verdict=\"stale\"}", m.clock[i].stale);
    e.sample("fleetmap_robot_clock_total{stream=\"" + s + "\",verdict=\"offset\"}", m.clock[i].offset);
    e.sample("fleetmap_robot_clock_total{stream=\"" + s + "\",verdict=\"reanchored\"}", m.clock[i].reanchors);
  }
  e.counter("fleetmap_robot_localizer_restarts_total", "Localizer restarts after the clock re-anchored",
            static_cast<double>(m.localizer_restarts));
  e.counter("fleetmap_robot_input_errors_total", "Messages the localizer refused as malformed",
            static_cast<double>(m.input_errors));

  e.counter("fleetmap_robot_poses_total", "Poses published", static_cast<double>(m.poses));
  e.family("fleetmap_robot_poses_by_status_total", "counter", "Poses published, by localizer status");
  for (int i = 0; i < 5; ++i) {
    e.sample(std::string("fleetmap_robot_poses_by_status_total{status=\"") +
                 status_name(static_cast<LocalizerStatus>(i)) + "\"}",
             static_cast<double>(m.status_counts[i]));
  }
  e.family("fleetmap_robot_status", "gauge", "The latest pose's status (1 for the current one)");
  for (int i = 0; i < 5; ++i) {
    const auto s = static_cast<LocalizerStatus>(i);
    e.sample(std::string("fleetmap_robot_status{status=\"") + status_name(s) + "\"}",
             m.have_pose && m.status == s ? 1.0 : 0.0);
  }
  e.gauge("fleetmap_robot_divergence_alarm", "1 while the divergence detector's alarm is up",
          m.divergence_alarm ? 1.0 : 0.0);

  e.family("fleetmap_robot_map_window_tiles", "gauge", "Tiles of the localizer's map window");
  e.sample("fleetmap_robot_map_window_tiles{state=\"resident\"}", static_cast<double>(m.map.resident_tiles));
  e.sample("fleetmap_robot_map_window_tiles{state=\"wanted\"}", static_cast<double>(m.map.wanted_tiles));
  e.sample("fleetmap_robot_map_window_tiles{state=\"pending\"}", static_cast<double>(m.map.pending_tiles));
  e.sample("fleetmap_robot_map_window_tiles{state=\"failed\"}", static_cast<double>(m.map.failed_tiles));
  e.gauge("fleetmap_robot_map_target_cells", "NDT cells of the current target",
          static_cast<double>(m.map.target_cells));
  e.gauge("fleetmap_robot_map_server_online", "1 while the tile client reaches the map server",
          m.server_online ? 1.0 : 0.0);
  e.family("fleetmap_robot_tile_client_total", "counter", "The tile client's answers, by source");
  e.sample("fleetmap_robot_tile_client_total{kind=\"download\"}", static_cast<double>(m.tiles.downloads));
  e.sample("fleetmap_robot_tile_client_total{kind=\"memory_hit\"}", static_cast<double>(m.tiles.memory_hits));
  e.sample("fleetmap_robot_tile_client_total{kind=\"disk_hit\"}", static_cast<double>(m.tiles.disk_hits));
  e.sample("fleetmap_robot_tile_client_total{kind=\"offline_served\"}", static_cast<double>(m.tiles.offline_served));
  e.sample("fleetmap_robot_tile_client_total{kind=\"failure\"}", static_cast<double>(m.tiles.failures));
  e.counter("fleetmap_robot_reports_enqueued_total", "Mismatch reports written to the outbox",
            static_cast<double>(m.reports_enqueued));
  e.counter("fleetmap_robot_reports_delivered_total", "Mismatch reports the server acknowledged",
            static_cast<double>(m.reports_delivered));
  e.gauge("fleetmap_robot_uptime_seconds", "Seconds since the robot started", m.uptime_s);
  return e.take();
}

}  // namespace fleetmap::tools::robot
