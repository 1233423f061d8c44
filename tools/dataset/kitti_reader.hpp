// KITTI velodyne scans (.bin: N x 4 float32 x, y, z, reflectance, in the
// lidar frame; the layout of the KITTI odometry and raw benchmarks, Geiger
// et al., IJRR 2013) read into fleetmap's LidarScan.
//
// KITTI stores neither ring nor time. They are recovered:
//  - ring: the nearest nominal beam elevation of a ring model (the HDL-64E's
//    by default: 32 upper lasers +2..-8.33 deg at 1/3 deg, 32 lower lasers
//    -8.83..-24.33 deg at 1/2 deg, per Velodyne's manual);
//  - time offset: from the azimuth, assuming the sensor turns clockwise seen
//    from above (as Velodynes do) starting at the first point's azimuth,
//    over `sweep_period_s`. An estimate: KITTI's own scans are already
//    motion-compensated in part, so treat it as approximate.
// Reflectance (0..1) becomes intensity 0..255.
#pragma once

#include <cstdint>
#include <string>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"
#include "tools/dataset/dataset_metadata.hpp"

namespace fleetmap::dataset {

// The Velodyne HDL-64E S2 of the KITTI car, as a ring model (ascending).
LidarRingModel hdl64e_ring_model();

struct KittiScanOptions {
  LidarRingModel rings = hdl64e_ring_model();
  double sweep_period_s = 0.1;
  double stamp_s = 0.0;
  bool skip_zero_points = true;  // (0, 0, 0) rows are "no return" in some exports
  // A sweep of the HDL-64E is about 2 MB; a larger file is refused before it is read.
  std::uint64_t max_file_bytes = std::uint64_t{64} << 20;
};

// Reads one .bin. kNotFound for a missing file; kDataLoss when its size is not
// a multiple of 16 bytes (truncated); kInvalidArgument naming the point for
// NaN / infinite values, and for a file over max_file_bytes.
Result<LidarScan> read_kitti_bin(const std::string& path, const KittiScanOptions& options = {});

// Index of the ring whose nominal elevation is nearest (binary search).
int nearest_ring(const LidarRingModel& rings, double elevation_deg);

}  // namespace fleetmap::dataset
