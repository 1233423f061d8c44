// Writer -> reader round trip, the merged stream's order, and seeking.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "mapserver/pcd_stream_reader.hpp"
#include "tests/dataset/dataset_test_util.hpp"
#include "tests/mapserver/io_test_util.hpp"
#include "tools/dataset/dataset_reader.hpp"
#include "tools/dataset/pcd_io.hpp"
#include "tools/dataset/sensor_csv.hpp"

namespace fleetmap::dataset {
namespace {

using testing::scratch_dir;
using testing::write_synthetic_dataset;

TEST(DatasetRoundTrip, ReaderReturnsWhatTheWriterWrote) {
  const std::string dir = scratch_dir("roundtrip");
  const auto counts = write_synthetic_dataset(dir);
  auto reader = DatasetReader::open(dir);
  ASSERT_TRUE(reader.ok()) << reader.status();
  const DatasetMetadata& m = reader->metadata();
  EXPECT_EQ(m.description, "synthetic test dataset");
  EXPECT_DOUBLE_EQ(m.origin.lat_deg, 39.79);
  EXPECT_EQ(m.lidar.ring_count(), 16);
  EXPECT_EQ(m.lidar.points_per_ring(), 1800);
  EXPECT_EQ(m.scenario.seed, 0xFFFFFFFFFFFFFFFFull);
  EXPECT_DOUBLE_EQ(m.lidar_to_base.translation_m.z(), 1.05);
  EXPECT_DOUBLE_EQ(m.noise.at("imu").at("gyro_noise_density_radps_sqrthz"), 1.7e-4);

  ASSERT_EQ(reader->imu().size(), counts.imu);
  ASSERT_EQ(reader->gnss().size(), counts.gnss);
  ASSERT_EQ(reader->wheel().size(), counts.wheel);
  ASSERT_EQ(reader->ground_truth().size(), counts.truth);
  ASSERT_EQ(reader->scans().size(), counts.scans);
  EXPECT_NEAR(reader->imu()[150].linear_acceleration_mps2.z(), 9.80665 + 0.15, 1e-8);
  EXPECT_NEAR(reader->gnss()[7].lat_deg, 39.79 + 7e-6, 1e-10);
  EXPECT_NEAR(reader->gnss()[7].lon_deg, 116.50 - 14e-6, 1e-10);
  EXPECT_NEAR(reader->wheel()[40].speed_mps, 1.54, 1e-9);
  const PoseStamped& p = reader->ground_truth()[100];
  EXPECT_NEAR(p.position_m.x(), 1.5, 1e-4);
  EXPECT_NEAR(Eigen::AngleAxisd(p.orientation).angle(), 0.4, 1e-8);

  // The TUM file says the same, in evo's format.
  auto tum = read_tum(reader->path(files::kGroundTruthTum));
  ASSERT_TRUE(tum.ok()) << tum.status();
  ASSERT_EQ(tum->size(), counts.truth);
  EXPECT_NEAR((*tum)[100].position_m.x(), 1.5, 1e-4);

  auto scan = reader->scans().read(7);
  ASSERT_TRUE(scan.ok()) << scan.status();
  EXPECT_DOUBLE_EQ(scan->stamp_s, 0.7);
  EXPECT_EQ(scan->points.size(), testing::synthetic_scan(0.7, 107).points.size());
  EXPECT_TRUE(reader->truth_regions_json().has_value());
}

TEST(DatasetRoundTrip, StreamIsTimeOrderedAndComplete) {
  const std::string dir = scratch_dir("stream");
  const auto counts = write_synthetic_dataset(dir);
  auto reader = DatasetReader::open(dir);
  ASSERT_TRUE(reader.ok()) << reader.status();
  StreamOptions options;
  options.ground_truth = true;
  auto stream = reader->stream(options);
  SensorMessage msg;
  std::size_t per_kind[kSensorKindCount] = {};
  double last = -1.0;
  int last_kind = -1;
  while (true) {
    auto more = stream->next(&msg);
    ASSERT_TRUE(more.ok()) << more.status();
    if (!*more) break;
    const double t = stamp_of(msg);
    const int kind = static_cast<int>(kind_of(msg));
    ASSERT_GE(t, last);
    if (t == last) {
      ASSERT_GT(kind, last_kind);  // ties broken by kind order
    }
    last = t;
    last_kind = kind;
    ++per_kind[kind];
  }
  EXPECT_EQ(per_kind[static_cast<int>(SensorKind::kImu)], counts.imu);
  EXPECT_EQ(per_kind[static_cast<int>(SensorKind::kGnss)], counts.gnss);
  EXPECT_EQ(per_kind[static_cast<int>(SensorKind::kWheel)], counts.wheel);
  EXPECT_EQ(per_kind[static_cast<int>(SensorKind::kLidar)], counts.scans);
  EXPECT_EQ(per_kind[static_cast<int>(SensorKind::kGroundTruth)], counts.truth);

  // Without ground truth (the default) none is delivered.
  auto plain = reader->stream();
  std::size_t truth_seen = 0;
  while (*plain->next(&msg)) truth_seen += kind_of(msg) == SensorKind::kGroundTruth;
  EXPECT_EQ(truth_seen, 0u);
}

TEST(DatasetRoundTrip, SeekYieldsTheSuffixOfTheFullStream) {
  const std::string dir = scratch_dir("seek");
  write_synthetic_dataset(dir);
  auto reader = DatasetReader::open(dir);
  ASSERT_TRUE(reader.ok()) << reader.status();
  std::vector<std::pair<double, int>> all;
  auto stream = reader->stream();
  SensorMessage msg;
  while (*stream->next(&msg)) all.emplace_back(stamp_of(msg), static_cast<int>(kind_of(msg)));
  for (double t : {0.0, 0.55, 1.2, 1.999, 5.0}) {
    ASSERT_TRUE(stream->seek(t).ok());
    std::vector<std::pair<double, int>> suffix;
    while (*stream->next(&msg)) suffix.emplace_back(stamp_of(msg), static_cast<int>(kind_of(msg)));
    std::vector<std::pair<double, int>> expected;
    for (const auto& e : all) {
      if (e.first >= t) expected.push_back(e);
    }
    EXPECT_EQ(suffix, expected) << "seek " << t;
  }
  // Scans delivered at sweep end: a sweep stamped 0.5 comes after the IMU sample at 0.59.
  StreamOptions at_end;
  at_end.scans_at_sweep_end = true;
  auto causal = reader->stream(at_end);
  ASSERT_TRUE(causal->seek(0.6).ok());
  ASSERT_TRUE(*causal->next(&msg));
  EXPECT_EQ(kind_of(msg), SensorKind::kImu);
  bool found = false;
  while (*causal->next(&msg)) {
    if (kind_of(msg) == SensorKind::kLidar) {
      EXPECT_NEAR(stamp_of(msg), 0.5, 1e-12);  // stamp stays the sweep start
      found = true;
      break;
    }
  }
  EXPECT_TRUE(found);
}

TEST(DatasetRoundTrip, ScanExportsAsPcdWithRingAndTime) {
  const std::string dir = scratch_dir("export");
  write_synthetic_dataset(dir);
  auto reader = DatasetReader::open(dir);
  ASSERT_TRUE(reader.ok());
  auto scan = reader->scans().read(3);
  ASSERT_TRUE(scan.ok());
  const std::string pcd = dir + "/scan3.pcd";
  ASSERT_TRUE(write_scan_pcd(pcd, *scan).ok());
  auto header = read_pcd_file_header(pcd);
  ASSERT_TRUE(header.ok()) << header.status();
  EXPECT_EQ(header->points, scan->points.size());
  const auto ring = header->find_field("ring");
  const auto time = header->find_field("time");
  ASSERT_TRUE(ring.has_value());
  ASSERT_TRUE(time.has_value());
  EXPECT_EQ(header->fields[*ring].type, 'U');
  EXPECT_EQ(header->fields[*ring].size, 2u);
  EXPECT_EQ(header->row_bytes, 22u);

  auto pcd_reader = PcdStreamReader::open(pcd);
  ASSERT_TRUE(pcd_reader.ok()) << pcd_reader.status();
  std::vector<SourcePoint> cloud(scan->points.size() + 1);
  auto n = (*pcd_reader)->read(cloud.data(), cloud.size());
  ASSERT_TRUE(n.ok()) << n.status();
  ASSERT_EQ(*n, scan->points.size());
  EXPECT_EQ(static_cast<float>(cloud[10].x), scan->points[10].x_m);
  EXPECT_EQ(cloud[10].intensity, scan->points[10].intensity);

  // ring and time, straight from the binary rows (x y z intensity = 16 bytes first).
  const std::string bytes = fleetmap::testing::read_bytes(pcd);
  const char* row10 = bytes.data() + header->data_offset + 10 * header->row_bytes;
  std::uint16_t ring10 = 0;
  float time10 = 0.0f;
  std::memcpy(&ring10, row10 + 16, 2);
  std::memcpy(&time10, row10 + 18, 4);
  EXPECT_EQ(ring10, scan->points[10].ring);
  EXPECT_EQ(time10, scan->points[10].time_offset_s);
}

}  // namespace
}  // namespace fleetmap::dataset
