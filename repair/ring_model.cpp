#include "repair/ring_model.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace fleetmap {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDegToRad = kPi / 180.0;

double median_in_place(std::vector<double>& v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

float elevation_of(const LidarPoint& p) {
  return std::atan2(p.z_m, std::hypot(p.x_m, p.y_m));
}

// Azimuth gaps between neighbouring points of each ring, pooled.
std::vector<double> azimuth_gaps(const LidarScan& scan, int rings) {
  std::vector<std::vector<double>> azimuths(static_cast<std::size_t>(rings));
  for (const LidarPoint& p : scan.points) {
    if (p.ring >= rings || !std::isfinite(p.x_m) || !std::isfinite(p.y_m)) continue;
    azimuths[p.ring].push_back(std::atan2(static_cast<double>(p.y_m), static_cast<double>(p.x_m)));
  }
  std::vector<double> gaps;
  for (auto& ring : azimuths) {
    std::sort(ring.begin(), ring.end());
    for (std::size_t i = 1; i < ring.size(); ++i) {
      const double gap = ring[i] - ring[i - 1];
      // Equal azimuths are duplicates (dual return), not a resolution.
      if (gap > 1e-6) gaps.push_back(gap);
    }
  }
  return gaps;
}

}  // namespace

Result<RingModel> RingModel::create(std::vector<double> elevations_deg, double azimuth_resolution_deg) {
  if (elevations_deg.empty() || elevations_deg.size() > 65535) {
    return InvalidArgument("ring model: need 1..65535 ring elevations, got " + std::to_string(elevations_deg.size()));
  }
  for (std::size_t i = 0; i < elevations_deg.size(); ++i) {
    const double e = elevations_deg[i];
    if (!std::isfinite(e) || e <= -90.0 || e >= 90.0) {
      return InvalidArgument("ring model: elevation of ring " + std::to_string(i) + " outside (-90, 90) deg");
    }
    if (i > 0 && !(e > elevations_deg[i - 1])) {
      return InvalidArgument("ring model: elevations must be strictly ascending (ring 0 lowest); ring " +
                             std::to_string(i) + " is not above ring " + std::to_string(i - 1));
    }
  }
  if (!std::isfinite(azimuth_resolution_deg) || azimuth_resolution_deg <= 0.0 || azimuth_resolution_deg > 10.0) {
    return InvalidArgument("ring model: azimuth resolution must be in (0, 10] deg");
  }
  RingModel model;
  for (const double e : elevations_deg) model.elevations_rad_.push_back(e * kDegToRad);
  const auto& el = model.elevations_rad_;
  double widest_gap = 0.0;
  for (std::size_t i = 1; i < el.size(); ++i) {
    model.boundaries_rad_.push_back(0.5 * (el[i] + el[i - 1]));
    widest_gap = std::max(widest_gap, el[i] - el[i - 1]);
  }
  // A single-ring sensor accepts +-0.5 deg around its beam.
  const double margin = el.size() > 1 ? 0.5 * widest_gap : 0.5 * kDegToRad;
  model.below_limit_rad_ = el.front() - margin;
  model.above_limit_rad_ = el.back() + margin;
  model.azimuth_resolution_rad_ = azimuth_resolution_deg * kDegToRad;
  model.column_count_ = static_cast<int>(std::ceil(2.0 * kPi / model.azimuth_resolution_rad_ - 1e-9));
  return model;
}

Result<RingModel> RingModel::uniform(int rings, double elevation_min_deg, double elevation_max_deg,
                                     double azimuth_resolution_deg) {
  if (rings < 1) return InvalidArgument("ring model: need at least one ring");
  if (rings > 1 && !(elevation_max_deg > elevation_min_deg)) {
    return InvalidArgument("ring model: max elevation must exceed min elevation");
  }
  std::vector<double> elevations(static_cast<std::size_t>(rings));
  for (int i = 0; i < rings; ++i) {
    elevations[static_cast<std::size_t>(i)] =
        rings == 1 ? elevation_min_deg
                   : elevation_min_deg + (elevation_max_deg - elevation_min_deg) * i / (rings - 1);
  }
  return create(std::move(elevations), azimuth_resolution_deg);
}

