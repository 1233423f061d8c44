// The ROS messages the bag importer reads, decoded from CDR (cdr.hpp; or
// ROS 1's serialization, WireFormat::kRos1) with
// the field order of their .msg definitions (common_interfaces: sensor_msgs,
// nav_msgs, geometry_msgs; geometry2: tf2_msgs), and encoded back for tests
// and the exporter. Decoders return kInvalidArgument naming the byte offset
// for a message that is too short or whose lengths do not fit.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "storage/status.hpp"
#include "tools/rosbag/cdr.hpp"

namespace fleetmap::rosbag {

// "sensor_msgs/msg/Imu" (ROS 2) and "sensor_msgs/Imu" (ROS 1) name the same type.
std::string normalize_type_name(std::string_view type);

// std_msgs/Header: builtin_interfaces/Time (int32 sec, uint32 nanosec) + frame_id.
struct RosHeader {
  std::int64_t stamp_ns = 0;
  std::string frame_id;
};

// sensor_msgs/PointField datatypes.
enum class PointFieldType : std::uint8_t {
  kInt8 = 1,
  kUInt8 = 2,
  kInt16 = 3,
  kUInt16 = 4,
  kInt32 = 5,
  kUInt32 = 6,
  kFloat32 = 7,
  kFloat64 = 8,
};
int point_field_bytes(std::uint8_t datatype);  // 0 for an unknown datatype

struct PointField {
  std::string name;
  std::uint32_t offset = 0;
  std::uint8_t datatype = 0;
  std::uint32_t count = 1;
};

// sensor_msgs/PointCloud2. `data` is a view into the message bytes.
struct PointCloud2 {
  RosHeader header;
  std::uint32_t height = 0, width = 0;
  std::vector<PointField> fields;
  bool is_bigendian = false;
  std::uint32_t point_step = 0, row_step = 0;
  std::string_view data;
  bool is_dense = false;
};

struct Imu {  // sensor_msgs/Imu
  RosHeader header;
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();
  std::array<double, 9> orientation_covariance{};
  Eigen::Vector3d angular_velocity = Eigen::Vector3d::Zero();
  std::array<double, 9> angular_velocity_covariance{};
  Eigen::Vector3d linear_acceleration = Eigen::Vector3d::Zero();
  std::array<double, 9> linear_acceleration_covariance{};
};

struct NavSatFix {  // sensor_msgs/NavSatFix
  RosHeader header;
  std::int8_t status = 0;  // -1 no fix, 0 fix, 1 SBAS, 2 GBAS
  std::uint16_t service = 1;
  double latitude_deg = 0.0, longitude_deg = 0.0, altitude_m = 0.0;
  std::array<double, 9> position_covariance{};  // ENU, m^2, row-major
  std::uint8_t position_covariance_type = 0;    // 0 unknown .. 3 known
};

// nav_msgs/Odometry (pose and twist with covariance) and
// geometry_msgs/TwistStamped both carry a twist: the importer reads its
// forward speed.
struct Odometry {
  RosHeader header;
  std::string child_frame_id;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d linear_velocity = Eigen::Vector3d::Zero();
  Eigen::Vector3d angular_velocity = Eigen::Vector3d::Zero();
};
struct TwistStamped {
  RosHeader header;
  Eigen::Vector3d linear_velocity = Eigen::Vector3d::Zero();
  Eigen::Vector3d angular_velocity = Eigen::Vector3d::Zero();
};

struct QuaternionStamped {  // geometry_msgs/QuaternionStamped
  RosHeader header;
  Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();
};

// geometry_msgs/TransformStamped, one entry of tf2_msgs/TFMessage:
// p_parent = rotation * p_child + translation.
struct Transform {
  RosHeader header;  // frame_id = the parent frame
  std::string child_frame_id;
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
};

// The std_msgs/Header that starts every stamped message.
Result<RosHeader> decode_header(std::string_view cdr, WireFormat format = WireFormat::kCdr);
Result<PointCloud2> decode_point_cloud2(std::string_view cdr, WireFormat format = WireFormat::kCdr);
Result<Imu> decode_imu(std::string_view cdr, WireFormat format = WireFormat::kCdr);
Result<NavSatFix> decode_nav_sat_fix(std::string_view cdr, WireFormat format = WireFormat::kCdr);
Result<Odometry> decode_odometry(std::string_view cdr, WireFormat format = WireFormat::kCdr);
Result<TwistStamped> decode_twist_stamped(std::string_view cdr, WireFormat format = WireFormat::kCdr);
Result<QuaternionStamped> decode_quaternion_stamped(std::string_view cdr, WireFormat format = WireFormat::kCdr);
Result<std::vector<Transform>> decode_tf_message(std::string_view cdr, WireFormat format = WireFormat::kCdr);

std::string encode_point_cloud2(const PointCloud2& m);
std::string encode_imu(const Imu& m);
std::string encode_nav_sat_fix(const NavSatFix& m);
std::string encode_odometry(const Odometry& m);
std::string encode_twist_stamped(const TwistStamped& m);
std::string encode_quaternion_stamped(const QuaternionStamped& m);
std::string encode_tf_message(const std::vector<Transform>& m);

// The .msg text of each type (ROS 2 "ros2msg" schema encoding), for the
// schema records of the bags the exporter writes.
std::string message_definition(std::string_view normalized_type);

}  // namespace fleetmap::rosbag
