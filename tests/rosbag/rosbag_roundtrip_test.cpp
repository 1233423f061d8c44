// A simulated run written as ROS 2 bags (MCAP with zstd, lz4 or no
// compression, rosbag2 SQLite, a rosbag2 directory) and imported back: the
// sensor files come back byte for byte, the sweeps point for point, and
// `fleetmap localize` gives the same trajectory (within 1 mm) on the
// original and the imported dataset. Then bad bags: no usable topic, a
// missing sensor, truncation, a corrupt chunk, each leaving nothing at OUT.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#ifdef FLEETMAP_HAVE_ROS1
#include <nav_msgs/Odometry.h>
#include <rosbag/bag.h>
#include <sensor_msgs/Imu.h>
#include <sensor_msgs/NavSatFix.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2_msgs/TFMessage.h>
#endif

#include "localizer/trajectory_io.hpp"
#include "tests/rosbag/bag_test_files.hpp"
#include "tests/sim/cli_test_run.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/rosbag/mcap_format.hpp"
#include "tools/rosbag/mcap_writer.hpp"
#include "tools/rosbag/ros_messages.hpp"
#include "tools/rosbag/rosbag_export.hpp"
#include "tools/rosbag/rosbag_import.hpp"

namespace fleetmap::rosbag {
namespace {

namespace fs = std::filesystem;
using sim::testing::read_text;
using sim::testing::run_command;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";
const fs::path kRoot = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "rosbag";

// This process's scratch folder: ctest runs each test in its own process,
// possibly in parallel.
// Removed when the process ends: the bags of a run are ~100 MB each.
struct ScratchDir {
  fs::path path = kRoot / ("p" + std::to_string(::getpid()));
  ScratchDir() {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};
const fs::path& scratch() {
  static const ScratchDir dir;
  return dir.path;
}

// One simulated run shared by the tests (simulating is the slow part): made
// by the first process that needs it, under a temporary name renamed into
// place, so concurrent processes never see half of it. The simulation is
// deterministic, so whichever process wins, the run is the same.
const fs::path& simulated_run() {
  static const fs::path dir = [] {
    // Keyed by this test binary's build: a changed simulator rebuilds it,
    // so a run cached by an older build is never compared with new code.
    const auto built = fs::last_write_time(fs::canonical("/proc/self/exe")).time_since_epoch().count();
    const fs::path d = kRoot / ("sim-" + std::to_string(built));
    if (fs::exists(d / "metadata.json")) return d;
    const fs::path tmp = scratch() / "sim";
    auto s = sim::testing::short_cli_run(tmp.string());
    s.trajectory.duration_s = 20.0;
    const auto r = sim::run_simulation(s);
    EXPECT_TRUE(r.ok()) << r.status();
    std::error_code ec;
    fs::rename(tmp, d, ec);  // fails when another process was first: use its run
    return d;
  }();
  return dir;
}

RosbagImportOptions import_options_for(const dataset::DatasetMetadata& md) {
  RosbagImportOptions o;
  o.origin = md.origin;
  o.noise = md.noise;
  o.max_range_m = md.lidar.max_range_m;
  o.min_range_m = md.lidar.min_range_m;
  return o;
}

void expect_same_dataset(const fs::path& original, const fs::path& imported) {
  for (const char* f : {"imu.csv", "gnss.csv", "wheel.csv"}) {
    EXPECT_EQ(read_text(original / f), read_text(imported / f)) << f << " differs";
  }
  auto a = dataset::DatasetReader::open(original.string());
  auto b = dataset::DatasetReader::open(imported.string());
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->metadata().lidar.elevations_deg, a->metadata().lidar.elevations_deg);
  EXPECT_NEAR(b->metadata().lidar.sweep_period_s, a->metadata().lidar.sweep_period_s, 1e-12);
  EXPECT_TRUE(b->metadata().lidar_to_base.translation_m.isApprox(a->metadata().lidar_to_base.translation_m));
  EXPECT_TRUE(b->metadata().imu_to_base.rotation.isApprox(a->metadata().imu_to_base.rotation));
  EXPECT_DOUBLE_EQ(b->metadata().start_unix_s, a->metadata().start_unix_s);
  ASSERT_EQ(b->scans().size(), a->scans().size());
  for (std::size_t i = 0; i < a->scans().size(); ++i) {
    auto sa = a->scans().read(i);
    auto sb = b->scans().read(i);
    ASSERT_TRUE(sa.ok() && sb.ok());
    ASSERT_EQ(sb->stamp_s, sa->stamp_s) << "scan " << i;  // the simulator's stamps are whole nanoseconds
    ASSERT_EQ(sb->points.size(), sa->points.size()) << "scan " << i;
    for (std::size_t k = 0; k < sa->points.size(); ++k) {
      const LidarPoint& p = sa->points[k];
      const LidarPoint& q = sb->points[k];
      ASSERT_EQ(p.ring, q.ring) << "scan " << i << " point " << k;
      ASSERT_NEAR(p.x_m, q.x_m, 1e-3);
      ASSERT_NEAR(p.y_m, q.y_m, 1e-3);
      ASSERT_NEAR(p.z_m, q.z_m, 1e-3);
      ASSERT_NEAR(p.time_offset_s, q.time_offset_s, 1e-5);
      ASSERT_NEAR(p.intensity, q.intensity, 1.01f);
    }
  }
}

struct BagCase {
  std::string name;
  std::string file;  // bag file name
  std::string compression;
};

void PrintTo(const BagCase& c, std::ostream* os) { *os << c.file; }

class RosbagRoundTrip : public ::testing::TestWithParam<BagCase> {};

TEST_P(RosbagRoundTrip, ImportGivesBackTheDataset) {
  const fs::path& sim = simulated_run();
  const auto original = dataset::DatasetReader::open(sim.string());
  ASSERT_TRUE(original.ok()) << original.status();
  const fs::path bag = scratch() / GetParam().file;
  RosbagExportOptions eo;
  eo.mcap.compression = GetParam().compression;
  eo.mcap.chunk_bytes = 1 << 20;
  const auto exported = export_dataset_to_bag(sim.string(), bag.string(), eo);
  ASSERT_TRUE(exported.ok()) << exported.status();
  EXPECT_EQ(exported->scans, original->scans().size());

  const fs::path out = scratch() / ("imported_" + GetParam().name);
  fs::remove_all(out);
  const auto r = import_rosbag(bag.string(), out.string(), import_options_for(original->metadata()));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->inspection.lidar_topic, "/lidar/points");
  EXPECT_EQ(r->inspection.imu_topic, "/imu/data");
  EXPECT_EQ(r->inspection.heading_topic, "/gnss/heading");
  EXPECT_EQ(r->inspection.wheel_topic, "/wheel/odometry");
  EXPECT_EQ(r->out_of_order, 0u);
  EXPECT_EQ(r->dropped_points, 0u);
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
  expect_same_dataset(sim, out);
}

INSTANTIATE_TEST_SUITE_P(Storages, RosbagRoundTrip,
                         ::testing::Values(BagCase{"mcap_zstd", "run_zstd.mcap", "zstd"},
                                           BagCase{"mcap_lz4", "run_lz4.mcap", "lz4"},
                                           BagCase{"mcap_plain", "run_plain.mcap", ""}, BagCase{"db3", "run.db3", ""}),
                         [](const auto& test) { return test.param.name; });

// The command line end to end: the simulated run exported into a rosbag2
// directory, inspected and imported (A); A exported as .db3 and imported
// again (B). B's sensor files are A's byte for byte, and `fleetmap localize`
// on the simulated run's map gives every estimate of the simulated run
// itself again on A, at the same stamp and within 1 mm.
TEST(RosbagCli, ARoundTripOfAnImportIsByteIdenticalAndLocalizesTheSame) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path& sim = simulated_run();
  const auto original = dataset::DatasetReader::open(sim.string());
  ASSERT_TRUE(original.ok());
  const fs::path bag_dir = scratch() / "rosbag2_dir";
  fs::create_directories(bag_dir);
  const std::string fm = kFleetmap.string();
  ASSERT_EQ(run_command(fm + " dataset export-rosbag " + sim.string() + " --out " + (bag_dir / "run_0.mcap").string() +
                        " > /dev/null"),
            0);
  std::ofstream(bag_dir / "metadata.yaml") << "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n"
                                              "  relative_file_paths:\n    - run_0.mcap\n  duration:\n";
  const fs::path inspect = scratch() / "inspect.json";
  ASSERT_EQ(run_command(fm + " dataset inspect-bag " + bag_dir.string() + " --json > " + inspect.string()), 0);
  const std::string inspected = read_text(inspect);
  EXPECT_NE(inspected.find("\"lidar\": \"/lidar/points\""), std::string::npos) << inspected;
  EXPECT_NE(inspected.find("sensor_msgs/PointCloud2"), std::string::npos);

