// Every setting of `fleetmap robot` in one struct (docs/robot.md): the
// defaults < what --rig states < the settings file's [robot] tables < the
// flags given (tools/robot/robot_settings.hpp).
#pragma once

#include <string>

#include "tools/dataset/dataset_metadata.hpp"

namespace fleetmap::tools::robot {

struct RobotOptions {
  // Map server and the tile cache that keeps the robot localizing offline.
  std::string server;  // http://HOST:PORT
  std::string map = "default";
  std::string token;      // bearer secret; default $FLEETMAP_TOKEN
  std::string cache_dir;  // on-disk tile cache (optional)
  // The sensor rig: a dataset directory (or its metadata.json) whose
  // extrinsics, lidar sweep period and IMU noise describe this robot.
  std::string rig;
  // What the rig states (its metadata; defaults without one), with the
  // settings file's [robot.sensors] over it: the extrinsics, the sweep period
  // and the lidar's range the robot runs with.
  dataset::DatasetMetadata rig_metadata;
  bool rig_in_file = false;  // the settings file has a [robot.sensors] table
  std::string method;        // empty: the --config file's method, else ndt++
  // Settings file (TOML, docs/configuration.md): its [localize] tables tune
  // the localizer as they do `fleetmap localize`; flags given win.
  std::string config;
  int threads = 2;
  // Block each sweep on the map window's update, as a replay does
  // (deterministic); live, the matcher goes on with the current target while
  // the next one is built.
  bool wait_for_tiles = false;

  // Inputs.
  std::string listen_host = "0.0.0.0";
  // Ports: `fleetmap play`'s layout for --udp HOST:2368; 0 binds any free
  // port, -1 turns the input off.
  int lidar_port = 2368;    // Velodyne data packets
  int nmea_port = 2370;     // NMEA 0183 sentences (GGA, RMC, HDT, THS)
  int sensor_port = 2371;   // IMU / wheel datagrams (sensors/sensor_datagram.hpp)
  std::string nmea_device;  // a serial device (or file) of NMEA text, read like a file
  std::string velodyne_model = "VLP-16";
  double cut_azimuth_deg = 0.0;

  // Clock policy (tools/robot/sensor_clock.hpp).
  double epoch_unix_s = -1.0;           // time base: seconds since this Unix time (< 0: now, to the second)
  double max_clock_offset_s = 1.0;      // a stamp this far from the robot's sensor time is dropped
  double clock_reanchor_after_s = 2.0;  // ... unless every stream agrees for this long: re-anchor
  double hdop_to_std_m = 2.5;           // GGA: reported 1-sigma = HDOP x this
  double gnss_heading_std_deg = 1.0;    // HDT/THS carry no accuracy

  // Real time.
  int sweep_queue = 2;       // complete sweeps waiting for the matcher; older ones are skipped
  int aux_queue = 20000;     // IMU/GNSS/wheel messages waiting; the oldest are dropped beyond
  double aux_wait_s = 0.02;  // how long a sweep waits for the IMU to pass its end

  // Outputs.
  std::string pose_udp;    // HOST:PORT for JSON lines
  std::string http;        // HOST:PORT for /pose, /pose/stream, /metrics
  std::string trajectory;  // CSV written at the end (like `fleetmap localize`)
  bool detect_mismatch = false;
  std::string robot_id = "robot";
  std::string report_queue;  // outbox file (default TRAJECTORY.reports.sqlite or robot_reports.sqlite)
  double duration_s = 0.0;   // 0: until SIGINT/SIGTERM
  std::string gnss_log;      // the GNSS fixes as received, gnss.csv format (diagnostics, tests)
};

}  // namespace fleetmap::tools::robot
