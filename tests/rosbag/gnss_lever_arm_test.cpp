// The GNSS antenna's lever arm from a bag: the NavSatFix frame_id looked up
// on /tf_static (through a chain of frames) becomes metadata.json's
// extrinsics.gnss_antenna_in_base_m, `--gnss-antenna-in-base` overrides it,
// export-rosbag writes it back as the gnss_link transform, and a bag without
// the transform gives a warning and the antenna at base.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "tests/sim/cli_test_run.hpp"
#include "tools/dataset/dataset_reader.hpp"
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

fs::path scratch() {
  const fs::path p = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "lever_arm" / ("p" + std::to_string(::getpid()));
  fs::create_directories(p);
  return p;
}

constexpr double kPi = 3.14159265358979323846;
// base_link -> roof: 1 m forward, 1.5 m up, turned 90 deg left;
// roof -> gps: 0.2 m along the roof's x, 0.1 m up. So the antenna sits at
// (1, 0.2, 1.6) in base.
const Eigen::Vector3d kAntennaInBase(1.0, 0.2, 1.6);

// IMU at 100 Hz and fixes at 5 Hz for 1 s, the fixes in frame "gps".
void write_bag(const fs::path& bag, bool with_tf) {
  auto w = McapWriter::open(bag.string());
  ASSERT_TRUE(w.ok()) << w.status();
  const auto tf = w->add_channel(w->add_schema("tf2_msgs/msg/TFMessage", "ros2msg", ""), "/tf_static", "cdr");
  const auto imu = w->add_channel(w->add_schema("sensor_msgs/msg/Imu", "ros2msg", ""), "/imu", "cdr");
  const auto fix = w->add_channel(w->add_schema("sensor_msgs/msg/NavSatFix", "ros2msg", ""), "/fix", "cdr");
  const std::int64_t t0 = 1700000000LL * 1000000000LL;
  if (with_tf) {
    Transform roof, antenna;
    roof.header = {t0, "base_link"};
    roof.child_frame_id = "roof";
    roof.translation = {1.0, 0.0, 1.5};
    roof.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ()));
    antenna.header = {t0, "roof"};
    antenna.child_frame_id = "gps";
    antenna.translation = {0.2, 0.0, 0.1};
    ASSERT_TRUE(w->write_message(tf, static_cast<std::uint64_t>(t0), 0, encode_tf_message({roof, antenna})).ok());
  }
  for (int i = 0; i < 100; ++i) {
    const std::int64_t t = t0 + i * 10000000LL;
    Imu m;
    m.header = {t, "base_link"};
    m.linear_acceleration.z() = 9.81;
    ASSERT_TRUE(w->write_message(imu, static_cast<std::uint64_t>(t), 0, encode_imu(m)).ok());
    if (i % 20 == 0) {
      NavSatFix f;
      f.header = {t, "gps"};
      f.latitude_deg = 48.1;
      f.longitude_deg = 11.6;
      f.altitude_m = 520.0;
      ASSERT_TRUE(w->write_message(fix, static_cast<std::uint64_t>(t), 0, encode_nav_sat_fix(f)).ok());
    }
  }
  ASSERT_TRUE(w->close().ok());
}

Eigen::Vector3d lever_arm_of(const fs::path& dataset_dir) {
  auto ds = dataset::DatasetReader::open(dataset_dir.string());
  EXPECT_TRUE(ds.ok()) << ds.status();
  return ds.ok() ? ds->metadata().gnss_antenna_in_base_m : Eigen::Vector3d::Constant(NAN);
}

bool warned(const BagInspection& in, const std::string& text) {
  return std::any_of(in.warnings.begin(), in.warnings.end(),
                     [&](const std::string& w) { return w.find(text) != std::string::npos; });
}

