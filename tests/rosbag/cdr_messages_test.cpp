// CDR (XCDR1 little-endian) and the ROS 2 messages on it: a layout checked
// byte by byte against the alignment rules, round trips of every message
// type, and messages cut short or with lengths beyond their bytes.
#include <gtest/gtest.h>

#include <cstring>

#include "tools/rosbag/cdr.hpp"
#include "tools/rosbag/ros_messages.hpp"

namespace fleetmap::rosbag {
namespace {

TEST(Cdr, LayoutFollowsTheAlignmentRules) {
  TwistStamped m;
  m.header = {1000000002, "a"};  // sec 1, nanosec 2
  m.linear_velocity = {1.5, 0, 0};
  const std::string b = encode_twist_stamped(m);
  // header(4) | sec u32 | nsec u32 | len u32 = 2 | 'a' NUL | 2 pad (to 8 after the header) | 6 doubles
  ASSERT_EQ(b.size(), 4u + 4 + 4 + 4 + 2 + 2 + 48);
  EXPECT_EQ(std::string(b.data(), 4), std::string("\x00\x01\x00\x00", 4));
  EXPECT_EQ(static_cast<unsigned char>(b[4]), 1);
  EXPECT_EQ(static_cast<unsigned char>(b[8]), 2);
  EXPECT_EQ(static_cast<unsigned char>(b[12]), 2);
  EXPECT_EQ(b[16], 'a');
  EXPECT_EQ(b[17], '\0');
  double x;
  std::memcpy(&x, b.data() + 20, 8);  // offset 16 after the header: a multiple of 8
  EXPECT_EQ(x, 1.5);
  auto back = decode_twist_stamped(b);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->header.stamp_ns, 1000000002);
  EXPECT_EQ(back->header.frame_id, "a");
  EXPECT_EQ(back->linear_velocity.x(), 1.5);
}

TEST(Cdr, EveryMessageTypeRoundTrips) {
  Imu imu;
  imu.header = {123456789012345, "imu_link"};
  imu.angular_velocity = {0.1, -0.2, 0.3};
  imu.linear_acceleration = {0.0, 0.5, 9.81};
  imu.orientation_covariance[8] = 0.25;
  auto imu2 = decode_imu(encode_imu(imu));
  ASSERT_TRUE(imu2.ok()) << imu2.status();
  EXPECT_EQ(imu2->header.stamp_ns, imu.header.stamp_ns);
  EXPECT_EQ(imu2->angular_velocity, imu.angular_velocity);
  EXPECT_EQ(imu2->linear_acceleration, imu.linear_acceleration);
  EXPECT_EQ(imu2->orientation_covariance[8], 0.25);

  NavSatFix fix;
  fix.header = {5, "gnss"};
  fix.status = -1;
  fix.latitude_deg = 39.79;
  fix.longitude_deg = 116.5;
  fix.altitude_m = 30;
  fix.position_covariance[0] = 4;
  fix.position_covariance_type = 2;
  auto fix2 = decode_nav_sat_fix(encode_nav_sat_fix(fix));
  ASSERT_TRUE(fix2.ok()) << fix2.status();
  EXPECT_EQ(fix2->status, -1);
  EXPECT_EQ(fix2->latitude_deg, 39.79);
  EXPECT_EQ(fix2->position_covariance[0], 4);
  EXPECT_EQ(fix2->position_covariance_type, 2);

  Odometry odo;
  odo.header = {7, "odom"};
  odo.child_frame_id = "base_link";
  odo.linear_velocity = {2.5, 0, 0};
  auto odo2 = decode_odometry(encode_odometry(odo));
  ASSERT_TRUE(odo2.ok()) << odo2.status();
  EXPECT_EQ(odo2->child_frame_id, "base_link");
  EXPECT_EQ(odo2->linear_velocity.x(), 2.5);

  QuaternionStamped q;
  q.header = {9, "h"};
  q.orientation = Eigen::Quaterniond(0.5, 0.5, 0.5, 0.5);
  auto q2 = decode_quaternion_stamped(encode_quaternion_stamped(q));
  ASSERT_TRUE(q2.ok());
  EXPECT_EQ(q2->orientation.coeffs(), q.orientation.coeffs());

  Transform t;
  t.header = {0, "base_link"};
  t.child_frame_id = "lidar_link";
  t.translation = {0.25, 0, 1.05};
  auto tf = decode_tf_message(encode_tf_message({t, t}));
  ASSERT_TRUE(tf.ok()) << tf.status();
  ASSERT_EQ(tf->size(), 2u);
  EXPECT_EQ((*tf)[1].child_frame_id, "lidar_link");
  EXPECT_EQ((*tf)[1].translation, t.translation);

  PointCloud2 cloud;
  cloud.header = {11, "lidar"};
  cloud.height = 1;
  cloud.width = 2;
  cloud.point_step = 4;
  cloud.row_step = 8;
  cloud.fields = {{"x", 0, 7, 1}};
  const std::string data("\x01\x02\x03\x04\x05\x06\x07\x08", 8);
  cloud.data = data;
  const std::string bytes = encode_point_cloud2(cloud);
  auto cloud2 = decode_point_cloud2(bytes);
  ASSERT_TRUE(cloud2.ok()) << cloud2.status();
  EXPECT_EQ(cloud2->width, 2u);
  ASSERT_EQ(cloud2->fields.size(), 1u);
  EXPECT_EQ(cloud2->fields[0].name, "x");
  EXPECT_EQ(cloud2->data, data);
}

TEST(Cdr, EveryTruncationOfAMessageIsAnErrorNotACrash) {
  Imu imu;
  imu.header = {1, "imu_link"};
  const std::string full = encode_imu(imu);
  for (std::size_t n = 0; n < full.size(); ++n) {
    const auto r = decode_imu(std::string_view(full.data(), n));
    ASSERT_FALSE(r.ok()) << "decoded from " << n << " of " << full.size() << " bytes";
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  }
  EXPECT_TRUE(decode_imu(full).ok());
}

TEST(Cdr, LengthsBeyondTheMessageAreRefused) {
  CdrWriter w;
  w.u32(0xFFFFFFF0u);  // a TFMessage claiming 4 billion transforms
  const auto r = decode_tf_message(w.bytes());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("exceeds"), std::string::npos) << r.status();

  CdrWriter s;
  s.i32(0);
  s.u32(0);
  s.u32(1000);  // frame_id of 1000 bytes, none follow
  EXPECT_FALSE(decode_header(s.bytes()).ok());

  std::string big_endian = encode_twist_stamped({});
  big_endian[1] = 0x00;
  const auto be = decode_twist_stamped(big_endian);
  ASSERT_FALSE(be.ok());
  EXPECT_NE(be.status().message().find("big-endian"), std::string::npos);
}

TEST(Cdr, NormalizesRos1AndRos2TypeNames) {
  EXPECT_EQ(normalize_type_name("sensor_msgs/msg/PointCloud2"), "sensor_msgs/PointCloud2");
  EXPECT_EQ(normalize_type_name("sensor_msgs/PointCloud2"), "sensor_msgs/PointCloud2");
}

}  // namespace
}  // namespace fleetmap::rosbag
