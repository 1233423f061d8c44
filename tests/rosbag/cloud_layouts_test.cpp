// The point layouts real drivers publish, imported from small MCAP bags made
// here: Ouster (`t` in ns, rings numbered from the top beam), Velodyne with
// the stamp at the sweep's end (negative `time`), a cloud without per-point
// time (times from the azimuth, said in the metadata) and one without rings
// (refused unless --ring-elevations gives the beams).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>

#include "tools/dataset/dataset_reader.hpp"
#include "tools/rosbag/mcap_writer.hpp"
#include "tools/rosbag/ros_messages.hpp"
#include "tools/rosbag/rosbag_import.hpp"

namespace fleetmap::rosbag {
namespace {

namespace fs = std::filesystem;

constexpr double kPi = 3.14159265358979323846;
constexpr std::int64_t kStartNs = 1700000000LL * 1000000000LL;

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / ("cloud_layouts_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  fs::remove_all(dir / name);
  return dir / name;
}

enum class Layout { kOuster, kVelodyneEndStamp, kNoTime, kNoRing };

// 4 beams at -3, -1, +1, +3 deg, 90 azimuth steps turning clockwise, 10 m away.
std::string cloud_message(Layout layout, std::int64_t stamp_ns) {
  PointCloud2 c;
  c.header = {stamp_ns, "os_lidar"};
  c.height = 1;
  const auto f32 = static_cast<std::uint8_t>(PointFieldType::kFloat32);
  const auto u16 = static_cast<std::uint8_t>(PointFieldType::kUInt16);
  const auto u32 = static_cast<std::uint8_t>(PointFieldType::kUInt32);
  c.fields = {{"x", 0, f32, 1}, {"y", 4, f32, 1}, {"z", 8, f32, 1}, {"intensity", 12, f32, 1}};
  c.point_step = 24;
  if (layout != Layout::kNoRing) c.fields.push_back({"ring", 16, u16, 1});
  if (layout == Layout::kOuster) c.fields.push_back({"t", 20, u32, 1});
  if (layout == Layout::kVelodyneEndStamp) c.fields.push_back({"time", 20, f32, 1});
  const double elevations[4] = {-3, -1, 1, 3};
  std::string data;
  for (int step = 0; step < 90; ++step) {
    const double azimuth = -2.0 * kPi * step / 90.0;  // clockwise
    for (int beam = 0; beam < 4; ++beam) {
      const double el = elevations[beam] * kPi / 180.0;
      const float x = static_cast<float>(10.0 * std::cos(el) * std::cos(azimuth));
      const float y = static_cast<float>(10.0 * std::cos(el) * std::sin(azimuth));
      const float z = static_cast<float>(10.0 * std::sin(el));
      const float intensity = 50.0f;
      // Ouster numbers its rows from the top beam.
      const auto ring = static_cast<std::uint16_t>(layout == Layout::kOuster ? 3 - beam : beam);
      char point[24] = {};
      std::memcpy(point, &x, 4);
      std::memcpy(point + 4, &y, 4);
      std::memcpy(point + 8, &z, 4);
      std::memcpy(point + 12, &intensity, 4);
      std::memcpy(point + 16, &ring, 2);
      if (layout == Layout::kOuster) {
        const auto t = static_cast<std::uint32_t>(step * 1000000);  // 1 ms per column
        std::memcpy(point + 20, &t, 4);
      } else if (layout == Layout::kVelodyneEndStamp) {
        const float t = static_cast<float>((step - 89) * 0.001);  // stamped at the last column
        std::memcpy(point + 20, &t, 4);
      }
      data.append(point, 24);
    }
  }
  c.width = 360;
  c.row_step = c.width * c.point_step;
  c.data = data;
  return encode_point_cloud2(c);
}

fs::path write_bag(const std::string& name, Layout layout, int clouds = 5) {
  const fs::path p = scratch(name);
  auto w = McapWriter::open(p.string());
  EXPECT_TRUE(w.ok()) << w.status();
  const auto ch = w->add_channel(w->add_schema("sensor_msgs/msg/PointCloud2", "ros2msg", ""), "/os/points", "cdr");
  for (int i = 0; i < clouds; ++i) {
    const std::int64_t t = kStartNs + 250000000LL + i * 100000000LL;
    EXPECT_TRUE(w->write_message(ch, static_cast<std::uint64_t>(t), 0, cloud_message(layout, t)).ok());
  }
  EXPECT_TRUE(w->close().ok());
  return p;
}

TEST(CloudLayouts, OusterRingsAreRenumberedFromTheLowestBeamAndTimesReadInNanoseconds) {
  const fs::path out = scratch("ouster_out");
  RosbagImportOptions o;
  o.origin = GeoOrigin{48.0, 11.0, 500.0};
  const auto r = import_rosbag(write_bag("ouster.mcap", Layout::kOuster).string(), out.string(), o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->scans, 5u);
  EXPECT_EQ(r->dropped_points, 0u);
  auto ds = dataset::DatasetReader::open(out.string());
  ASSERT_TRUE(ds.ok()) << ds.status();
  EXPECT_EQ(ds->metadata().lidar.elevations_deg, (std::vector<double>{-3, -1, 1, 3}));
  EXPECT_DOUBLE_EQ(ds->metadata().start_unix_s, 1700000000.0);
  EXPECT_NEAR(ds->metadata().lidar.sweep_period_s, 0.1, 1e-12);
  auto scan = ds->scans().read(0);
  ASSERT_TRUE(scan.ok());
  EXPECT_NEAR(scan->stamp_s, 0.25, 1e-9);
  for (const LidarPoint& p : scan->points) {
    const double el = std::atan2(double{p.z_m}, std::hypot(double{p.x_m}, double{p.y_m})) * 180.0 / kPi;
    ASSERT_NEAR(el, ds->metadata().lidar.elevations_deg[p.ring], 0.01) << "ring " << p.ring;
    ASSERT_LE(p.time_offset_s, 0.0891f);
  }
  float max_t = 0;
  for (const LidarPoint& p : scan->points) max_t = std::max(max_t, p.time_offset_s);
  EXPECT_NEAR(max_t, 0.089, 1e-5);
  EXPECT_EQ(r->inspection.point_time, "field t");
}

TEST(CloudLayouts, AVelodyneSweepStampedAtItsEndIsRestampedAtItsFirstPoint) {
  const fs::path out = scratch("velodyne_out");
  const auto r = import_rosbag(write_bag("velodyne.mcap", Layout::kVelodyneEndStamp).string(), out.string());
  ASSERT_TRUE(r.ok()) << r.status();
  auto ds = dataset::DatasetReader::open(out.string());
  ASSERT_TRUE(ds.ok()) << ds.status();
  auto scan = ds->scans().read(0);
  ASSERT_TRUE(scan.ok());
  EXPECT_NEAR(scan->stamp_s, 0.25 - 0.089, 1e-6);
  float min_t = 1, max_t = 0;
  for (const LidarPoint& p : scan->points) {
    min_t = std::min(min_t, p.time_offset_s);
    max_t = std::max(max_t, p.time_offset_s);
  }
  EXPECT_NEAR(min_t, 0.0, 1e-6);
  EXPECT_NEAR(max_t, 0.089, 1e-5);
}

TEST(CloudLayouts, WithoutPerPointTimeTimesComeFromTheAzimuthAndTheMetadataSaysSo) {
  const fs::path out = scratch("notime_out");
  const auto r = import_rosbag(write_bag("notime.mcap", Layout::kNoTime).string(), out.string());
  ASSERT_TRUE(r.ok()) << r.status();
  auto ds = dataset::DatasetReader::open(out.string());
  ASSERT_TRUE(ds.ok()) << ds.status();
  EXPECT_NE(ds->metadata().description.find("point times derived from the azimuth"), std::string::npos)
      << ds->metadata().description;
  auto scan = ds->scans().read(0);
  ASSERT_TRUE(scan.ok());
  // Column k of 90 was measured k/90 of a turn (0.1 s) after the first.
  for (const LidarPoint& p : scan->points) {
    double az = -std::atan2(p.y_m, p.x_m);
    if (az < -1e-6) az += 2 * kPi;
    ASSERT_NEAR(p.time_offset_s, az / (2 * kPi) * 0.1, 2e-5);
  }
}

TEST(CloudLayouts, WithoutRingsTheBeamsMustBeGiven) {
  const fs::path bag = write_bag("noring.mcap", Layout::kNoRing);
  const fs::path out = scratch("noring_out");
  auto r = import_rosbag(bag.string(), out.string());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("--ring-elevations"), std::string::npos) << r.status();
  EXPECT_FALSE(fs::exists(out));
  RosbagImportOptions o;
  o.ring_elevations_deg = {-3, -1, 1, 3};
  r = import_rosbag(bag.string(), out.string(), o);
  ASSERT_TRUE(r.ok()) << r.status();
  auto ds = dataset::DatasetReader::open(out.string());
  ASSERT_TRUE(ds.ok());
  auto scan = ds->scans().read(0);
  ASSERT_TRUE(scan.ok());
  std::vector<int> per_ring(4, 0);
  for (const LidarPoint& p : scan->points) ++per_ring[p.ring];
  EXPECT_EQ(per_ring, (std::vector<int>{90, 90, 90, 90}));
}

TEST(CloudLayouts, AChosenLidarTopicWithoutMessagesIsAnError) {
  RosbagImportOptions o;
  o.lidar_topic = "/os/points";
  const fs::path out = scratch("empty_out");
  const auto r = import_rosbag(write_bag("empty.mcap", Layout::kOuster, 0).string(), out.string(), o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("has no messages"), std::string::npos) << r.status();
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace fleetmap::rosbag