  const auto& origin = original->metadata().origin;
  char origin_text[128];
  std::snprintf(origin_text, sizeof origin_text, "%.10f,%.10f,%.6f", origin.lat_deg, origin.lon_deg, origin.alt_m);
  const std::string import_flags =
      std::string(" --origin ") + origin_text + " --noise " + (sim / "metadata.json").string();
  const fs::path a = scratch() / "cli_a", b = scratch() / "cli_b";
  fs::remove_all(a);
  fs::remove_all(b);
  ASSERT_EQ(run_command(fm + " dataset import-rosbag " + bag_dir.string() + " --out " + a.string() + import_flags +
                        " > /dev/null"),
            0);
  ASSERT_EQ(run_command(fm + " dataset info " + a.string() + " > /dev/null"), 0);
  const fs::path db3 = scratch() / "cli_a.db3";
  ASSERT_EQ(run_command(fm + " dataset export-rosbag " + a.string() + " --out " + db3.string() + " > /dev/null"), 0);
  ASSERT_EQ(run_command(fm + " dataset import-rosbag " + db3.string() + " --out " + b.string() + import_flags +
                        " > /dev/null"),
            0);
  for (const char* f : {"imu.csv", "gnss.csv", "wheel.csv", "scans.bin", "scans.idx"}) {
    EXPECT_TRUE(read_text(a / f) == read_text(b / f)) << f << " differs after a second round trip";
  }

