// Parsers for the KITTI benchmarks' small text files (Geiger et al., "Vision
// meets Robotics: The KITTI Dataset", IJRR 2013, and the raw-data devkit):
// whitespace-separated number rows, "KEY: v v v" calibration files and
// "YYYY-MM-DD HH:MM:SS.fffffffff" timestamps. Every error names file:line.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "storage/status.hpp"

namespace fleetmap::dataset::kitti {

// A wall-clock instant with KITTI's nanosecond digits kept exactly (a double
// of Unix seconds keeps only ~0.2 us).
struct WallTime {
  std::int64_t unix_s = 0;
  std::int64_t nanos = 0;  // 0..999,999,999

  double unix_seconds() const { return static_cast<double>(unix_s) + 1e-9 * static_cast<double>(nanos); }
  // this - other, in seconds.
  double seconds_since(const WallTime& other) const {
    return static_cast<double>(unix_s - other.unix_s) + 1e-9 * static_cast<double>(nanos - other.nanos);
  }
  bool operator<(const WallTime& o) const { return unix_s != o.unix_s ? unix_s < o.unix_s : nanos < o.nanos; }
};

// "2011-09-26 13:02:25.964389445" (UTC; 0..9 fraction digits). `where` is
// "file:line" for the error.
Result<WallTime> parse_wall_time(const std::string& text, const std::string& where);

// A timestamps.txt: one WallTime a line, strictly increasing. Blank lines at
// the end are ignored.
Result<std::vector<WallTime>> read_wall_times(const std::string& path);

// An odometry times.txt: one number of seconds a line, finite, strictly increasing.
Result<std::vector<double>> read_seconds(const std::string& path);

// Rows of exactly `fields` finite numbers each (poses.txt: 12, an OXTS
// record: 30). Blank lines at the end are ignored; any other short, long,
// non-numeric or NaN row is an error naming file:line.
Result<std::vector<std::vector<double>>> read_number_rows(const std::string& path, int fields);

// "KEY: v v v ..." lines (calib.txt, calib_imu_to_velo.txt). Lines whose
// values are not all numbers (e.g. "calib_time: 15-Mar-2012 11:37:16") are
// kept out; a key listed in `required` with the wrong count is an error.
Result<std::map<std::string, std::vector<double>>> read_calibration(
    const std::string& path, const std::map<std::string, int>& required);

// A 3x4 row-major [R | t] as an isometry (R re-orthonormalized: KITTI prints
// 6-9 significant digits, so R is orthonormal only to ~1e-6).
Eigen::Isometry3d isometry_from_3x4(const std::vector<double>& v, std::size_t first = 0);
Eigen::Isometry3d isometry_from_r_t(const std::vector<double>& r9, const std::vector<double>& t3);

// The regular files of `dir` whose names end in `extension`, sorted by name
// (KITTI numbers them 000000.bin, 0000000000.txt, ...). kNotFound when `dir`
// does not exist.
Result<std::vector<std::string>> list_files(const std::string& dir, const std::string& extension);

bool is_regular_file(const std::string& path);

}  // namespace fleetmap::dataset::kitti
