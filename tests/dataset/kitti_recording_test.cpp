// KITTI odometry sequences and raw drives converted into fleetmap datasets:
// hand-written real-format samples (values in KITTI's own layouts), bad
// input, and the real 64-beam scans in tests/data/kitti_format_scans.
#include "tools/dataset/kitti_recording.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <vector>

#include <gtest/gtest.h>

#include "mapserver/map_frame.hpp"
#include "tests/dataset/dataset_test_util.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/kitti_text.hpp"

namespace fleetmap::dataset {
namespace {

namespace fs = std::filesystem;

// KITTI odometry sequence 00's velodyne -> cam0 calibration.
constexpr const char* kCalibTxt =
    "P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 0.000000000000e+00 "
    "7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 "
    "1.000000000000e+00 0.000000000000e+00\n"
    "Tr: 4.276802385584e-04 -9.999672484946e-01 -8.084491683471e-03 -1.198459927713e-02 -7.210626507497e-03 "
    "8.081198471645e-03 -9.999413164504e-01 -5.403984729748e-02 9.999738645903e-01 4.859485810390e-04 "
    "-7.206933692422e-03 -2.921968648686e-01\n";

// KITTI raw 2011_09_26's IMU -> velodyne calibration.
constexpr const char* kImuToVeloTxt =
    "calib_time: 25-May-2012 16:47:16\n"
    "R: 9.999976e-01 7.553071e-04 -2.035826e-03 -7.854027e-04 9.998898e-01 -1.482298e-02 2.024406e-03 "
    "1.482454e-02 9.998881e-01\n"
    "T: -8.086759e-01 3.195559e-01 -7.997231e-01\n";

void write_text(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary | std::ios::trunc) << text;
}

void write_bin(const fs::path& path, const std::vector<float>& v, std::size_t extra_bytes = 0) {
  fs::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size() * sizeof(float)));
  for (std::size_t i = 0; i < extra_bytes; ++i) out.put('\0');
}

// A sweep of four points; the first at azimuth +90 deg (left), so the lidar,
// turning clockwise, faced forward a quarter turn after its first point.
std::vector<float> small_sweep(float range_m) {
  return {0.0f, range_m, -1.0f, 0.5f,  range_m, 0.0f, -1.5f, 0.25f,
          0.0f, -range_m, 0.2f, 1.0f,  -range_m, 0.0f, -1.0f, 0.0f};
}

std::string make_odometry_sequence(const std::string& name) {
  const fs::path dir = fs::path(testing::scratch_dir(name)) / "sequences" / "00";
  for (int i = 0; i < 3; ++i) write_bin(dir / "velodyne" / ("00000" + std::to_string(i) + ".bin"), small_sweep(10.0f + i));
  write_text(dir / "times.txt", "0.000000e+00\n1.036000e-01\n2.073000e-01\n");
  write_text(dir / "calib.txt", kCalibTxt);
  // cam0 poses: still, 1 m forward (cam z), then 2 m forward turned 90 deg left
  // (a left turn is a rotation about cam -y).
  write_text(dir / "poses.txt",
             "1 0 0 0 0 1 0 0 0 0 1 0\n"
             "1 0 0 0 0 1 0 0 0 0 1 1\n"
             "0 0 -1 0 0 1 0 0 1 0 0 2\n");
  return dir.string();
}

// Three OXTS records 10 ms apart, values like 2011_09_26_drive_0001's: the car
// heading ~north-west (yaw 2.0 rad), driving 10 m/s, moving 0.1 m a record.
std::string oxts_record(int i) {
  const double lat = 49.015003823272 + i * 0.1 * std::sin(2.0) / 111200.0;
  const double lon = 8.4342971002335 + i * 0.1 * std::cos(2.0) / (111200.0 * std::cos(49.015 * M_PI / 180.0));
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "%.12f %.12f 116.43032836914 0.035752 0.00903 2.0 9.09 -4.16 10.0 0.0 0.01 "
                "%.3f 0.08 9.81 0.4 0.05 9.80 0.002 -0.003 %.4f 0.0021 -0.0031 0.05 0.0707 0.0583 4 10 4 4 4\n",
                lat, lon, 0.5 + 0.1 * i, 0.01 * i);
  return buf;
}

