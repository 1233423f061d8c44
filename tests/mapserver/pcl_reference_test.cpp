// fleetmap's PCD reader/writer and PLY import checked against PCL's own I/O
// (the reference implementation), on the real files in tests/data and on
// files PCL writes. The only test file that includes PCL.
#include <cmath>
#include <cstring>

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>

#include "io_test_util.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "mapserver/pcd_writer.hpp"
#include "mapserver/ply_reader.hpp"

namespace fleetmap {
namespace {

using testing::read_all;
using testing::ScratchDir;
using testing::shared_data;

template <typename PointT>
void expect_same_points(const std::string& path, bool with_intensity) {
  pcl::PointCloud<PointT> reference;
  ASSERT_EQ(pcl::io::loadPCDFile<PointT>(path, reference), 0) << path;
  auto reader = PcdStreamReader::open(path);
  ASSERT_TRUE(reader.ok()) << reader.status();
  auto pts = read_all(**reader, 4096);
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), reference.size()) << path;
  for (std::size_t i = 0; i < pts->size(); ++i) {
    const PointT& r = reference[i];
    const SourcePoint& p = (*pts)[i];
    // Bit-identical floats, or NaN where PCL has NaN.
    if (std::isnan(r.x)) {
      ASSERT_TRUE(std::isnan(p.x)) << "point " << i;
      continue;
    }
    ASSERT_EQ(static_cast<float>(p.x), r.x) << "point " << i;
    ASSERT_EQ(static_cast<float>(p.y), r.y) << "point " << i;
    ASSERT_EQ(static_cast<float>(p.z), r.z) << "point " << i;
    if constexpr (std::is_same_v<PointT, pcl::PointXYZI>) {
      if (with_intensity) {
        ASSERT_EQ(p.intensity, r.intensity) << "point " << i;
      }
    }
  }
}

TEST(PclReference, RealBinaryMapMatchesPcl) {
  const std::string path = shared_data("hdl_map/map2.pcd");
  FLEETMAP_REQUIRE_FILE(path);
  auto reader = PcdStreamReader::open(path);
  ASSERT_TRUE(reader.ok()) << reader.status();
  EXPECT_EQ((*reader)->info().format, "pcd binary");
  EXPECT_EQ((*reader)->info().declared_points, 101080u);
  expect_same_points<pcl::PointXYZI>(path, true);
}

TEST(PclReference, RealBinaryCompressedScansMatchPcl) {
  for (const char* name : {"pcl_ndt_tutorial/room_scan1.pcd", "pcl_ndt_tutorial/room_scan2.pcd"}) {
    const std::string path = shared_data(name);
    FLEETMAP_REQUIRE_FILE(path);
    auto reader = PcdStreamReader::open(path);
    ASSERT_TRUE(reader.ok()) << reader.status();
    EXPECT_EQ((*reader)->info().format, "pcd binary_compressed");
    expect_same_points<pcl::PointXYZ>(path, false);
  }
}

pcl::PointCloud<pcl::PointXYZRGBNormal> many_field_cloud(std::size_t n) {
  pcl::PointCloud<pcl::PointXYZRGBNormal> cloud;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-50.f, 50.f);
  for (std::size_t i = 0; i < n; ++i) {
    pcl::PointXYZRGBNormal p;
    p.x = u(rng);
    p.y = u(rng);
    p.z = u(rng);
    p.r = static_cast<std::uint8_t>(i);
    p.normal_x = 1.f;
    p.curvature = u(rng);
    cloud.push_back(p);
  }
  return cloud;
}

TEST(PclReference, PclWrittenFilesWithPaddingFieldsInEveryFormat) {
  ScratchDir dir;
  const auto cloud = many_field_cloud(5000);
  const std::string ascii = dir.file("a.pcd"), binary = dir.file("b.pcd"), compressed = dir.file("c.pcd");
  ASSERT_EQ(pcl::io::savePCDFileASCII(ascii, cloud), 0);
  ASSERT_EQ(pcl::io::savePCDFileBinary(binary, cloud), 0);
  ASSERT_EQ(pcl::io::savePCDFileBinaryCompressed(compressed, cloud), 0);
  for (const std::string& path : {binary, compressed}) expect_same_points<pcl::PointXYZ>(path, false);
  // ASCII goes through decimal text: compare to what PCL itself reads back.
  expect_same_points<pcl::PointXYZ>(ascii, false);
}

