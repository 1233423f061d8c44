#include "repair/feature_voxel_map.hpp"

#include <cmath>

#include "localizer/voxel_key.hpp"

namespace fleetmap {

FeatureVoxelMap::FeatureVoxelMap(double cell_size_m, double min_spacing_m)
    : cell_size_m_(cell_size_m), min_spacing2_(static_cast<float>(min_spacing_m * min_spacing_m)) {}

void FeatureVoxelMap::insert(const std::vector<Eigen::Vector3f>& points_sensor, const Eigen::Isometry3d& T_map_sensor) {
  const Eigen::Isometry3f T = T_map_sensor.cast<float>();
  for (const Eigen::Vector3f& p_sensor : points_sensor) {
    const Eigen::Vector3f p = T * p_sensor;
    const auto key = VoxelKey::of(p, cell_size_m_);
    if (!key) continue;  // outside the packable range: cannot be a neighbour anyway
    Cell& cell = cells_[key->packed()];
    if (cell.count >= kMaxPointsPerCell) continue;
    bool too_close = false;
    for (int i = 0; i < cell.count && !too_close; ++i) too_close = (cell.points[static_cast<std::size_t>(i)] - p).squaredNorm() < min_spacing2_;
    if (!too_close) cell.points[cell.count++] = p;
  }
}

void FeatureVoxelMap::remove_far(const Eigen::Vector3d& centre_m, double radius_m) {
  const double r2 = radius_m * radius_m;
  for (auto it = cells_.begin(); it != cells_.end();) {
    if ((VoxelKey::unpack(it->first).center(cell_size_m_) - centre_m).squaredNorm() > r2) {
      it = cells_.erase(it);
    } else {
      ++it;
    }
  }
}

int FeatureVoxelMap::knn(const Eigen::Vector3f& q_m, int k, Eigen::Vector3f* out_points, float* out_dist2) const {
  const auto key = VoxelKey::of(q_m, cell_size_m_);
  if (!key || k < 1) return 0;
  // The 2x2x2 block of cells around the query: its own cell and, per axis,
  // the neighbour on the side of the cell the query is in. Every point
  // within half a cell of q lies in that block, so results are exact up to
  // that radius; points up to one cell away are taken when the block holds
  // them (LOAM's own criterion is just "5 neighbours within 1 m"). Eight
  // lookups instead of the 27 of an exact one-cell search.
  const float max_d2 = static_cast<float>(cell_size_m_ * cell_size_m_);
  const Eigen::Vector3f centre = key->center(cell_size_m_).cast<float>();
  const int sx = q_m.x() < centre.x() ? -1 : 1;
  const int sy = q_m.y() < centre.y() ? -1 : 1;
  const int sz = q_m.z() < centre.z() ? -1 : 1;
  int count = 0;
  for (int b = 0; b < 8; ++b) {
    const VoxelKey n{key->ix + ((b & 1) ? sx : 0), key->iy + ((b & 2) ? sy : 0), key->iz + ((b & 4) ? sz : 0)};
    if (!n.valid()) continue;
    const auto it = cells_.find(n.packed());
    if (it == cells_.end()) continue;
    const Cell& cell = it->second;
    for (int i = 0; i < cell.count; ++i) {
      const Eigen::Vector3f& p = cell.points[static_cast<std::size_t>(i)];
      const float d2 = (p - q_m).squaredNorm();
      if (d2 > max_d2) continue;
      if (count == k && d2 >= out_dist2[k - 1]) continue;
      int pos = count < k ? count++ : k - 1;
      while (pos > 0 && out_dist2[pos - 1] > d2) {
        out_dist2[pos] = out_dist2[pos - 1];
        out_points[pos] = out_points[pos - 1];
        --pos;
      }
      out_dist2[pos] = d2;
      out_points[pos] = p;
    }
  }
  return count;
}

std::size_t FeatureVoxelMap::point_count() const {
  std::size_t n = 0;
  for (const auto& [key, cell] : cells_) n += cell.count;
  return n;
}

}  // namespace fleetmap
