// The scan codec against its specification: quantization error bounds,
// ring grouping, compression transparency, errors, and the 2 GB size bound
// of the issue (800 s x 10 Hz x 16 rings x 1800 points).
#include "tools/dataset/scan_codec.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "tests/dataset/dataset_test_util.hpp"
#include "tools/dataset/scan_file.hpp"

namespace fleetmap::dataset {
namespace {

using testing::synthetic_scan;

ScanQuantization quantization_16() {
  return ScanQuantization::for_sensor(100.0, make_16_beam_ring_model().elevations_deg);
}

// Reference ordering: stable grouping by ring (what the codec promises).
std::vector<LidarPoint> grouped_by_ring(const LidarScan& scan, int rings) {
  std::vector<LidarPoint> out;
  for (int r = 0; r < rings; ++r) {
    for (const LidarPoint& p : scan.points) {
      if (p.ring == r) out.push_back(p);
    }
  }
  return out;
}

TEST(ScanCodec, RoundTripStaysWithinTheQuantizationBounds) {
  const ScanQuantization q = quantization_16();
  EXPECT_DOUBLE_EQ(q.range_step_m, 0.002);  // 100 m sensor -> 2 mm steps, 131 m reach
  const LidarScan scan = synthetic_scan(12.5, 1);
  auto record = encode_scan_record(scan, 0, q, {});
  ASSERT_TRUE(record.ok()) << record.status();
  LidarScan decoded;
  ASSERT_TRUE(decode_scan_record(*record, q, &decoded).ok());
  EXPECT_EQ(decoded.stamp_s, 12.5);
  const std::vector<LidarPoint> expected = grouped_by_ring(scan, 16);
  ASSERT_EQ(decoded.points.size(), expected.size());
  const double az_step = 2.0 * 3.14159265358979323846 / 65536.0;
  const double el_step = q.elevation_step_deg * 3.14159265358979323846 / 180.0;
  double worst_ratio = 0.0;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    const LidarPoint& a = expected[i];
    const LidarPoint& b = decoded.points[i];
    ASSERT_EQ(a.ring, b.ring);
    const Eigen::Vector3d pa(a.x_m, a.y_m, a.z_m), pb(b.x_m, b.y_m, b.z_m);
    const double r = pa.norm();
    // Half a step on each axis of (range, azimuth, elevation), plus float rounding.
    const double bound = 0.5 * q.range_step_m + r * 0.5 * (az_step + el_step) + 1e-5 * r;
    const double err = (pa - pb).norm();
    worst_ratio = std::max(worst_ratio, err / bound);
    ASSERT_LE(err, bound) << "point " << i << " at range " << r;
    EXPECT_NEAR(a.intensity, b.intensity, 0.5 * 255.0 / 255.0 + 1e-3);
    EXPECT_NEAR(a.time_offset_s, b.time_offset_s, 0.5 * 0.1 / 65535.0 + 1e-7);
  }
  EXPECT_GT(worst_ratio, 0.05);  // the bound is not vacuous
}

TEST(ScanCodec, CompressionIsTransparentAndShrinksRecords) {
  const ScanQuantization q = quantization_16();
  const LidarScan scan = synthetic_scan(0.0, 2, 1800);
  auto raw = encode_scan_record(scan, 3, q, {false, 3});
  auto packed = encode_scan_record(scan, 3, q, {true, 3});
  ASSERT_TRUE(raw.ok() && packed.ok());
  EXPECT_EQ(raw->size(), kScanRecordHeaderBytes + 4 * 16 + scan.points.size() * kBytesPerEncodedPoint);
  EXPECT_LT(packed->size(), raw->size());
  LidarScan a, b;
  ASSERT_TRUE(decode_scan_record(*raw, q, &a).ok());
  ASSERT_TRUE(decode_scan_record(*packed, q, &b).ok());
  ASSERT_EQ(a.points.size(), b.points.size());
  for (std::size_t i = 0; i < a.points.size(); ++i) {
    EXPECT_EQ(a.points[i].x_m, b.points[i].x_m);
    EXPECT_EQ(a.points[i].time_offset_s, b.points[i].time_offset_s);
  }
}

TEST(ScanCodec, EmptyScanRoundTrips) {
  const ScanQuantization q = quantization_16();
  LidarScan empty;
  empty.stamp_s = 4.0;
  auto record = encode_scan_record(empty, 0, q, {});
  ASSERT_TRUE(record.ok());
  LidarScan out = synthetic_scan(0.0, 3);
  ASSERT_TRUE(decode_scan_record(*record, q, &out).ok());
  EXPECT_TRUE(out.points.empty());
  EXPECT_EQ(out.stamp_s, 4.0);
}

TEST(ScanCodec, RejectsPointsItCannotRepresent) {
  const ScanQuantization q = quantization_16();
  LidarScan scan = synthetic_scan(0.0, 4, 10);
  LidarScan bad = scan;
  bad.points[3].ring = 16;
  EXPECT_EQ(encode_scan_record(bad, 0, q, {}).status().code(), StatusCode::kInvalidArgument);
  bad = scan;
  bad.points[2].x_m = std::nanf("");
  EXPECT_EQ(encode_scan_record(bad, 0, q, {}).status().code(), StatusCode::kInvalidArgument);
  bad = scan;
  bad.points[0].x_m *= 3.0f;  // beyond 131 m, or off its ring's elevation
  bad.points[0].y_m *= 3.0f;
  bad.points[0].z_m *= 3.0f;
  bad.points[0].x_m += 200.0f;
  EXPECT_EQ(encode_scan_record(bad, 0, q, {}).status().code(), StatusCode::kInvalidArgument);
  bad = scan;
  bad.points[1].z_m += 5.0f;  // far off its ring's elevation
  auto st = encode_scan_record(bad, 0, q, {}).status();
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("elevation"), std::string::npos) << st;
  bad = scan;
  bad.points[1].time_offset_s = -0.01f;
  EXPECT_EQ(encode_scan_record(bad, 0, q, {}).status().code(), StatusCode::kInvalidArgument);
}