  const std::string db = (scratch() / "map.db").string();
  fs::remove(db);
  ASSERT_EQ(run_command(fm + " import --dataset " + sim.string() + " --db " + db + " > /dev/null"), 0);
  const fs::path ta_path = scratch() / "cli_sim.csv", tb_path = scratch() / "cli_a.csv";
  for (const auto& [dir, out] : {std::pair{sim, ta_path}, std::pair{a, tb_path}}) {
    ASSERT_EQ(run_command(fm + " localize --dataset " + dir.string() + " --db " + db +
                          " --threads 1 --duration 12 --out " + out.string() + " > /dev/null"),
              0);
  }
  auto ta = read_trajectory(ta_path.string());
  auto tb = read_trajectory(tb_path.string());
  ASSERT_TRUE(ta.ok()) << ta.status();
  ASSERT_TRUE(tb.ok()) << tb.status();
  const auto& pa = ta->poses;
  const auto& pb = tb->poses;
  ASSERT_GT(pa.size(), 100u);
  ASSERT_EQ(pa.size(), pb.size());
  double worst = 0.0;
  for (std::size_t i = 0; i < pa.size(); ++i) {
    ASSERT_EQ(pa[i].stamp_s, pb[i].stamp_s) << "estimate " << i;
    EXPECT_NE(pa[i].status, LocalizerStatus::kDiverged) << "estimate " << i;
    worst = std::max(worst, (pa[i].position_m - pb[i].position_m).norm());
  }
  EXPECT_LT(worst, 1e-3) << "trajectories differ by up to " << worst << " m";
  // And the localizer did its job on the import: it tracks the simulated truth.
  const auto& truth = original->ground_truth();
  ASSERT_FALSE(truth.empty());
  std::size_t k = 0;
  double worst_error = 0.0;
  for (const PoseEstimate& p : pb) {
    while (k + 1 < truth.size() && truth[k + 1].stamp_s <= p.stamp_s) ++k;
    if (p.status != LocalizerStatus::kTracking) continue;
    worst_error = std::max(worst_error, (p.position_m - truth[k].position_m).head<2>().norm());
  }
  EXPECT_LT(worst_error, 0.5);