TEST(GnssLeverArm, TheFixFramesTransformIsCarriedIntoTheDataset) {
  const fs::path bag = scratch() / "antenna.mcap";
  write_bag(bag, true);
  const fs::path out = scratch() / "antenna";
  fs::remove_all(out);
  const auto r = import_rosbag(bag.string(), out.string());
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->gnss, 5u);
  EXPECT_TRUE((r->inspection.gnss_antenna_in_base_m - kAntennaInBase).norm() < 1e-9)
      << r->inspection.gnss_antenna_in_base_m.transpose();
  EXPECT_FALSE(warned(r->inspection, "GNSS frame"));
  const Eigen::Vector3d imported = lever_arm_of(out);
  EXPECT_TRUE((imported - kAntennaInBase).norm() < 1e-9) << imported.transpose();

  // export-rosbag writes it as base_link -> gnss_link, and it comes back.
  const fs::path again_bag = scratch() / "antenna_again.mcap";
  ASSERT_TRUE(export_dataset_to_bag(out.string(), again_bag.string()).ok());
  const fs::path again = scratch() / "antenna_again";
  fs::remove_all(again);
  const auto r2 = import_rosbag(again_bag.string(), again.string());
  ASSERT_TRUE(r2.ok()) << r2.status();
  EXPECT_NE(std::find(r2->inspection.tf_static.begin(), r2->inspection.tf_static.end(), "base_link -> gnss_link"),
            r2->inspection.tf_static.end());
  const Eigen::Vector3d round_trip = lever_arm_of(again);
  EXPECT_TRUE((round_trip - kAntennaInBase).norm() < 1e-9) << round_trip.transpose();
}

TEST(GnssLeverArm, AnOptionOverridesTheBagAndAMissingTransformWarns) {
  const fs::path bag = scratch() / "antenna.mcap";
  write_bag(bag, true);
  RosbagImportOptions o;
  o.gnss_antenna_in_base_m = Eigen::Vector3d(-0.5, 0.0, 2.0);
  const fs::path out = scratch() / "override";
  fs::remove_all(out);
  ASSERT_TRUE(import_rosbag(bag.string(), out.string(), o).ok());
  EXPECT_TRUE((lever_arm_of(out) - Eigen::Vector3d(-0.5, 0.0, 2.0)).norm() < 1e-12);

  const fs::path bare = scratch() / "no_tf.mcap";
  write_bag(bare, false);
  const fs::path bare_out = scratch() / "no_tf";
  fs::remove_all(bare_out);
  const auto r = import_rosbag(bare.string(), bare_out.string());
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(warned(r->inspection, "to the GNSS frame 'gps'")) << ::testing::PrintToString(r->inspection.warnings);
  EXPECT_TRUE(lever_arm_of(bare_out).isZero(0.0));
  // Without a lever arm metadata.json does not name one (older datasets' bytes).
  EXPECT_EQ(read_text(bare_out / "metadata.json").find("gnss_antenna_in_base_m"), std::string::npos);
}

TEST(GnssLeverArm, TheCommandLineTakesItAndRefusesABadOne) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path bag = scratch() / "antenna_cli.mcap";
  write_bag(bag, true);
  const std::string fm = kFleetmap.string();
  const fs::path inspect = scratch() / "inspect.json";
  ASSERT_EQ(run_command(fm + " dataset inspect-bag " + bag.string() + " --json > " + inspect.string()), 0);
  EXPECT_NE(read_text(inspect).find("\"gnss_antenna_in_base_m\""), std::string::npos) << read_text(inspect);

  const fs::path out = scratch() / "cli";
  fs::remove_all(out);
  ASSERT_EQ(run_command(fm + " dataset import-rosbag " + bag.string() + " --out " + out.string() +
                        " --gnss-antenna-in-base 0.25,-0.5,1.75 > /dev/null 2>&1"),
            0);
  EXPECT_TRUE((lever_arm_of(out) - Eigen::Vector3d(0.25, -0.5, 1.75)).norm() < 1e-12);

  const fs::path bad = scratch() / "cli_bad";
  fs::remove_all(bad);
  EXPECT_NE(run_command(fm + " dataset import-rosbag " + bag.string() + " --out " + bad.string() +
                        " --gnss-antenna-in-base 0.25,-0.5 > /dev/null 2>&1"),
            0);
  EXPECT_NE(run_command(fm + " dataset import-rosbag " + bag.string() + " --out " + bad.string() +
                        " --gnss-antenna-in-base 0,0,1e3 > /dev/null 2>&1"),
            0);
  EXPECT_FALSE(fs::exists(bad));
}

}  // namespace
}  // namespace fleetmap::rosbag
