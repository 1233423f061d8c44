#include "localizer/scan_preparation.hpp"

#include <chrono>

#include "localizer/deskew.hpp"
#include "localizer/voxel_downsample.hpp"

namespace fleetmap {

std::vector<Eigen::Vector3f> prepare_scan(const LidarScan& scan, const ScanFilterSettings& settings,
                                          double sweep_period_s, const Eigen::Vector3d& linear_sensor_mps,
                                          const Eigen::Vector3d& angular_sensor_radps, double reference_offset_s,
                                          ScanStageTimes& times) {
  const LidarScan* source = &scan;
  Result<LidarScan> deskewed = Status(StatusCode::kUnavailable, "not deskewed");
  auto stage_start = std::chrono::steady_clock::now();
  if (settings.deskew) {
    deskewed = deskew_scan(scan, SweepMotion::from_velocity(linear_sensor_mps, angular_sensor_radps, sweep_period_s),
                           reference_offset_s);
    if (deskewed.ok()) source = &deskewed.value();
  }
  times.deskew_s += seconds_since(stage_start);
  stage_start = std::chrono::steady_clock::now();
  std::vector<Eigen::Vector3f> points;
  points.reserve(source->points.size());
  const float min2 = static_cast<float>(settings.min_range_m * settings.min_range_m);
  const float max2 = static_cast<float>(settings.max_range_m * settings.max_range_m);
  for (const LidarPoint& p : source->points) {
    const Eigen::Vector3f v(p.x_m, p.y_m, p.z_m);
    if (!v.allFinite()) continue;
    const float r2 = v.squaredNorm();
    if (r2 < min2 || r2 > max2) continue;
    points.push_back(v);
  }
  auto down = voxel_downsample(points, settings.leaf_size_m);
  times.downsample_s += seconds_since(stage_start);
  return down.ok() ? std::move(down).value() : points;
}

}  // namespace fleetmap
