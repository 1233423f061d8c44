#include "tools/config/settings_schema.hpp"
#include "tools/config/settings_schema_tables.hpp"

namespace fleetmap::tools {

// [robot]: `fleetmap robot`'s own options (tools/robot/robot_options.hpp).
// The ranges are those robot_runtime.cpp's validate() enforces on flags.
namespace {

void visit_extrinsic(SettingsVisitor& v, const char* name, const char* comment, dataset::Extrinsic& e) {
  v.table(name, comment, [&] {
    v.number("x_m", e.translation_m.x(), closed(-100.0, 100.0), "m, x of the sensor's origin in base");
    v.number("y_m", e.translation_m.y(), closed(-100.0, 100.0), "m, its y");
    v.number("z_m", e.translation_m.z(), closed(-100.0, 100.0), "m, its z");
    v.number("qx", e.rotation.x(), closed(-1.0, 1.0), "the rotation sensor -> base, a unit quaternion: x");
    v.number("qy", e.rotation.y(), closed(-1.0, 1.0), "...y");
    v.number("qz", e.rotation.z(), closed(-1.0, 1.0), "...z");
    v.number("qw", e.rotation.w(), closed(-1.0, 1.0), "...w");
  });
}

}  // namespace

void visit_robot_options(SettingsVisitor& v, robot::RobotOptions& s, bool rig_table) {
  v.table("robot", "fleetmap robot (docs/robot.md); command-line flags win", [&] {
    v.text("server", s.server, {}, "the map server's URL, http://HOST:PORT");
    v.text("map", s.map, {}, "map name on the server");
    v.text("cache_dir", s.cache_dir, {}, "on-disk tile cache, kept across runs (empty: memory only)");
    v.text("rig", s.rig, {}, "dataset directory or metadata.json stating the rig ([robot.sensors] goes over it)");
    v.text("robot_id", s.robot_id, {}, "robot name in mismatch reports");
    v.text("report_queue", s.report_queue, {}, "outbox file (empty: TRAJECTORY.reports.sqlite)");
    v.table("inputs", "UDP sensor inputs (port 0: any free port, -1: off)", [&] {
      v.text("listen", s.listen_host, {}, "address the UDP inputs bind to");
      v.count("lidar_port", s.lidar_port, 0, 65535, "Velodyne data packets");
      v.count("nmea_port", s.nmea_port, -1, 65535, "NMEA 0183 sentences (GGA, RMC, HDT, THS)");
      v.count("sensor_port", s.sensor_port, -1, 65535, "IMU and wheel speed datagrams (sensors/sensor_datagram.hpp)");
      v.text("nmea_device", s.nmea_device, {}, "serial device (or file) of NMEA sentences (empty: none)");
      v.text("velodyne_model", s.velodyne_model, {"VLP-16", "VLP-32C", "HDL-32E"}, "VLP-16, VLP-32C or HDL-32E");
      v.number("cut_azimuth_deg", s.cut_azimuth_deg, {0.0, 360.0, false, true},
               "deg, Velodyne azimuth where a sweep starts");
      v.number("hdop_to_std_m", s.hdop_to_std_m, {0.0, 100.0, true, true}, "m, a GGA fix's 1-sigma per unit of HDOP");
      v.number("gnss_heading_std_deg", s.gnss_heading_std_deg, {0.0, 180.0, true, false},
               "deg, 1-sigma of an HDT/THS heading");
    });
    v.table("clock", "one time base for every sensor (tools/robot/sensor_clock.hpp)", [&] {
      v.number("epoch_unix_s", s.epoch_unix_s, closed(-1.0, 1e11),
               "s, Unix time of stamp 0 (< 0: the start, to the second)");
      v.number("max_offset_s", s.max_clock_offset_s, {0.0, 3600.0, true, false},
               "s, stamps further than this from sensor time are dropped");
      v.number("reanchor_after_s", s.clock_reanchor_after_s, {0.0, 3600.0, true, false},
               "s, re-anchor once every stream stayed offset this long");
    });
    v.table("realtime", "the bounded input queue: the matcher takes the newest sweep, older ones are skipped", [&] {
      v.count("sweep_queue", s.sweep_queue, 1, 64, "complete sweeps that may wait for the matcher");
      v.count("aux_queue", s.aux_queue, 100, 1'000'000, "IMU, wheel and GNSS messages that may wait");
      v.number("aux_wait_s", s.aux_wait_s, closed(0.0, 1.0), "s, longest wait of a sweep for the IMU to pass its end");
    });
    v.table("outputs", "where poses go (empty: off)", [&] {
      v.text("pose_udp", s.pose_udp, {}, "HOST:PORT each pose is sent to as a JSON line");
      v.text("http", s.http, {}, "HOST:PORT of /pose, /pose/stream and /metrics (bind it to 127.0.0.1)");
    });
    if (!rig_table) return;
    v.table("sensors", "the sensor rig over what `rig` states: the lidar's sweep and range, the extrinsics", [&] {
      dataset::DatasetMetadata& m = s.rig_metadata;
      v.number("sweep_period_s", m.lidar.sweep_period_s, {0.0, 1.0, true, false}, "s, one lidar revolution");
      v.number("lidar_max_range_m", m.lidar.max_range_m, {0.0, 1000.0, true, false},
               "m, farther returns are dropped by the decoder");
      visit_extrinsic(v, "lidar_to_base", "the lidar in base (T_base_lidar)", m.lidar_to_base);
      visit_extrinsic(v, "imu_to_base", "the IMU in base (T_base_imu)", m.imu_to_base);
      v.table("gnss_antenna_in_base", "the GNSS antenna's phase centre in base (the lever arm)", [&] {
        v.number("x_m", m.gnss_antenna_in_base_m.x(), closed(-20.0, 20.0), "m, x in base");
        v.number("y_m", m.gnss_antenna_in_base_m.y(), closed(-20.0, 20.0), "m, y in base");
        v.number("z_m", m.gnss_antenna_in_base_m.z(), closed(-20.0, 20.0), "m, z in base");
      });
    });
  });
}

}  // namespace fleetmap::tools
