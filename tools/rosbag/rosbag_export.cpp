#include "tools/rosbag/rosbag_export.hpp"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <variant>

#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/stamp_ns.hpp"
#include "tools/rosbag/ros_messages.hpp"
#include "tools/rosbag/rosbag2_sqlite_writer.hpp"

namespace fleetmap::rosbag {

namespace {

struct TopicSpec {
  const char* name;
  const char* type;  // ROS 2 spelling
};
constexpr TopicSpec kTopics[] = {
    {"/tf_static", "tf2_msgs/msg/TFMessage"}, {"/lidar/points", "sensor_msgs/msg/PointCloud2"},
    {"/imu/data", "sensor_msgs/msg/Imu"},     {"/gnss/fix", "sensor_msgs/msg/NavSatFix"},
    {"/gnss/heading", "sensor_msgs/msg/Imu"}, {"/wheel/odometry", "nav_msgs/msg/Odometry"},
};
enum TopicId { kTf, kLidar, kImu, kFix, kHeading, kWheel, kTopicCount };

// Writes to either storage behind one call.
class BagSink {
 public:
  static Result<std::unique_ptr<BagSink>> open(const std::string& path, const RosbagExportOptions& options) {
    auto sink = std::unique_ptr<BagSink>(new BagSink);
    if (std::filesystem::path(path).extension() == ".db3") {
      std::error_code ec;
      std::filesystem::remove(path, ec);
      FLEETMAP_ASSIGN_OR_RETURN(Rosbag2SqliteWriter w, Rosbag2SqliteWriter::open(path));
      sink->db3_.emplace(std::move(w));
      for (int i = 0; i < kTopicCount; ++i) {
        FLEETMAP_ASSIGN_OR_RETURN(sink->ids_[i], sink->db3_->add_topic(kTopics[i].name, kTopics[i].type));
      }
    } else if (std::filesystem::path(path).extension() == ".mcap") {
      FLEETMAP_ASSIGN_OR_RETURN(McapWriter w, McapWriter::open(path, options.mcap));
      sink->mcap_.emplace(std::move(w));
      for (int i = 0; i < kTopicCount; ++i) {
        const std::string normalized = normalize_type_name(kTopics[i].type);
        const std::uint16_t schema =
            sink->mcap_->add_schema(kTopics[i].type, "ros2msg", message_definition(normalized));
        sink->ids_[i] = sink->mcap_->add_channel(schema, kTopics[i].name, "cdr");
      }
    } else {
      return InvalidArgument("bag " + path + ": the name must end in .mcap or .db3");
    }
    return sink;
  }
  Status write(TopicId topic, std::int64_t stamp_ns, const std::string& cdr) {
    ++messages;
    if (db3_) return db3_->write(ids_[topic], stamp_ns, cdr);
    const auto t = static_cast<std::uint64_t>(stamp_ns);
    return mcap_->write_message(static_cast<std::uint16_t>(ids_[topic]), t, t, cdr);
  }
  Status close() { return db3_ ? db3_->close() : mcap_->close(); }
  std::size_t messages = 0;