  // `localize` takes the lever arm from metadata.json: it moves every
  // GNSS-only estimate of base by the arm turned into the map frame.
  const fs::path lever = scratch() / "cli_a_lever";
  fs::remove_all(lever);
  fs::copy(a, lever, fs::copy_options::recursive);
  nlohmann::json meta = nlohmann::json::parse(read_text(a / "metadata.json"));
  meta["extrinsics"]["gnss_antenna_in_base_m"] = {2.0, 0.0, 0.5};
  std::ofstream(lever / "metadata.json", std::ios::trunc) << meta.dump(2) << "\n";
  const fs::path ga_path = scratch() / "gnss_a.csv", gl_path = scratch() / "gnss_lever.csv";
  for (const auto& [dir, out] : {std::pair{a, ga_path}, std::pair{lever, gl_path}}) {
    ASSERT_EQ(run_command(fm + " localize --method gnss --dataset " + dir.string() + " --db " + db +
                          " --duration 6 --out " + out.string() + " > /dev/null"),
              0);
  }
  auto ga = read_trajectory(ga_path.string());
  auto gl = read_trajectory(gl_path.string());
  ASSERT_TRUE(ga.ok() && gl.ok());
  ASSERT_EQ(ga->poses.size(), gl->poses.size());
  ASSERT_GT(ga->poses.size(), 20u);
  for (std::size_t i = 0; i < ga->poses.size(); ++i) {
    const PoseEstimate& p = ga->poses[i];
    const PoseEstimate& q = gl->poses[i];
    const Eigen::Vector3d expected = p.position_m - q.orientation * Eigen::Vector3d(2.0, 0.0, 0.5);
    EXPECT_LT((q.position_m - expected).norm(), 0.01)
        << "fix " << i << ": " << q.position_m.transpose() << " expected " << expected.transpose();
  }
}

TEST(RosbagImport, ABagWithoutSensorTopicsIsRefusedAndLeavesNothing) {
  const fs::path bag = scratch() / "no_sensors.mcap";
  fs::create_directories(scratch());
  {
    auto w = McapWriter::open(bag.string());
    ASSERT_TRUE(w.ok());
    const auto c = w->add_channel(w->add_schema("std_msgs/msg/String", "ros2msg", "string data\n"), "/chatter", "cdr");
    ASSERT_TRUE(w->write_message(c, 1, 1, std::string("\x00\x01\x00\x00\x01\x00\x00\x00\x00", 9)).ok());
    ASSERT_TRUE(w->close().ok());
  }
  const fs::path out = scratch() / "no_sensors_out";
  const auto r = import_rosbag(bag.string(), out.string());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("/chatter (std_msgs/String)"), std::string::npos) << r.status();
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
}

TEST(RosbagImport, AMissingSensorGivesAnEmptyFileAndAWarning) {
  // IMU and wheel only: no lidar, no GNSS.
  const fs::path bag = scratch() / "imu_wheel.mcap";
  fs::create_directories(scratch());
  {
    auto w = McapWriter::open(bag.string());
    ASSERT_TRUE(w.ok());
    const auto imu = w->add_channel(w->add_schema("sensor_msgs/msg/Imu", "ros2msg", ""), "/imu", "cdr");
    const auto odo = w->add_channel(w->add_schema("nav_msgs/msg/Odometry", "ros2msg", ""), "/odom", "cdr");
    for (int i = 0; i < 100; ++i) {
      const std::int64_t t = 1700000000LL * 1000000000LL + i * 10000000LL;
      Imu m;
      m.header = {t, "imu_link"};
      m.linear_acceleration.z() = 9.81;
      ASSERT_TRUE(w->write_message(imu, static_cast<std::uint64_t>(t), 0, encode_imu(m)).ok());
      if (i % 2 == 0) {
        Odometry o;
        o.header = {t, "odom"};
        o.linear_velocity.x() = 1.25;
        ASSERT_TRUE(w->write_message(odo, static_cast<std::uint64_t>(t), 0, encode_odometry(o)).ok());
      }
    }
    ASSERT_TRUE(w->close().ok());
  }
  const fs::path out = scratch() / "imu_wheel_out";
  fs::remove_all(out);
  const auto r = import_rosbag(bag.string(), out.string());
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->imu, 100u);
  EXPECT_EQ(r->wheel, 50u);
  EXPECT_EQ(r->scans, 0u);
  EXPECT_EQ(r->gnss, 0u);
  const auto& warnings = r->inspection.warnings;
  auto warned = [&](const std::string& text) {
    return std::any_of(warnings.begin(), warnings.end(),
                       [&](const std::string& w) { return w.find(text) != std::string::npos; });
  };
  EXPECT_TRUE(warned("no lidar topic"));
  EXPECT_TRUE(warned("no gnss topic"));
  auto ds = dataset::DatasetReader::open(out.string());
  ASSERT_TRUE(ds.ok()) << ds.status();
  EXPECT_EQ(ds->imu().size(), 100u);
  EXPECT_TRUE(ds->gnss().empty());
  EXPECT_EQ(ds->scans().size(), 0u);
  EXPECT_DOUBLE_EQ(ds->wheel().front().speed_mps, 1.25);
  EXPECT_DOUBLE_EQ(ds->metadata().start_unix_s, 1700000000.0);
  EXPECT_NEAR(ds->metadata().rates.imu_hz, 100.0, 1e-6);
}

