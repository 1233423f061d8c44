// Minimal PCD (Point Cloud Data, PCL's format v0.7) writing and reading for
// the dataset's clouds, without PCL: prior_map.pcd and truth/current_scene.pcd
// (x y z intensity, float32, binary) and exported scans (x y z intensity
// ring time). Readers accept DATA ascii and binary; binary_compressed files
// are refused with a clear error (use the mapserver importer for those).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap::dataset {

struct PcdField {
  std::string name;
  char type = 'F';  // F float, U unsigned, I signed
  int size = 4;     // bytes
};

struct PcdHeader {
  std::vector<PcdField> fields;
  std::uint64_t points = 0;
  std::string data;  // "ascii", "binary", "binary_compressed"
  std::uint64_t data_offset = 0;  // byte where the data starts
  std::uint64_t file_bytes = 0;
  int field_index(const std::string& name) const;  // -1 when absent
  std::size_t point_bytes() const;
};

// Parses and checks the header; for binary data also that the file holds
// exactly points * point_bytes bytes after it (a truncated file is kDataLoss).
Result<PcdHeader> read_pcd_header(const std::string& path);

struct CloudPoint {
  float x_m = 0.0f;
  float y_m = 0.0f;
  float z_m = 0.0f;
  float intensity = 0.0f;
};

// Accumulates a binary x y z intensity cloud and writes it on finish()
// (the header must state the point count, so the body is kept in memory:
// 16 bytes a point).
class PcdCloudWriter {
 public:
  explicit PcdCloudWriter(std::string path) : path_(std::move(path)) {}
  void add(const CloudPoint& p);
  std::uint64_t size() const { return points_; }
  Status finish();

 private:
  std::string path_;
  std::string body_;
  std::uint64_t points_ = 0;
};

// x y z intensity (F4), ring (U2), time (F4, seconds since the sweep's stamp).
Status write_scan_pcd(const std::string& path, const LidarScan& scan);

// Reads x y z and, if present, intensity (otherwise 0) from an ascii or
// binary PCD whose x/y/z/intensity fields are F4 or F8.
Result<std::vector<CloudPoint>> read_pcd_cloud(const std::string& path);

}  // namespace fleetmap::dataset
