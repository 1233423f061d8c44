// Scan preparation shared by the map methods: de-skew a sweep with the
// sensor's motion, drop returns outside the range limits, downsample.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "localizer/scan_stage_times.hpp"
#include "localizer/sensor_data.hpp"

namespace fleetmap {

struct ScanFilterSettings {
  double min_range_m = 1.0;  // the robot's own body and very near clutter
  // The sensor's own limit (VLP-16: 100 m). The far returns are few, but on
  // a street lined by plain walls they are the only ones that see anything
  // along it (the buildings across the next junction): cutting them at 80 m
  // left a ~60 m stretch of the simulated loop with no along-track
  // information at all.
  double max_range_m = 100.0;
  double leaf_size_m = 0.6;  // voxel-grid downsampling of the source
  bool deskew = true;
};

// Points in the sensor frame at stamp_s + reference_offset_s (de-skewed
// with the given sensor twist when settings.deskew), range-filtered and
// downsampled. Adds its time to times.deskew_s and times.downsample_s.
std::vector<Eigen::Vector3f> prepare_scan(const LidarScan& scan, const ScanFilterSettings& settings,
                                          double sweep_period_s, const Eigen::Vector3d& linear_sensor_mps,
                                          const Eigen::Vector3d& angular_sensor_radps, double reference_offset_s,
                                          ScanStageTimes& times);

}  // namespace fleetmap