Result<RingModel> RingModel::derive_from_scan(const LidarScan& scan) {
  int rings = 0;
  for (const LidarPoint& p : scan.points) rings = std::max(rings, p.ring + 1);
  if (rings == 0) return InvalidArgument("ring model: scan has no points");
  std::vector<std::vector<double>> per_ring(static_cast<std::size_t>(rings));
  for (const LidarPoint& p : scan.points) {
    if (!std::isfinite(p.x_m) || !std::isfinite(p.y_m) || !std::isfinite(p.z_m)) continue;
    if (p.x_m == 0.0f && p.y_m == 0.0f && p.z_m == 0.0f) continue;
    per_ring[p.ring].push_back(elevation_of(p));
  }
  std::vector<double> elevations_deg;
  for (int r = 0; r < rings; ++r) {
    auto& v = per_ring[static_cast<std::size_t>(r)];
    if (v.empty()) return InvalidArgument("ring model: ring " + std::to_string(r) + " has no points in the scan");
    elevations_deg.push_back(median_in_place(v) / kDegToRad);
  }
  FLEETMAP_ASSIGN_OR_RETURN(const double azimuth_deg, estimate_azimuth_resolution_deg(scan));
  return create(std::move(elevations_deg), azimuth_deg);
}

Result<double> RingModel::estimate_azimuth_resolution_deg(const LidarScan& scan) {
  int rings = 0;
  for (const LidarPoint& p : scan.points) rings = std::max(rings, p.ring + 1);
  std::vector<double> gaps = azimuth_gaps(scan, rings);
  if (gaps.empty()) return InvalidArgument("ring model: too few points per ring to estimate azimuth resolution");
  return median_in_place(gaps) / kDegToRad;
}

double RingModel::elevation_deg(int ring) const {
  return elevations_rad_[static_cast<std::size_t>(ring)] / kDegToRad;
}

double RingModel::azimuth_resolution_deg() const { return azimuth_resolution_rad_ / kDegToRad; }

std::optional<std::uint16_t> RingModel::ring_of(const Eigen::Vector3f& p_lidar) const {
  if (elevations_rad_.empty() || !p_lidar.allFinite()) return std::nullopt;
  const double horizontal = std::hypot(static_cast<double>(p_lidar.x()), static_cast<double>(p_lidar.y()));
  if (horizontal == 0.0 && p_lidar.z() == 0.0f) return std::nullopt;
  const double elevation = std::atan2(static_cast<double>(p_lidar.z()), horizontal);
  if (elevation < below_limit_rad_ || elevation > above_limit_rad_) return std::nullopt;
  // boundaries_rad_ is ascending; the ring is the number of boundaries below.
  const auto it = std::upper_bound(boundaries_rad_.begin(), boundaries_rad_.end(), elevation);
  return static_cast<std::uint16_t>(it - boundaries_rad_.begin());
}

std::size_t RingModel::assign_rings(LidarScan& scan) const {
  std::size_t kept = 0;
  for (const LidarPoint& p : scan.points) {
    const auto ring = ring_of(Eigen::Vector3f(p.x_m, p.y_m, p.z_m));
    if (!ring) continue;
    LidarPoint& out = scan.points[kept++];
    out = p;
    out.ring = *ring;
  }
  const std::size_t removed = scan.points.size() - kept;
  scan.points.resize(kept);
  return removed;
}

int RingModel::column_of(float azimuth_rad) const {
  const int c = static_cast<int>(std::floor((static_cast<double>(azimuth_rad) + kPi) / azimuth_resolution_rad_));
  return std::clamp(c, 0, column_count_ - 1);
}

}  // namespace fleetmap