using testing::read_bytes;
using testing::write_bytes;

// The simulated run as a zstd MCAP (exported once for the damaged-bag tests).
const std::string& exported_bag() {
  static const std::string bytes = [] {
    const fs::path bag = scratch() / "damaged_source.mcap";
    RosbagExportOptions eo;
    eo.mcap.chunk_bytes = 1 << 20;
    const auto r = export_dataset_to_bag(simulated_run().string(), bag.string(), eo);
    EXPECT_TRUE(r.ok()) << r.status();
    return read_bytes(bag);
  }();
  return bytes;
}

TEST(RosbagImport, ATruncatedBagIsDataLossNamingTheOffsetAndLeavesNothing) {
  const std::string bytes = exported_bag();
  const fs::path bag = scratch() / "truncated.mcap";
  write_bytes(bag, bytes.substr(0, bytes.size() / 2));
  const fs::path out = scratch() / "truncated_out";
  fs::remove_all(out);
  const auto r = import_rosbag(bag.string(), out.string(),
                               import_options_for(dataset::DatasetReader::open(simulated_run().string())->metadata()));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss) << r.status();
  EXPECT_NE(r.status().message().find(bag.string() + " at byte "), std::string::npos) << r.status();
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
}

TEST(RosbagImport, AChunkThatFailsToDecompressIsDataLossAndLeavesNothing) {
  std::string bytes = exported_bag();  // a copy to damage
  // The third chunk (the first ones are read by the survey and converted before it).
  std::size_t chunk = 8;
  int seen = 0;
  for (std::size_t pos = 8; pos + 9 <= bytes.size();) {
    const auto op = static_cast<std::uint8_t>(bytes[pos]);
    std::uint64_t len = 0;
    for (int i = 8; i >= 1; --i)
      len = (len << 8) | static_cast<unsigned char>(bytes[pos + static_cast<std::size_t>(i)]);
    if (op == mcap::kChunk && ++seen == 3) {
      chunk = pos;
      break;
    }
    pos += 9 + len;
  }
  ASSERT_EQ(seen, 3);
  for (std::size_t i = chunk + 60; i < chunk + 4000; ++i) bytes[i] = static_cast<char>(bytes[i] ^ 0xA5);
  const fs::path bag = scratch() / "corrupt.mcap";
  write_bytes(bag, bytes);
  const fs::path out = scratch() / "corrupt_out";
  fs::remove_all(out);
  const auto r = import_rosbag(bag.string(), out.string());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss) << r.status();
  EXPECT_NE(r.status().message().find(bag.string() + " at byte " + std::to_string(chunk)), std::string::npos)
      << r.status();
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
}

TEST(RosbagImport, RefusesToOverwriteADatasetUnlessAsked) {
  const fs::path out = scratch() / "existing";
  fs::create_directories(out);
  std::ofstream(out / "keep.txt") << "x";
  const fs::path bag = scratch() / "overwrite.mcap";
  write_bytes(bag, exported_bag());
  const auto r = import_rosbag(bag.string(), out.string());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_TRUE(fs::exists(out / "keep.txt"));
}