std::string make_raw_drive(const std::string& name, bool with_start_stamps = false) {
  const fs::path date = fs::path(testing::scratch_dir(name)) / "2011_09_26";
  const fs::path drive = date / "2011_09_26_drive_0001_sync";
  write_text(date / "calib_imu_to_velo.txt", kImuToVeloTxt);
  std::string oxts_times;
  for (int i = 0; i < 3; ++i) {
    write_text(drive / "oxts" / "data" / ("000000000" + std::to_string(i) + ".txt"), oxts_record(i));
    oxts_times += "2011-09-26 13:02:25.9" + std::to_string(6 + i) + "4389445\n";
  }
  write_text(drive / "oxts" / "timestamps.txt", oxts_times);
  for (int i = 0; i < 2; ++i) write_bin(drive / "velodyne_points" / "data" / ("000000000" + std::to_string(i) + ".bin"), small_sweep(8.0f));
  write_text(drive / "velodyne_points" / "timestamps.txt",
             "2011-09-26 13:02:26.000000000\n2011-09-26 13:02:26.103551000\n");
  if (with_start_stamps) {
    write_text(drive / "velodyne_points" / "timestamps_start.txt",
               "2011-09-26 13:02:25.950000000\n2011-09-26 13:02:26.053000000\n");
  }
  return drive.string();
}

Eigen::Isometry3d velo_to_cam_seq00() {
  const std::vector<double> tr = {4.276802385584e-04, -9.999672484946e-01, -8.084491683471e-03, -1.198459927713e-02,
                                  -7.210626507497e-03, 8.081198471645e-03, -9.999413164504e-01, -5.403984729748e-02,
                                  9.999738645903e-01,  4.859485810390e-04, -7.206933692422e-03, -2.921968648686e-01};
  return kitti::isometry_from_3x4(tr);
}

// Reads every message of a dataset directory, with ground truth.
std::vector<SensorMessage> replay(const std::string& dir) {
  auto reader = DatasetReader::open(dir);
  EXPECT_TRUE(reader.ok()) << reader.status();
  std::vector<SensorMessage> out;
  if (!reader.ok()) return out;
  StreamOptions options;
  options.ground_truth = true;
  auto stream = reader->stream(options);
  SensorMessage m;
  while (true) {
    auto more = stream->next(&m);
    EXPECT_TRUE(more.ok()) << more.status();
    if (!more.ok() || !*more) break;
    out.push_back(m);
  }
  return out;
}

TEST(KittiText, WallTimesKeepNanosecondsAndUtc) {
  auto t = kitti::parse_wall_time("2011-09-26 13:02:25.964389445", "x:1");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->unix_s, 1317042145);  // date -u -d "2011-09-26 13:02:25" +%s
  EXPECT_EQ(t->nanos, 964389445);
  auto short_fraction = kitti::parse_wall_time("2011-09-26 13:02:26.5", "x:2");
  ASSERT_TRUE(short_fraction.ok());
  EXPECT_NEAR(short_fraction->seconds_since(*t), 0.535610555, 1e-12);
  auto bad = kitti::parse_wall_time("2011/09/26 13:02:25", "f.txt:7");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("f.txt:7"), std::string::npos) << bad.status();
}

