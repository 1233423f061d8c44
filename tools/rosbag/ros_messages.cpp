#include "tools/rosbag/ros_messages.hpp"

#include "tools/rosbag/cdr.hpp"

namespace fleetmap::rosbag {

namespace {

constexpr std::int64_t kNsPerS = 1000000000;

RosHeader read_header(CdrReader& r) {
  RosHeader h;
  if (r.format() == WireFormat::kRos1) r.u32();  // seq
  const std::int32_t sec = r.i32();
  const std::uint32_t nsec = r.u32();
  if (r.ok() && nsec >= kNsPerS) r.fail("header nanoseconds " + std::to_string(nsec) + " >= 1e9");
  h.stamp_ns = static_cast<std::int64_t>(sec) * kNsPerS + nsec;
  h.frame_id = r.string();
  return h;
}
void write_header(CdrWriter& w, const RosHeader& h) {
  std::int64_t sec = h.stamp_ns / kNsPerS;
  std::int64_t nsec = h.stamp_ns % kNsPerS;
  if (nsec < 0) {
    nsec += kNsPerS;
    --sec;
  }
  w.i32(static_cast<std::int32_t>(sec));
  w.u32(static_cast<std::uint32_t>(nsec));
  w.string(h.frame_id);
}

Eigen::Vector3d read_vector(CdrReader& r) {
  const double x = r.f64(), y = r.f64(), z = r.f64();
  return {x, y, z};
}
void write_vector(CdrWriter& w, const Eigen::Vector3d& v) {
  w.f64(v.x());
  w.f64(v.y());
  w.f64(v.z());
}
Eigen::Quaterniond read_quaternion(CdrReader& r) {
  const double x = r.f64(), y = r.f64(), z = r.f64(), w = r.f64();
  return Eigen::Quaterniond(w, x, y, z);
}
void write_quaternion(CdrWriter& w, const Eigen::Quaterniond& q) {
  w.f64(q.x());
  w.f64(q.y());
  w.f64(q.z());
  w.f64(q.w());
}
template <std::size_t N>
void read_doubles(CdrReader& r, std::array<double, N>& a) {
  for (double& v : a) v = r.f64();
}
template <std::size_t N>
void write_doubles(CdrWriter& w, const std::array<double, N>& a) {
  for (double v : a) w.f64(v);
}
void skip_doubles(CdrReader& r, int n) {
  for (int i = 0; i < n; ++i) r.f64();
}
void write_zeros(CdrWriter& w, int n) {
  for (int i = 0; i < n; ++i) w.f64(0.0);
}

template <typename T>
Result<T> finish(const CdrReader& r, T value, const char* type) {
  if (!r.ok()) return r.status().with_context(type);
  return value;
}

}  // namespace

std::string normalize_type_name(std::string_view type) {
  std::string t(type);
  const auto pos = t.find("/msg/");
  if (pos != std::string::npos) t.erase(pos, 4);
  return t;
}

int point_field_bytes(std::uint8_t datatype) {
  switch (static_cast<PointFieldType>(datatype)) {
    case PointFieldType::kInt8:
    case PointFieldType::kUInt8: return 1;
    case PointFieldType::kInt16:
    case PointFieldType::kUInt16: return 2;
    case PointFieldType::kInt32:
    case PointFieldType::kUInt32:
    case PointFieldType::kFloat32: return 4;
    case PointFieldType::kFloat64: return 8;
  }
  return 0;
}

Result<RosHeader> decode_header(std::string_view cdr, WireFormat format) {
  CdrReader r(cdr, format);
  RosHeader h = read_header(r);
  return finish(r, std::move(h), "std_msgs/Header");
}

Result<PointCloud2> decode_point_cloud2(std::string_view cdr, WireFormat format) {
  CdrReader r(cdr, format);
  PointCloud2 m;
  m.header = read_header(r);
  m.height = r.u32();
  m.width = r.u32();
  // A PointField is at least a 4-byte string length, offset, datatype, count.
  const std::uint32_t n_fields = r.sequence_length(13);
  for (std::uint32_t i = 0; i < n_fields && r.ok(); ++i) {
    PointField f;
    f.name = r.string();
    f.offset = r.u32();
    f.datatype = r.u8();
    f.count = r.u32();
    m.fields.push_back(std::move(f));
  }
  m.is_bigendian = r.boolean();
  m.point_step = r.u32();
  m.row_step = r.u32();
  m.data = r.byte_sequence();
  m.is_dense = r.boolean();
  return finish(r, std::move(m), "sensor_msgs/PointCloud2");
}

std::string encode_point_cloud2(const PointCloud2& m) {
  CdrWriter w;
  write_header(w, m.header);
  w.u32(m.height);
  w.u32(m.width);
  w.u32(static_cast<std::uint32_t>(m.fields.size()));
  for (const auto& f : m.fields) {
    w.string(f.name);
    w.u32(f.offset);
    w.u8(f.datatype);
    w.u32(f.count);
  }
  w.boolean(m.is_bigendian);
  w.u32(m.point_step);
  w.u32(m.row_step);
  w.byte_sequence(m.data);
  w.boolean(m.is_dense);
  return w.take();
}

Result<Imu> decode_imu(std::string_view cdr, WireFormat format) {
  CdrReader r(cdr, format);
  Imu m;
  m.header = read_header(r);
  m.orientation = read_quaternion(r);
  read_doubles(r, m.orientation_covariance);
  m.angular_velocity = read_vector(r);
  read_doubles(r, m.angular_velocity_covariance);
  m.linear_acceleration = read_vector(r);
  read_doubles(r, m.linear_acceleration_covariance);
  return finish(r, std::move(m), "sensor_msgs/Imu");
}

std::string encode_imu(const Imu& m) {
  CdrWriter w;
  write_header(w, m.header);
  write_quaternion(w, m.orientation);
  write_doubles(w, m.orientation_covariance);
  write_vector(w, m.angular_velocity);
  write_doubles(w, m.angular_velocity_covariance);
  write_vector(w, m.linear_acceleration);
  write_doubles(w, m.linear_acceleration_covariance);
  return w.take();
}

Result<NavSatFix> decode_nav_sat_fix(std::string_view cdr, WireFormat format) {
  CdrReader r(cdr, format);
  NavSatFix m;
  m.header = read_header(r);
  m.status = r.i8();
  m.service = r.u16();
  m.latitude_deg = r.f64();
  m.longitude_deg = r.f64();
  m.altitude_m = r.f64();
  read_doubles(r, m.position_covariance);
  m.position_covariance_type = r.u8();
  return finish(r, std::move(m), "sensor_msgs/NavSatFix");
}

std::string encode_nav_sat_fix(const NavSatFix& m) {
  CdrWriter w;
  write_header(w, m.header);
  w.i8(m.status);
  w.u16(m.service);
  w.f64(m.latitude_deg);
  w.f64(m.longitude_deg);
  w.f64(m.altitude_m);
  write_doubles(w, m.position_covariance);
  w.u8(m.position_covariance_type);
  return w.take();
}

Result<Odometry> decode_odometry(std::string_view cdr, WireFormat format) {
  CdrReader r(cdr, format);
  Odometry m;
  m.header = read_header(r);
  m.child_frame_id = r.string();
  m.position = read_vector(r);
  m.orientation = read_quaternion(r);
  skip_doubles(r, 36);
  m.linear_velocity = read_vector(r);
  m.angular_velocity = read_vector(r);
  skip_doubles(r, 36);
  return finish(r, std::move(m), "nav_msgs/Odometry");
}

std::string encode_odometry(const Odometry& m) {
  CdrWriter w;
  write_header(w, m.header);
  w.string(m.child_frame_id);
  write_vector(w, m.position);
  write_quaternion(w, m.orientation);
  write_zeros(w, 36);
  write_vector(w, m.linear_velocity);
  write_vector(w, m.angular_velocity);
  write_zeros(w, 36);
  return w.take();
}

Result<TwistStamped> decode_twist_stamped(std::string_view cdr, WireFormat format) {
  CdrReader r(cdr, format);
  TwistStamped m;
  m.header = read_header(r);
  m.linear_velocity = read_vector(r);
  m.angular_velocity = read_vector(r);
  return finish(r, std::move(m), "geometry_msgs/TwistStamped");
}

std::string encode_twist_stamped(const TwistStamped& m) {
  CdrWriter w;
  write_header(w, m.header);
  write_vector(w, m.linear_velocity);
  write_vector(w, m.angular_velocity);
  return w.take();
}

Result<QuaternionStamped> decode_quaternion_stamped(std::string_view cdr, WireFormat format) {
  CdrReader r(cdr, format);
  QuaternionStamped m;
  m.header = read_header(r);
  m.orientation = read_quaternion(r);
  return finish(r, std::move(m), "geometry_msgs/QuaternionStamped");
}

std::string encode_quaternion_stamped(const QuaternionStamped& m) {
  CdrWriter w;
  write_header(w, m.header);
  write_quaternion(w, m.orientation);
  return w.take();
}

Result<std::vector<Transform>> decode_tf_message(std::string_view cdr, WireFormat format) {
  CdrReader r(cdr, format);
  std::vector<Transform> out;
  // Header (8 + 4) + child string length (4) + 7 doubles.
  const std::uint32_t n = r.sequence_length(16 + 56);
  for (std::uint32_t i = 0; i < n && r.ok(); ++i) {
    Transform t;
    t.header = read_header(r);
    t.child_frame_id = r.string();
    t.translation = read_vector(r);
    t.rotation = read_quaternion(r);
    out.push_back(std::move(t));
  }
  return finish(r, std::move(out), "tf2_msgs/TFMessage");
}

std::string encode_tf_message(const std::vector<Transform>& m) {
  CdrWriter w;
  w.u32(static_cast<std::uint32_t>(m.size()));
  for (const auto& t : m) {
    write_header(w, t.header);
    w.string(t.child_frame_id);
    write_vector(w, t.translation);
    write_quaternion(w, t.rotation);
  }
  return w.take();
}

std::string message_definition(std::string_view type) {
  const std::string header = "std_msgs/Header header\n";
  if (type == "sensor_msgs/PointCloud2") {
    return header +
           "uint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\n"
           "uint32 row_step\nuint8[] data\nbool is_dense\n";
  }
  if (type == "sensor_msgs/Imu") {
    return header +
           "geometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
           "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
           "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n";
  }
  if (type == "sensor_msgs/NavSatFix") {
    return header +
           "NavSatStatus status\nfloat64 latitude\nfloat64 longitude\nfloat64 altitude\n"
           "float64[9] position_covariance\nuint8 position_covariance_type\n";
  }
  if (type == "nav_msgs/Odometry") {
    return header +
           "string child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n";
  }
  if (type == "geometry_msgs/TwistStamped") return header + "Twist twist\n";
  if (type == "geometry_msgs/QuaternionStamped") return header + "Quaternion quaternion\n";
  if (type == "tf2_msgs/TFMessage") return "geometry_msgs/TransformStamped[] transforms\n";
  return {};
}

}  // namespace fleetmap::rosbag