#ifdef FLEETMAP_HAVE_ROS1
// ROS 1: the simulated run written with Debian's rosbag_storage and the ROS 1
// message classes (their own serializer, not fleetmap's), imported back.
ros::Time ros_time(std::int64_t ns) {
  ros::Time t;
  t.fromNSec(static_cast<std::uint64_t>(ns));
  return t;
}

void write_ros1_bag(const fs::path& dataset_dir, const fs::path& bag_path, ::rosbag::CompressionType compression) {
  auto reader = dataset::DatasetReader::open(dataset_dir.string());
  ASSERT_TRUE(reader.ok()) << reader.status();
  const auto& md = reader->metadata();
  const std::int64_t start_ns = static_cast<std::int64_t>(std::llround(md.start_unix_s)) * 1000000000;
  auto ns = [&](double s) { return start_ns + std::llround(s * 1e9); };
  ::rosbag::Bag bag(bag_path.string(), ::rosbag::bagmode::Write);
  bag.setCompression(compression);
  tf2_msgs::TFMessage tf;
  for (const auto& [child, e] : {std::pair{"velodyne", md.lidar_to_base}, std::pair{"imu_link", md.imu_to_base}}) {
    geometry_msgs::TransformStamped t;
    t.header.stamp = ros_time(start_ns);
    t.header.frame_id = "base_link";
    t.child_frame_id = child;
    t.transform.translation.x = e.translation_m.x();
    t.transform.translation.y = e.translation_m.y();
    t.transform.translation.z = e.translation_m.z();
    t.transform.rotation.x = e.rotation.x();
    t.transform.rotation.y = e.rotation.y();
    t.transform.rotation.z = e.rotation.z();
    t.transform.rotation.w = e.rotation.w();
    tf.transforms.push_back(t);
  }
  bag.write("/tf_static", ros_time(start_ns), tf);
  auto stream = reader->stream();
  dataset::SensorMessage message;
  for (;;) {
    auto more = stream->next(&message);
    ASSERT_TRUE(more.ok());
    if (!*more) break;
    if (const auto* imu = std::get_if<ImuSample>(&message)) {
      sensor_msgs::Imu m;
      m.header.stamp = ros_time(ns(imu->stamp_s));
      m.header.frame_id = "imu_link";
      m.orientation_covariance[0] = -1;
      m.angular_velocity.x = imu->angular_velocity_radps.x();
      m.angular_velocity.y = imu->angular_velocity_radps.y();
      m.angular_velocity.z = imu->angular_velocity_radps.z();
      m.linear_acceleration.x = imu->linear_acceleration_mps2.x();
      m.linear_acceleration.y = imu->linear_acceleration_mps2.y();
      m.linear_acceleration.z = imu->linear_acceleration_mps2.z();
      bag.write("/imu/data", m.header.stamp, m);
    } else if (const auto* wheel = std::get_if<WheelSpeed>(&message)) {
      nav_msgs::Odometry m;
      m.header.stamp = ros_time(ns(wheel->stamp_s));
      m.child_frame_id = "base_link";
      m.twist.twist.linear.x = wheel->speed_mps;
      bag.write("/odom", m.header.stamp, m);
    } else if (const auto* fix = std::get_if<GnssFix>(&message)) {
      sensor_msgs::NavSatFix m;
      m.header.stamp = ros_time(ns(fix->stamp_s));
      m.header.frame_id = "base_link";
      m.latitude = fix->lat_deg;
      m.longitude = fix->lon_deg;
      m.altitude = fix->alt_m;
      const double var = fix->position_std_m * fix->position_std_m;
      m.position_covariance = {var, 0, 0, 0, var, 0, 0, 0, var};
      m.position_covariance_type = sensor_msgs::NavSatFix::COVARIANCE_TYPE_DIAGONAL_KNOWN;
      bag.write("/gps/fix", m.header.stamp, m);
      if (fix->heading_valid) {
        sensor_msgs::Imu h;
        h.header = m.header;
        const Eigen::Quaterniond q(Eigen::AngleAxisd(fix->heading_rad, Eigen::Vector3d::UnitZ()));
        h.orientation.z = q.z();
        h.orientation.w = q.w();
        h.orientation_covariance[8] = fix->heading_std_rad * fix->heading_std_rad;
        bag.write("/gps/heading", h.header.stamp, h);
      }
    } else if (const auto* scan = std::get_if<LidarScan>(&message)) {
      sensor_msgs::PointCloud2 c;
      c.header.stamp = ros_time(ns(scan->stamp_s));
      c.header.frame_id = "velodyne";
      c.height = 1;
      c.width = static_cast<std::uint32_t>(scan->points.size());
      // The velodyne_pointcloud driver's padded layout.
      c.point_step = 32;
      c.row_step = c.width * c.point_step;
      auto field = [](const char* name, std::uint32_t offset, std::uint8_t type) {
        sensor_msgs::PointField f;
        f.name = name;
        f.offset = offset;
        f.datatype = type;
        f.count = 1;
        return f;
      };
      c.fields = {field("x", 0, 7),          field("y", 4, 7),     field("z", 8, 7),
                  field("intensity", 16, 7), field("ring", 20, 4), field("time", 24, 7)};
      c.data.assign(c.row_step, 0);
      for (std::size_t i = 0; i < scan->points.size(); ++i) {
        const LidarPoint& p = scan->points[i];
        std::uint8_t* d = c.data.data() + i * c.point_step;
        std::memcpy(d, &p.x_m, 4);
        std::memcpy(d + 4, &p.y_m, 4);
        std::memcpy(d + 8, &p.z_m, 4);
        std::memcpy(d + 16, &p.intensity, 4);
        std::memcpy(d + 20, &p.ring, 2);
        std::memcpy(d + 24, &p.time_offset_s, 4);
      }
      c.is_dense = true;
      bag.write("/velodyne_points", c.header.stamp, c);
    }
  }
  bag.close();
}