TEST(KittiOdometry, SequenceBecomesDatasetWithCalibratedGroundTruth) {
  const std::string seq = make_odometry_sequence("kitti_odo");
  auto rec = read_kitti_odometry(seq);
  ASSERT_TRUE(rec.ok()) << rec.status();
  ASSERT_EQ(rec->scans.size(), 3u);
  ASSERT_EQ(rec->ground_truth.size(), 3u);
  EXPECT_TRUE(rec->imu.empty());
  EXPECT_TRUE(rec->gnss.empty());
  EXPECT_FALSE(rec->metadata.scenario.simulated);
  // Time zero is one sweep before times.txt's first line.
  EXPECT_NEAR(rec->ground_truth[0].stamp_s, 0.1, 1e-12);
  EXPECT_NEAR(rec->ground_truth[2].stamp_s, 0.3073, 1e-12);

  // Base is the velodyne frame 1.73 m lower; the first pose is the map frame.
  EXPECT_NEAR(rec->ground_truth[0].position_m.norm(), 0.0, 1e-9);
  EXPECT_NEAR(rec->ground_truth[0].orientation.angularDistance(Eigen::Quaterniond::Identity()), 0.0, 1e-9);
  // 1 m along cam z is 1 m along base x, up to the calibration's small angles.
  const Eigen::Isometry3d T_cam_velo = velo_to_cam_seq00();
  const Eigen::Vector3d expected = T_cam_velo.rotation().transpose() * Eigen::Vector3d(0, 0, 1);
  EXPECT_LT((rec->ground_truth[1].position_m - expected).norm(), 1e-6);
  EXPECT_NEAR(rec->ground_truth[1].position_m.x(), 1.0, 0.01);
  EXPECT_NEAR(rec->ground_truth[1].position_m.y(), 0.0, 0.02);
  // The third pose turned 90 deg left: base yaw +90 deg in the map frame.
  const Eigen::Vector3d heading = rec->ground_truth[2].orientation * Eigen::Vector3d::UnitX();
  EXPECT_NEAR(heading.y(), 1.0, 0.01);
  // Its position: cam0 went 2 m forward and turned about itself, so base
  // (1.68 m below and 0.29 m behind cam0) swung around it.
  const Eigen::Isometry3d T_base_cam = Eigen::Translation3d(0.0, 0.0, 1.73) * T_cam_velo.inverse();
  Eigen::Isometry3d P2 = Eigen::Isometry3d::Identity();
  P2.linear() << 0, 0, -1, 0, 1, 0, 1, 0, 0;
  P2.translation() = Eigen::Vector3d(0, 0, 2);
  const Eigen::Isometry3d T_map_base2 = T_base_cam * P2 * T_base_cam.inverse();
  EXPECT_LT((rec->ground_truth[2].position_m - T_map_base2.translation()).norm(), 1e-6);
  EXPECT_NEAR(rec->ground_truth[2].position_m.x(), 2.28, 0.05);
  EXPECT_NEAR(rec->ground_truth[2].position_m.y(), -0.29, 0.05);
  // Extrinsic lidar -> base.
  EXPECT_NEAR(rec->metadata.lidar_to_base.translation_m.z(), 1.73, 1e-12);

  const std::string out = testing::scratch_dir("kitti_odo_out");
  auto result = import_kitti(*rec, out);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->scans, 3u);
  EXPECT_EQ(result->points, 12u);

  const auto messages = replay(out);
  int scans = 0, poses = 0;
  double last_t = -1.0;
  for (const auto& m : messages) {
    EXPECT_GE(stamp_of(m), last_t);
    last_t = stamp_of(m);
    if (const auto* scan = std::get_if<LidarScan>(&m)) {
      // First point at +90 deg: a quarter sweep before the forward-facing stamp.
      const double reference = rec->scans[static_cast<std::size_t>(scans)].reference_s;
      EXPECT_NEAR(scan->stamp_s, reference - 0.025, 1e-5);
      ASSERT_EQ(scan->points.size(), 4u);
      // The codec groups points by ring; find them by direction.
      int checked = 0;
      for (const LidarPoint& p : scan->points) {
        if (p.y_m > 1.0f) {  // the first point, left
          EXPECT_NEAR(p.y_m, 10.0 + scans, 0.01);
          EXPECT_NEAR(p.intensity, 127.5, 1.0);
          EXPECT_NEAR(p.time_offset_s, 0.0, 1e-6);
          ++checked;
        } else if (p.x_m > 1.0f) {  // forward: measured at the reference time
          EXPECT_NEAR(p.time_offset_s, 0.025, 1e-4);
          ++checked;
        } else if (p.y_m < -1.0f) {  // right: half a turn after the first point
          EXPECT_NEAR(p.time_offset_s, 0.05, 1e-4);
          ++checked;
        }
      }
      EXPECT_EQ(checked, 3);
      ++scans;
    } else if (std::holds_alternative<GroundTruthPose>(m)) {
      ++poses;
    }
  }
  EXPECT_EQ(scans, 3);
  EXPECT_EQ(poses, 3);
}

