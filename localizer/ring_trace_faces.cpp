#include "localizer/ring_trace_faces.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace fleetmap {

namespace {

constexpr double kRadPerDeg = 3.14159265358979323846 / 180.0;
constexpr std::int64_t kCellBias = 1 << 20;

std::uint64_t pack_cell(std::int64_t x, std::int64_t y, std::int64_t z) {
  return (static_cast<std::uint64_t>(x + kCellBias) << 42) | (static_cast<std::uint64_t>(y + kCellBias) << 21) |
         static_cast<std::uint64_t>(z + kCellBias);
}

}  // namespace

void RingTraceFaces::compute(const Eigen::Vector3d& sensor_m, const std::vector<Eigen::Vector3d>& points_m,
                             const std::vector<std::uint8_t>& ask, const RingTraceFaceSettings& settings,
                             std::vector<Eigen::Vector3f>& normals) {
  normals.assign(points_m.size(), Eigen::Vector3f::Zero());
  if (ask.size() != points_m.size() || !(settings.radius_m > 0.0)) return;
  const double cell = settings.radius_m;
  auto cell_of = [&](const Eigen::Vector3d& p, std::int64_t& x, std::int64_t& y, std::int64_t& z) {
    x = static_cast<std::int64_t>(std::floor(p.x() / cell));
    y = static_cast<std::int64_t>(std::floor(p.y() / cell));
    z = static_cast<std::int64_t>(std::floor(p.z() / cell));
    return std::abs(x) < kCellBias && std::abs(y) < kCellBias && std::abs(z) < kCellBias;
  };
  cells_.clear();
  for (std::size_t i = 0; i < points_m.size(); ++i) {
    std::int64_t x, y, z;
    if (ask[i] && points_m[i].allFinite() && cell_of(points_m[i], x, y, z))
      cells_.emplace_back(pack_cell(x, y, z), static_cast<std::uint32_t>(i));
  }
  if (cells_.size() < settings.min_points) return;
  std::sort(cells_.begin(), cells_.end());
  const double r2 = settings.radius_m * settings.radius_m;
  const double max_spread2 = settings.max_line_spread * settings.max_line_spread;
  const double min_cos = std::cos(settings.max_ray_angle_deg * kRadPerDeg);
  for (const auto& [key, i] : cells_) {
    const Eigen::Vector3d& p = points_m[i];
    std::int64_t cx, cy, cz;
    cell_of(p, cx, cy, cz);
    // Neighbours' moments about p (shifted: no cancellation at map coordinates).
    std::size_t n = 0;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy)
        for (std::int64_t dz = -1; dz <= 1; ++dz) {
          const std::uint64_t k = pack_cell(cx + dx, cy + dy, cz + dz);
          auto it = std::lower_bound(cells_.begin(), cells_.end(), std::make_pair(k, std::uint32_t{0}));
          for (; it != cells_.end() && it->first == k; ++it) {
            const Eigen::Vector3d d = points_m[it->second] - p;
            if (d.squaredNorm() > r2) continue;
            ++n;
            sum += d;
            outer += d * d.transpose();
          }
        }
    if (n < settings.min_points) continue;
    const Eigen::Vector3d mean = sum / static_cast<double>(n);
    const Eigen::Matrix3d cov = outer / static_cast<double>(n) - mean * mean.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    const Eigen::Vector3d values = eig.eigenvalues();                         // ascending
    if (!(values(2) > 0.0) || values(1) > max_spread2 * values(2)) continue;  // not one line
    const Eigen::Vector3d line = eig.eigenvectors().col(2);
    const Eigen::Vector2d line_h = line.head<2>();
    const Eigen::Vector2d ray_h = (p - sensor_m).head<2>();
    if (line_h.norm() < 1e-9 || ray_h.norm() < 1e-9) continue;
    if (std::abs(line_h.dot(ray_h)) < min_cos * line_h.norm() * ray_h.norm()) continue;  // an arc: level
    Eigen::Vector2d normal_h(-line_h.y(), line_h.x());
    normal_h.normalize();
    if (normal_h.dot(-ray_h) < 0.0) normal_h = -normal_h;  // the face the sensor saw
    normals[i] = Eigen::Vector3f(static_cast<float>(normal_h.x()), static_cast<float>(normal_h.y()), 0.0f);
  }
}

}  // namespace fleetmap