TEST(ScanCodec, DetectsCorruptRecords) {
  const ScanQuantization q = quantization_16();
  auto record = encode_scan_record(synthetic_scan(0.0, 5), 0, q, {});
  ASSERT_TRUE(record.ok());
  LidarScan out;
  for (std::size_t at : {std::size_t{9}, std::size_t{50}, record->size() / 2, record->size() - 1}) {
    std::string flipped = *record;
    flipped[at] = static_cast<char>(flipped[at] ^ 0x10);
    const Status s = decode_scan_record(flipped, q, &out);
    EXPECT_EQ(s.code(), StatusCode::kDataLoss) << "byte " << at << ": " << s;
  }
  EXPECT_EQ(decode_scan_record(record->substr(0, record->size() - 3), q, &out).code(), StatusCode::kDataLoss);
  EXPECT_EQ(decode_scan_record(record->substr(0, 10), q, &out).code(), StatusCode::kDataLoss);
}

// The bound: an 800 s run at full 16-beam resolution (1800 points a
// ring) must fit in 2 GB. Computed from the real record size of a full sweep
// stored without compression (the worst case: zstd only makes it smaller).
TEST(ScanCodec, FullResolution800SecondRunFitsInTwoGigabytes) {
  const ScanQuantization q = quantization_16();
  LidarScan full = synthetic_scan(0.0, 6, 1800);
  full.points.clear();
  const LidarScan dense = synthetic_scan(0.0, 6, 1800);
  // Every ray returns: 16 x 1800 points.
  for (int c = 0; c < 1800; ++c) {
    for (int ring = 0; ring < 16; ++ring) {
      LidarPoint p = dense.points[0];
      const double el = (-15.0 + 2.0 * ring) * 3.14159265358979323846 / 180.0;
      const double az = 2.0 * 3.14159265358979323846 * c / 1800.0;
      p.x_m = static_cast<float>(50.0 * std::cos(el) * std::cos(az));
      p.y_m = static_cast<float>(50.0 * std::cos(el) * std::sin(az));
      p.z_m = static_cast<float>(50.0 * std::sin(el));
      p.ring = static_cast<std::uint16_t>(ring);
      p.time_offset_s = static_cast<float>(0.1 * c / 1800.0);
      full.points.push_back(p);
    }
  }
  ASSERT_EQ(full.points.size(), 28800u);
  auto record = encode_scan_record(full, 0, q, {false, 0});
  ASSERT_TRUE(record.ok());
  const std::uint64_t scans = 800 * 10;
  const std::uint64_t file_header = 32 + 8 * 16;
  const std::uint64_t total = file_header + scans * record->size() + kScanIndexHeaderBytes + scans * kScanIndexEntryBytes;
  EXPECT_EQ(record->size(), 40u + 64u + 28800u * 8u);
  EXPECT_LT(total, 2'000'000'000ull) << total << " bytes";  // 1.84 GB
  // The naive layout (int16 xyz + u8 intensity + u8 ring + u16 time = 12 B) would not fit.
  EXPECT_GT(scans * 28800ull * 12ull, 2'000'000'000ull);
}

}  // namespace
}  // namespace fleetmap::dataset