TEST(KittiRaw, OxtsBecomesImuGnssAndGroundTruthInTheMapFrame) {
  const std::string drive = make_raw_drive("kitti_raw");
  auto rec = read_kitti_raw(drive);
  ASSERT_TRUE(rec.ok()) << rec.status();
  ASSERT_EQ(rec->imu.size(), 3u);
  ASSERT_EQ(rec->gnss.size(), 3u);
  ASSERT_EQ(rec->ground_truth.size(), 3u);
  ASSERT_EQ(rec->scans.size(), 2u);
  EXPECT_TRUE(rec->wheel.empty());

  // Time zero: one sweep before the first forward-facing velodyne stamp
  // (13:02:25.900), which is earlier than the first OXTS record (25.964389445).
  EXPECT_NEAR(rec->scans[0].reference_s, 0.1, 1e-12);
  EXPECT_NEAR(rec->scans[1].reference_s, 0.203551, 1e-9);
  EXPECT_NEAR(rec->imu[0].stamp_s, 0.064389445, 1e-9);
  EXPECT_NEAR(rec->imu[2].stamp_s, 0.084389445, 1e-9);
  EXPECT_NEAR(rec->metadata.start_unix_s, 1317042145.9, 1e-5);
  EXPECT_NEAR(rec->metadata.rates.imu_hz, 100.0, 1e-6);

  // IMU: ax..az, wx..wz of the OXTS frame.
  EXPECT_DOUBLE_EQ(rec->imu[1].linear_acceleration_mps2.x(), 0.6);
  EXPECT_DOUBLE_EQ(rec->imu[1].linear_acceleration_mps2.z(), 9.81);
  EXPECT_DOUBLE_EQ(rec->imu[2].angular_velocity_radps.z(), 0.02);
  EXPECT_DOUBLE_EQ(rec->imu[0].angular_velocity_radps.x(), 0.002);
  // GNSS: WGS84 as given, heading = yaw (ENU), std = pos_accuracy.
  EXPECT_DOUBLE_EQ(rec->gnss[0].lat_deg, 49.015003823272);
  EXPECT_DOUBLE_EQ(rec->gnss[0].alt_m, 116.43032836914);
  EXPECT_DOUBLE_EQ(rec->gnss[0].heading_rad, 2.0);
  EXPECT_DOUBLE_EQ(rec->gnss[0].position_std_m, 0.0707);
  // Map frame at the first fix.
  EXPECT_DOUBLE_EQ(rec->metadata.origin.lat_deg, 49.015003823272);

  // Calibration: T_base_imu = T_base_velo * T_velo_imu.
  const Eigen::Vector3d t_base_imu(-8.086759e-01, 3.195559e-01, -7.997231e-01 + 1.73);
  EXPECT_LT((rec->metadata.imu_to_base.translation_m - t_base_imu).norm(), 1e-9);
  // Ground truth of base = OXTS pose * T_imu_base; the first IMU position is
  // the map origin, so base sits at R_map_imu * t_imu_base.
  const Eigen::Isometry3d T_base_imu = rec->metadata.imu_to_base.as_isometry();
  const Eigen::Matrix3d R_map_imu = (Eigen::AngleAxisd(2.0, Eigen::Vector3d::UnitZ()) *
                                     Eigen::AngleAxisd(0.00903, Eigen::Vector3d::UnitY()) *
                                     Eigen::AngleAxisd(0.035752, Eigen::Vector3d::UnitX()))
                                        .toRotationMatrix();
  const Eigen::Vector3d base0 = R_map_imu * T_base_imu.inverse().translation();
  EXPECT_LT((rec->ground_truth[0].position_m - base0).norm(), 1e-6);
  const Eigen::Quaterniond q_map_base(R_map_imu * T_base_imu.rotation().transpose());
  EXPECT_LT(rec->ground_truth[0].orientation.angularDistance(q_map_base), 1e-6);
  // Each record moved 0.1 m along yaw 2.0 rad (ENU).
  const Eigen::Vector3d step = rec->ground_truth[2].position_m - rec->ground_truth[1].position_m;
  EXPECT_NEAR(step.x(), 0.1 * std::cos(2.0), 2e-3);
  EXPECT_NEAR(step.y(), 0.1 * std::sin(2.0), 2e-3);

  const std::string out = testing::scratch_dir("kitti_raw_out");
  auto result = import_kitti(*rec, out);
  ASSERT_TRUE(result.ok()) << result.status();
  const auto messages = replay(out);
  // 3 IMU + 3 GNSS + 2 scans + 3 poses, in time order.
  ASSERT_EQ(messages.size(), 11u);
  for (std::size_t i = 1; i < messages.size(); ++i) EXPECT_LE(stamp_of(messages[i - 1]), stamp_of(messages[i]));
  // IMU at 0.064 s comes first; the first sweep started a quarter turn
  // (first point at +90 deg) before its forward-facing stamp 0.1 s.
  EXPECT_TRUE(std::holds_alternative<ImuSample>(messages[0]));
  const auto first_scan = std::find_if(messages.begin(), messages.end(),
                                       [](const SensorMessage& m) { return std::holds_alternative<LidarScan>(m); });
  ASSERT_NE(first_scan, messages.end());
  EXPECT_NEAR(std::get<LidarScan>(*first_scan).stamp_s, 0.075, 1e-5);
  auto back = DatasetReader::open(out);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_NEAR(back->gnss()[1].heading_rad, 2.0, 1e-6);
  EXPECT_NEAR(back->imu()[1].linear_acceleration_mps2.x(), 0.6, 1e-6);
  EXPECT_NEAR(back->metadata().imu_to_base.translation_m.z(), t_base_imu.z(), 1e-6);
}