 private:
  BagSink() = default;
  std::optional<McapWriter> mcap_;
  std::optional<Rosbag2SqliteWriter> db3_;
  std::int64_t ids_[kTopicCount] = {};
};

Transform transform_of(const dataset::Extrinsic& e, const char* child, std::int64_t stamp_ns) {
  Transform t;
  t.header = {stamp_ns, "base_link"};
  t.child_frame_id = child;
  t.translation = e.translation_m;
  t.rotation = e.rotation;
  return t;
}

void put(std::string& out, std::size_t offset, const void* v, std::size_t n) { std::memcpy(&out[offset], v, n); }

}  // namespace

Result<RosbagExportResult> export_dataset_to_bag(const std::string& dataset_dir, const std::string& out_path,
                                                 const RosbagExportOptions& options) {
  FLEETMAP_ASSIGN_OR_RETURN(const dataset::DatasetReader reader, dataset::DatasetReader::open(dataset_dir));
  const dataset::DatasetMetadata& md = reader.metadata();
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<BagSink> sink, BagSink::open(out_path, options));
  const auto start_ns = static_cast<std::int64_t>(std::llround(md.start_unix_s)) * dataset::kNsPerS;
  auto ns = [&](double stamp_s) { return start_ns + dataset::ns_from_seconds(stamp_s); };
  dataset::Extrinsic antenna;  // the NavSatFix frame: a point, its rotation is the identity
  antenna.translation_m = md.gnss_antenna_in_base_m;
  FLEETMAP_RETURN_IF_ERROR(sink->write(kTf, start_ns,
                                       encode_tf_message({transform_of(md.lidar_to_base, "lidar_link", start_ns),
                                                          transform_of(md.imu_to_base, "imu_link", start_ns),
                                                          transform_of(antenna, "gnss_link", start_ns)})));
  RosbagExportResult result;
  auto stream = reader.stream();
  dataset::SensorMessage message;
  PointCloud2 cloud;
  cloud.height = 1;
  cloud.point_step = 22;
  cloud.is_dense = true;
  cloud.header.frame_id = "lidar_link";
  auto f32 = static_cast<std::uint8_t>(PointFieldType::kFloat32);
  cloud.fields = {{"x", 0, f32, 1},
                  {"y", 4, f32, 1},
                  {"z", 8, f32, 1},
                  {"intensity", 12, f32, 1},
                  {"ring", 16, static_cast<std::uint8_t>(PointFieldType::kUInt16), 1},
                  {"time", 18, f32, 1}};
  std::string points;
  for (;;) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool more, stream->next(&message));
    if (!more) break;
    if (const auto* imu = std::get_if<ImuSample>(&message)) {
      Imu m;
      m.header = {ns(imu->stamp_s), "imu_link"};
      m.orientation_covariance[0] = -1.0;  // ROS: no orientation estimate
      m.angular_velocity = imu->angular_velocity_radps;
      m.linear_acceleration = imu->linear_acceleration_mps2;
      FLEETMAP_RETURN_IF_ERROR(sink->write(kImu, m.header.stamp_ns, encode_imu(m)));
    } else if (const auto* wheel = std::get_if<WheelSpeed>(&message)) {
      Odometry m;
      m.header = {ns(wheel->stamp_s), "odom"};
      m.child_frame_id = "base_link";
      m.linear_velocity.x() = wheel->speed_mps;
      FLEETMAP_RETURN_IF_ERROR(sink->write(kWheel, m.header.stamp_ns, encode_odometry(m)));
    } else if (const auto* fix = std::get_if<GnssFix>(&message)) {
      NavSatFix m;
      m.header = {ns(fix->stamp_s), "gnss_link"};
      m.latitude_deg = fix->lat_deg;
      m.longitude_deg = fix->lon_deg;
      m.altitude_m = fix->alt_m;
      const double var = fix->position_std_m * fix->position_std_m;
      m.position_covariance = {var, 0, 0, 0, var, 0, 0, 0, 4.0 * var};
      m.position_covariance_type = 2;  // COVARIANCE_TYPE_DIAGONAL_KNOWN
      FLEETMAP_RETURN_IF_ERROR(sink->write(kFix, m.header.stamp_ns, encode_nav_sat_fix(m)));
      if (fix->heading_valid) {
        Imu h;
        h.header = m.header;
        h.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(fix->heading_rad, Eigen::Vector3d::UnitZ()));
        h.orientation_covariance[8] = fix->heading_std_rad * fix->heading_std_rad;
        h.angular_velocity_covariance[0] = -1.0;
        h.linear_acceleration_covariance[0] = -1.0;
        FLEETMAP_RETURN_IF_ERROR(sink->write(kHeading, h.header.stamp_ns, encode_imu(h)));
      }
    } else if (const auto* scan = std::get_if<LidarScan>(&message)) {
      cloud.header.stamp_ns = ns(scan->stamp_s);
      cloud.width = static_cast<std::uint32_t>(scan->points.size());
      cloud.row_step = cloud.width * cloud.point_step;
      points.assign(static_cast<std::size_t>(cloud.row_step), '\0');
      for (std::size_t i = 0; i < scan->points.size(); ++i) {
        const LidarPoint& p = scan->points[i];
        const std::size_t o = i * cloud.point_step;
        put(points, o, &p.x_m, 4);
        put(points, o + 4, &p.y_m, 4);
        put(points, o + 8, &p.z_m, 4);
        put(points, o + 12, &p.intensity, 4);
        put(points, o + 16, &p.ring, 2);
        put(points, o + 18, &p.time_offset_s, 4);
      }
      cloud.data = points;
      FLEETMAP_RETURN_IF_ERROR(sink->write(kLidar, cloud.header.stamp_ns, encode_point_cloud2(cloud)));
      ++result.scans;
    }
  }
  FLEETMAP_RETURN_IF_ERROR(sink->close());
  result.messages = sink->messages;
  return result;
}

}  // namespace fleetmap::rosbag
