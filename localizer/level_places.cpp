#include "localizer/level_places.hpp"

#include <algorithm>
#include <cmath>

namespace fleetmap {

namespace {

constexpr std::int64_t kCellBias = 1 << 30;

std::uint64_t pack_cell(std::int64_t x, std::int64_t y) {
  return (static_cast<std::uint64_t>(x + kCellBias) << 32) | static_cast<std::uint64_t>(y + kCellBias);
}

}  // namespace

void LevelPlaces::compute(const Eigen::Vector3d& sensor_m, const std::vector<Eigen::Vector3d>& points_m,
                          const std::vector<std::uint8_t>& ask, const LevelPlaceSettings& settings,
                          std::vector<Eigen::Vector3f>& normals) {
  if (ask.size() != points_m.size() || normals.size() != points_m.size() || !(settings.radius_m > 0.0)) return;
  const double cell = settings.radius_m;
  auto cell_of = [&](const Eigen::Vector3d& p, std::int64_t& x, std::int64_t& y) {
    x = static_cast<std::int64_t>(std::floor(p.x() / cell));
    y = static_cast<std::int64_t>(std::floor(p.y() / cell));
    return std::abs(x) < kCellBias && std::abs(y) < kCellBias;
  };
  cells_.clear();
  for (std::size_t i = 0; i < points_m.size(); ++i) {
    std::int64_t x, y;
    if (ask[i] && points_m[i].allFinite() && cell_of(points_m[i], x, y))
      cells_.emplace_back(pack_cell(x, y), static_cast<std::uint32_t>(i));
  }
  std::sort(cells_.begin(), cells_.end());
  const double r2 = settings.radius_m * settings.radius_m;
  for (const auto& [key, i] : cells_) {
    const Eigen::Vector3d& p = points_m[i];
    if (!normals[i].isZero() || !(p.z() < sensor_m.z())) continue;  // a traced face, or no ray coming down
    std::int64_t cx, cy;
    cell_of(p, cx, cy);
    bool stacked = false;
    for (std::int64_t dx = -1; dx <= 1 && !stacked; ++dx)
      for (std::int64_t dy = -1; dy <= 1 && !stacked; ++dy) {
        const std::uint64_t k = pack_cell(cx + dx, cy + dy);
        auto it = std::lower_bound(cells_.begin(), cells_.end(), std::make_pair(k, std::uint32_t{0}));
        for (; it != cells_.end() && it->first == k; ++it) {
          const Eigen::Vector3d d = points_m[it->second] - p;
          const double rise = std::abs(d.z());
          if (d.head<2>().squaredNorm() <= r2 && rise >= settings.min_rise_m && rise <= settings.max_rise_m) {
            stacked = true;
            break;
          }
        }
      }
    if (!stacked) normals[i] = Eigen::Vector3f::UnitZ();
  }
}

}  // namespace fleetmap