TEST(KittiRaw, StartStampsAndWheelFromOxtsVelocity) {
  const std::string drive = make_raw_drive("kitti_raw_start", /*with_start_stamps=*/true);
  KittiRawOptions options;
  options.wheel_from_oxts_velocity = true;
  auto rec = read_kitti_raw(drive, options);
  ASSERT_TRUE(rec.ok()) << rec.status();
  // timestamps_start.txt: the first sweep starts at 25.950, before the first OXTS record.
  EXPECT_TRUE(rec->scans[0].reference_is_start);
  EXPECT_NEAR(rec->scans[0].reference_s, 0.0, 1e-12);
  EXPECT_NEAR(rec->imu[0].stamp_s, 0.014389445, 1e-9);
  ASSERT_EQ(rec->wheel.size(), 3u);
  EXPECT_DOUBLE_EQ(rec->wheel[0].speed_mps, 10.0);
  LidarScan scan;
  ASSERT_TRUE(read_kitti_recording_scan(*rec, 1, &scan).ok());
  EXPECT_NEAR(scan.stamp_s, 0.103, 1e-9);
}

// Expects `status` to fail with `code` and to mention every one of `parts`.
void expect_error(const Status& status, StatusCode code, const std::vector<std::string>& parts) {
  EXPECT_EQ(status.code(), code) << status;
  for (const auto& p : parts) EXPECT_NE(status.message().find(p), std::string::npos) << status << " lacks " << p;
}

