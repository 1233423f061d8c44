// Scan codec: one lidar sweep <-> one self-contained binary record of
// scans.bin (layout in docs/dataset-format.md, "scans.bin").
//
// Why spherical and 8 bytes a point: the bound is an 800 s run at
// 10 Hz with 16 rings x 1800 points = 230.4 M points in 2 GB, i.e. at most
// 8.68 bytes a point before compression. Cartesian int16 x,y,z + intensity
// + ring + uint16 time is 12 bytes (2.76 GB: too big). A spinning lidar
// measures (range, azimuth, beam), so we store exactly that:
//   range     uint16  * range_step_m (file-wide, 2 mm for a 100 m sensor)
//   azimuth   uint16  * 2 pi / 65536           (0.0055 deg)
//   elevation int8    * elevation_step_deg, residual from the ring's nominal
//   intensity uint8   * intensity_step (per scan)
//   time      uint16  * time_step_s (per scan, ~1.5 us for a 100 ms sweep)
// and the ring implicitly: points are grouped by ring, with a count per ring
// in the record header. 230.4 M x 8 B = 1.84 GB worst case without
// compression; zstd per record (optional) takes it lower. Worst-case
// quantization error at 100 m: 1 mm range, 4.8 mm azimuth, 4.4 mm elevation.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap::dataset {

inline constexpr std::size_t kBytesPerEncodedPoint = 8;
inline constexpr std::size_t kScanRecordHeaderBytes = 40;  // before the ring counts

struct ScanQuantization {
  double range_step_m = 0.002;
  double elevation_step_deg = 0.005;
  std::vector<double> ring_elevations_deg;  // nominal elevation per ring

  // Steps that fit `max_range_m` into uint16 with at least 1 mm resolution.
  static ScanQuantization for_sensor(double max_range_m, std::vector<double> ring_elevations_deg);
  double max_range_m() const { return range_step_m * 65535.0; }
};

struct ScanEncodeOptions {
  bool compress = true;  // zstd per record; stored raw when it would not shrink
  int zstd_level = 3;
};

// Encodes `scan` (points in the lidar frame, any order) into a record. Points
// are grouped by ring, keeping their relative order within a ring. Fails with
// kInvalidArgument for a ring out of range, a non-finite value, a range beyond
// the quantization, or an elevation too far from its ring's nominal one.
Result<std::string> encode_scan_record(const LidarScan& scan, std::uint32_t scan_index,
                                       const ScanQuantization& quantization, const ScanEncodeOptions& options);

struct ScanRecordHeader {
  std::uint32_t scan_index = 0;
  double stamp_s = 0.0;
  std::uint32_t point_count = 0;
  std::uint32_t stored_bytes = 0;  // whole record, header included
};

// Reads only the header (cheap; for validation and `dataset info`).
Result<ScanRecordHeader> peek_scan_record(std::string_view record);

// Decodes a record into `out` (its point vector is reused, so a replay loop
// does not reallocate points per scan). Verifies the checksum; kDataLoss when
// the bytes are corrupt.
Status decode_scan_record(std::string_view record, const ScanQuantization& quantization, LidarScan* out);

}  // namespace fleetmap::dataset