TEST(PclReference, PclReadsOurBinaryPcdWithPaddedCounts) {
  ScratchDir dir;
  const auto src = testing::street_corner_points(777, -30.0, 12.0, 40.0, 5);
  for (bool double_xyz : {false, true}) {
    const std::string path = dir.file(double_xyz ? "d.pcd" : "f.pcd");
    PcdWriterSettings ws;
    ws.double_xyz = double_xyz;
    ws.comments = {"written by a test"};
    auto writer = PcdWriter::create(path, ws);
    ASSERT_TRUE(writer.ok()) << writer.status();
    ASSERT_TRUE((*writer)->write(src.data(), 500).ok());
    ASSERT_TRUE((*writer)->write(src.data() + 500, src.size() - 500).ok());
    ASSERT_TRUE((*writer)->finish().ok());
    EXPECT_FALSE(std::filesystem::exists(path + ".partial"));
    pcl::PCLPointCloud2 blob;
    ASSERT_EQ(pcl::io::loadPCDFile(path, blob), 0);
    EXPECT_EQ(blob.width * blob.height, 777u);
    if (double_xyz) {
      // PCL keeps F8 fields as FLOAT64 (its point types would not convert them).
      ASSERT_EQ(blob.fields.size(), 4u);
      EXPECT_EQ(blob.fields[0].datatype, pcl::PCLPointField::FLOAT64);
      for (std::size_t i = 0; i < 777; ++i) {
        double x = 0.0;
        float intensity = 0.0f;
        std::memcpy(&x, blob.data.data() + i * blob.point_step + blob.fields[0].offset, 8);
        std::memcpy(&intensity, blob.data.data() + i * blob.point_step + blob.fields[3].offset, 4);
        ASSERT_EQ(x, src[i].x);
        ASSERT_EQ(intensity, src[i].intensity);
      }
    } else {
      pcl::PointCloud<pcl::PointXYZI> cloud;
      ASSERT_EQ(pcl::io::loadPCDFile(path, cloud), 0);
      ASSERT_EQ(cloud.size(), 777u);
      for (std::size_t i = 0; i < cloud.size(); ++i) {
        ASSERT_EQ(cloud[i].x, static_cast<float>(src[i].x));
        ASSERT_EQ(cloud[i].intensity, src[i].intensity);
      }
    }
    // And our reader gets the doubles back exactly.
    auto reader = PcdStreamReader::open(path);
    ASSERT_TRUE(reader.ok()) << reader.status();
    auto back = read_all(**reader);
    ASSERT_TRUE(back.ok()) << back.status();
    ASSERT_EQ(back->size(), src.size());
    for (std::size_t i = 0; i < src.size(); ++i) {
      if (double_xyz) {
        ASSERT_EQ((*back)[i].y, src[i].y);
      } else {
        ASSERT_EQ((*back)[i].y, static_cast<double>(static_cast<float>(src[i].y)));
      }
    }
  }
}

TEST(PclReference, PlyThroughPclKeepsPointsAndIntensity) {
  ScratchDir dir;
  pcl::PointCloud<pcl::PointXYZI> cloud;
  for (int i = 0; i < 300; ++i) {
    pcl::PointXYZI p;
    p.x = 0.25f * static_cast<float>(i);
    p.y = -0.5f * static_cast<float>(i);
    p.z = 1.0f;
    p.intensity = static_cast<float>(i % 100);
    cloud.push_back(p);
  }
  const std::string path = dir.file("c.ply");
  ASSERT_EQ(pcl::io::savePLYFileBinary(path, cloud), 0);
  auto stream = open_ply_point_stream(path);
  ASSERT_TRUE(stream.ok()) << stream.status();
  EXPECT_TRUE((*stream)->info().has_intensity);
  auto pts = read_all(**stream, 64);
  ASSERT_TRUE(pts.ok()) << pts.status();
  ASSERT_EQ(pts->size(), 300u);
  for (int i = 0; i < 300; ++i) {
    EXPECT_EQ((*pts)[i].x, 0.25 * i);
    EXPECT_EQ((*pts)[i].y, -0.5 * i);
    EXPECT_EQ((*pts)[i].intensity, static_cast<float>(i % 100));
  }
  testing::write_text(dir.file("bad.ply"), "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nend_header\n1\n2\n");
  EXPECT_FALSE(open_ply_point_stream(dir.file("bad.ply")).ok());
}

}  // namespace
}  // namespace fleetmap