TEST(KittiOdometry, BadInputNamesFileAndLine) {
  {
    const std::string seq = make_odometry_sequence("kitti_bad_missing");
    fs::remove(fs::path(seq) / "times.txt");
    expect_error(read_kitti_odometry(seq).status(), StatusCode::kNotFound, {"times.txt"});
    fs::remove_all(fs::path(seq) / "velodyne");
    expect_error(read_kitti_odometry(seq).status(), StatusCode::kNotFound, {"velodyne"});
  }
  {
    const std::string seq = make_odometry_sequence("kitti_bad_order");
    write_text(fs::path(seq) / "times.txt", "0.0\n0.2\n0.1\n");
    expect_error(read_kitti_odometry(seq).status(), StatusCode::kInvalidArgument, {"times.txt:3", "not after"});
  }
  {
    const std::string seq = make_odometry_sequence("kitti_bad_count");
    write_text(fs::path(seq) / "times.txt", "0.0\n0.1\n");
    expect_error(read_kitti_odometry(seq).status(), StatusCode::kInvalidArgument, {"times.txt", "2 timestamps", "3"});
  }
  {
    const std::string seq = make_odometry_sequence("kitti_bad_nan");
    write_text(fs::path(seq) / "poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 nan 0 1 0 0 0 0 1 1\n1 0 0 0 0 1 0 0 0 0 1 2\n");
    expect_error(read_kitti_odometry(seq).status(), StatusCode::kInvalidArgument, {"poses.txt:2", "not finite"});
  }
  {
    const std::string seq = make_odometry_sequence("kitti_bad_fields");
    write_text(fs::path(seq) / "poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n1 0 0 0 0 1 0 0 0 0 1 2\n");
    expect_error(read_kitti_odometry(seq).status(), StatusCode::kInvalidArgument, {"poses.txt:2", "expected 12", "11"});
  }
  {
    const std::string seq = make_odometry_sequence("kitti_bad_calib");
    write_text(fs::path(seq) / "calib.txt", "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr: 1 0 0\n");
    expect_error(read_kitti_odometry(seq).status(), StatusCode::kInvalidArgument, {"calib.txt:2", "Tr", "12"});
  }
  {
    const std::string seq = make_odometry_sequence("kitti_bad_bin");
    write_bin(fs::path(seq) / "velodyne" / "000001.bin", small_sweep(5.0f), 6);  // 70 bytes
    auto rec = read_kitti_odometry(seq);
    ASSERT_TRUE(rec.ok()) << rec.status();
    auto imported = import_kitti(*rec, testing::scratch_dir("kitti_bad_bin_out"));
    expect_error(imported.status(), StatusCode::kDataLoss, {"000001.bin", "16"});
  }
}

TEST(KittiRaw, BadInputNamesFileAndLine) {
  {
    const std::string drive = make_raw_drive("kitti_raw_bad_fields");
    write_text(fs::path(drive) / "oxts" / "data" / "0000000001.txt", "49.0 8.4 116.4 0 0 2.0\n");
    expect_error(read_kitti_raw(drive).status(), StatusCode::kInvalidArgument,
                 {"0000000001.txt:1", "expected 30", "found 6"});
  }
  {
    const std::string drive = make_raw_drive("kitti_raw_bad_nan");
    std::string rec = oxts_record(2);
    rec.replace(rec.find("9.81"), 4, "NaN ");
    write_text(fs::path(drive) / "oxts" / "data" / "0000000002.txt", rec);
    expect_error(read_kitti_raw(drive).status(), StatusCode::kInvalidArgument, {"0000000002.txt:1", "not finite"});
  }
  {
    const std::string drive = make_raw_drive("kitti_raw_bad_latitude");
    std::string rec = oxts_record(1);
    rec.replace(0, 2, "95");  // latitude 95.015 deg
    write_text(fs::path(drive) / "oxts" / "data" / "0000000001.txt", rec);
    expect_error(read_kitti_raw(drive).status(), StatusCode::kInvalidArgument, {"0000000001.txt:1", "latitude"});
  }
  {
    const std::string drive = make_raw_drive("kitti_raw_bad_order");
    write_text(fs::path(drive) / "oxts" / "timestamps.txt",
               "2011-09-26 13:02:25.964389445\n2011-09-26 13:02:25.954389445\n2011-09-26 13:02:25.984389445\n");
    expect_error(read_kitti_raw(drive).status(), StatusCode::kInvalidArgument,
                 {"oxts/timestamps.txt:2", "not after"});
  }
  {
    const std::string drive = make_raw_drive("kitti_raw_bad_stamp");
    write_text(fs::path(drive) / "velodyne_points" / "timestamps.txt", "2011-09-26 13:02:26.0\n26.1\n");
    expect_error(read_kitti_raw(drive).status(), StatusCode::kInvalidArgument,
                 {"velodyne_points/timestamps.txt:2", "bad timestamp"});
  }
  {
    const std::string drive = make_raw_drive("kitti_raw_bad_count");
    fs::remove(fs::path(drive) / "oxts" / "data" / "0000000002.txt");
    expect_error(read_kitti_raw(drive).status(), StatusCode::kInvalidArgument,
                 {"oxts/timestamps.txt", "3 timestamps", "has 2"});
  }
  {
    const std::string drive = make_raw_drive("kitti_raw_bad_calib");
    fs::remove(fs::path(drive).parent_path() / "calib_imu_to_velo.txt");
    expect_error(read_kitti_raw(drive).status(), StatusCode::kNotFound, {"calib_imu_to_velo.txt"});
  }
  {
    const std::string drive = make_raw_drive("kitti_raw_bad_missing");
    fs::remove(fs::path(drive) / "oxts" / "timestamps.txt");
    expect_error(read_kitti_raw(drive).status(), StatusCode::kNotFound, {"oxts/timestamps.txt"});
  }
}