class Ros1RoundTrip : public ::testing::TestWithParam<int> {};

TEST_P(Ros1RoundTrip, ImportGivesBackTheDataset) {
  const fs::path& sim = simulated_run();
  const auto original = dataset::DatasetReader::open(sim.string());
  ASSERT_TRUE(original.ok());
  const auto compression = static_cast<::rosbag::CompressionType>(GetParam());
  const fs::path bag = scratch() / ("run_ros1_" + std::to_string(GetParam()) + ".bag");
  write_ros1_bag(sim, bag, compression);
  const fs::path out = scratch() / ("imported_ros1_" + std::to_string(GetParam()));
  fs::remove_all(out);
  const auto r = import_rosbag(bag.string(), out.string(), import_options_for(original->metadata()));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->inspection.lidar_topic, "/velodyne_points");
  EXPECT_EQ(r->inspection.heading_topic, "/gps/heading");
  EXPECT_EQ(r->out_of_order, 0u);
  expect_same_dataset(sim, out);
}

INSTANTIATE_TEST_SUITE_P(Compressions, Ros1RoundTrip,
                         // BZ2 too is the library's; it takes a minute on this run.
                         ::testing::Values(static_cast<int>(::rosbag::compression::Uncompressed),
                                           static_cast<int>(::rosbag::compression::LZ4)));

TEST(Ros1Import, ATruncatedBagIsAnErrorAndLeavesNothing) {
  const fs::path& sim = simulated_run();
  const fs::path full = scratch() / "ros1_full.bag";
  write_ros1_bag(sim, full, ::rosbag::compression::LZ4);
  const std::string bytes = read_bytes(full);
  const fs::path bag = scratch() / "ros1_truncated.bag";
  write_bytes(bag, bytes.substr(0, bytes.size() / 2));
  const fs::path out = scratch() / "ros1_truncated_out";
  fs::remove_all(out);
  const auto r = import_rosbag(bag.string(), out.string());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss) << r.status();
  EXPECT_NE(r.status().message().find(bag.string() + " at byte "), std::string::npos) << r.status();
  EXPECT_NE(r.status().message().find("(truncated)"), std::string::npos) << r.status();
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(out.string() + ".partial"));
}
#endif

}  // namespace
}  // namespace fleetmap::rosbag
