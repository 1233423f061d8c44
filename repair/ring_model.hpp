// RingModel: the beam geometry of a spinning multi-beam lidar, as data.
//
// LOAM's feature extraction works along each ring (one laser's sweep), so it
// needs to know which ring a point belongs to and how finely a ring is
// sampled in azimuth. Nothing here is a constant for one sensor: the
// description comes from the dataset metadata (tools/dataset's
// LidarRingModel carries the same fields), is derived from a scan whose
// points carry ring ids, or is written down from a datasheet (KITTI's
// HDL-64E) and then used to assign rings by elevation to scans without them.
//
// Conventions (localizer/sensor_data.hpp): ring 0 = lowest elevation, the
// elevation of a point is atan2(z, hypot(x, y)) in the lidar frame, azimuth
// is atan2(y, x) (counter-clockwise from x).
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"

namespace fleetmap {

class RingModel {
 public:
  RingModel() = default;

  // kInvalidArgument unless there are 1..65535 elevations, strictly
  // ascending, inside (-90, 90) degrees, and 0 < azimuth resolution <= 10 deg.
  static Result<RingModel> create(std::vector<double> elevations_deg, double azimuth_resolution_deg);

  // `rings` elevations evenly spaced over [min, max] (a VLP-16: 16, -15, 15).
  static Result<RingModel> uniform(int rings, double elevation_min_deg, double elevation_max_deg,
                                   double azimuth_resolution_deg);

  // The model of the sensor that produced `scan`, whose points carry ring
  // ids: the elevation of each ring is the median elevation of its points,
  // the azimuth resolution the median gap between azimuth-sorted points of a
  // ring. kInvalidArgument when a ring id in [0, max ring] has no points or
  // the medians are not strictly ascending (the ids are not beam order).
  static Result<RingModel> derive_from_scan(const LidarScan& scan);

  // The median azimuth gap between neighbouring points of a ring, over all
  // rings of `scan` (whose ring ids must be meaningful). Useful after
  // assign_rings for a scan whose sampling is not in any metadata.
  static Result<double> estimate_azimuth_resolution_deg(const LidarScan& scan);

  int ring_count() const { return static_cast<int>(elevations_rad_.size()); }
  const std::vector<double>& elevations_rad() const { return elevations_rad_; }
  double elevation_deg(int ring) const;
  double azimuth_resolution_rad() const { return azimuth_resolution_rad_; }
  double azimuth_resolution_deg() const;
  // Columns of the range image: one per azimuth step over 360 degrees.
  int column_count() const { return column_count_; }

  // The ring whose elevation is nearest the point's, or nullopt when the
  // point is further than half a ring gap outside the fan (or not finite, or
  // at the origin).
  std::optional<std::uint16_t> ring_of(const Eigen::Vector3f& p_lidar) const;

  // Overwrites every point's ring id from its elevation; points outside the
  // fan are removed. Returns how many were removed.
  std::size_t assign_rings(LidarScan& scan) const;

  // The range-image column of an azimuth in (-pi, pi]: floor((az + pi) / step).
  int column_of(float azimuth_rad) const;

 private:
  std::vector<double> elevations_rad_;
  std::vector<double> boundaries_rad_;  // midpoints between rings, size = rings - 1
  double below_limit_rad_ = 0.0;        // lowest accepted elevation
  double above_limit_rad_ = 0.0;        // highest accepted elevation
  double azimuth_resolution_rad_ = 0.0;
  int column_count_ = 0;
};

}  // namespace fleetmap