TEST(KittiOdometry, RealScansReadAsAFullSequence) {
  const fs::path real = fs::path(FLEETMAP_SHARED_DATA_DIR) / "kitti_format_scans";
  if (!fs::exists(real / "000000.bin")) GTEST_SKIP() << "no real KITTI scans at " << real;
  const fs::path seq = fs::path(testing::scratch_dir("kitti_real")) / "sequences" / "07";
  fs::create_directories(seq / "velodyne");
  for (const char* name : {"000000.bin", "000001.bin", "000002.bin"}) fs::create_symlink(real / name, seq / "velodyne" / name);
  write_text(seq / "times.txt", "0.000000e+00\n1.037263e-01\n2.073780e-01\n");
  write_text(seq / "calib.txt", kCalibTxt);
  // The frames are about 0.7 m apart, driving forward (cam z).
  write_text(seq / "poses.txt",
             "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 0.7\n1 0 0 0 0 1 0 0 0 0 1 1.4\n");
  auto rec = read_kitti_odometry(seq.string());
  ASSERT_TRUE(rec.ok()) << rec.status();
  const std::string out = testing::scratch_dir("kitti_real_out");
  auto result = import_kitti(*rec, out);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->scans, 3u);
  EXPECT_GT(result->points, 300000u);
  // Points beyond every nominal HDL-64E beam (per-laser calibration, motion
  // compensation) are dropped: about 1.1% of these scans, nearly all above +2.6 deg.
  EXPECT_LT(result->dropped_points, result->points / 50) << result->dropped_points << " dropped";
  std::printf("real KITTI scans: %zu points kept, %zu dropped\n", result->points, result->dropped_points);

  auto reader = DatasetReader::open(out);
  ASSERT_TRUE(reader.ok()) << reader.status();
  ASSERT_EQ(reader->scans().size(), 3u);
  ASSERT_EQ(reader->ground_truth().size(), 3u);
  EXPECT_NEAR(reader->ground_truth()[2].position_m.x(), 1.4, 0.02);
  auto stream = reader->stream();
  SensorMessage m;
  double last_stamp = -1.0;
  for (int i = 0; i < 3; ++i) {
    auto more = stream->next(&m);
    ASSERT_TRUE(more.ok() && *more) << more.status();
    const auto& scan = std::get<LidarScan>(m);
    EXPECT_GT(scan.points.size(), 100000u);
    EXPECT_GT(scan.stamp_s, last_stamp);
    // Its first point's sweep start is at most one period before the timestamp.
    EXPECT_LE(scan.stamp_s, rec->scans[static_cast<std::size_t>(i)].reference_s + 1e-6);
    EXPECT_GE(scan.stamp_s, rec->scans[static_cast<std::size_t>(i)].reference_s - 0.1 - 1e-6);
    last_stamp = scan.stamp_s;
    std::vector<int> per_ring(64, 0);
    float max_offset = 0.0f;
    for (const auto& p : scan.points) {
      ++per_ring[p.ring];
      max_offset = std::max(max_offset, p.time_offset_s);
    }
    EXPECT_GT(std::count_if(per_ring.begin(), per_ring.end(), [](int c) { return c > 500; }), 50);
    EXPECT_GT(max_offset, 0.09f);
    EXPECT_LE(max_offset, 0.1f);
  }
  auto more = stream->next(&m);
  ASSERT_TRUE(more.ok());
  EXPECT_FALSE(*more);
}

}  // namespace
}  // namespace fleetmap::dataset
