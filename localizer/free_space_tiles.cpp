// FreeSpaceChecker's resident tiles: each tile's occupied voxels and their
// surfaces, built once when the tile loads, and the queries about them.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <mutex>
#include <utility>

#include "localizer/free_space_checker.hpp"
#include "localizer/free_space_tile_tree.hpp"
#include "localizer/voxel_ray_walk.hpp"

namespace fleetmap {

Status FreeSpaceChecker::add_tile(const TileCloud& cloud, TileContent content) {
  std::shared_ptr<const TileTree> tile;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (auto it = prepared_.find(cloud.key); it != prepared_.end()) {
      if (it->second.first == &cloud) tile = std::move(it->second.second);
      prepared_.erase(it);
    }
  }
  if (!tile) {
    FLEETMAP_ASSIGN_OR_RETURN(tile, build_tile(cloud, content));
  }
  std::lock_guard<std::mutex> lock(mutex_);
  std::shared_ptr<const TileTree>& slot = tiles_[cloud.key];
  if (slot && !slot->viewpoints.empty()) --tiles_with_viewpoints_;
  if (!tile->viewpoints.empty()) ++tiles_with_viewpoints_;
  slot = std::move(tile);
  return Status::Ok();
}

Status FreeSpaceChecker::prepare_tile(const TileCloud& cloud, TileContent content) {
  FLEETMAP_ASSIGN_OR_RETURN(auto tile, build_tile(cloud, content));
  std::lock_guard<std::mutex> lock(mutex_);
  prepared_[cloud.key] = {&cloud, std::move(tile)};
  return Status::Ok();
}

void FreeSpaceChecker::drop_prepared_tile(TileKey key) {
  std::lock_guard<std::mutex> lock(mutex_);
  prepared_.erase(key);
}

std::size_t FreeSpaceChecker::prepared_tiles() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return prepared_.size();
}

Result<std::shared_ptr<const FreeSpaceChecker::TileTree>> FreeSpaceChecker::build_tile(const TileCloud& cloud,
                                                                                       TileContent content) const {
  if (!cloud.key.valid()) return InvalidArgument("free space: tile key outside the valid range");
  const double ox = cloud.key.ix * tile_size_m_, oy = cloud.key.iy * tile_size_m_;
  // Voxel keys of every point, sorted, so voxels with too few points are
  // dropped and each occupied voxel is inserted once.
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keys;  // (voxel, point index)
  keys.reserve(cloud.points.size());
  const std::int32_t first_x = cloud.key.ix * voxels_per_tile_, first_y = cloud.key.iy * voxels_per_tile_;
  for (std::uint32_t i = 0; i < cloud.points.size(); ++i) {
    const TilePoint& p = cloud.points[i];
    octomap::OcTreeKey key;
    if (!ray_walk_->key_of(ox + static_cast<double>(p.x_m), oy + static_cast<double>(p.y_m), static_cast<double>(p.z_m),
                           key))
      continue;
    // A point on the far tile border (float rounding) stays in this tile.
    const std::int32_t kx = std::clamp<std::int32_t>(key[0] - kKeyCenter, first_x, first_x + voxels_per_tile_ - 1);
    const std::int32_t ky = std::clamp<std::int32_t>(key[1] - kKeyCenter, first_y, first_y + voxels_per_tile_ - 1);
    key[0] = static_cast<octomap::key_type>(kx + kKeyCenter);
    key[1] = static_cast<octomap::key_type>(ky + kKeyCenter);
    keys.emplace_back(pack(key), i);
  }
  std::sort(keys.begin(), keys.end());
  auto tile = std::make_shared<TileTree>();
  tile->later_content = content == TileContent::kLater;
  for (std::size_t begin = 0; begin < keys.size();) {
    std::size_t end = begin;
    while (end < keys.size() && keys[end].first == keys[begin].first) ++end;
    if (end - begin >= settings_.min_points_per_voxel) {
      ++tile->occupied;
      // Mean and (for planar points) normal of the voxel's points, relative to the tile origin.
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      Eigen::Matrix3d sum2 = Eigen::Matrix3d::Zero();
      for (std::size_t k = begin; k < end; ++k) {
        const TilePoint& p = cloud.points[keys[k].second];
        const Eigen::Vector3d q(p.x_m, p.y_m, p.z_m);
        sum += q;
        sum2 += q * q.transpose();
      }
      const double n = static_cast<double>(end - begin);
      const Eigen::Vector3d mean = sum / n;
      VoxelSurface surface;
      surface.first_point = static_cast<std::uint32_t>(tile->points_m.size());
      surface.point_count = static_cast<std::uint32_t>(end - begin);
      for (std::size_t k = begin; k < end; ++k) {
        const TilePoint& p = cloud.points[keys[k].second];
        tile->points_m.emplace_back(static_cast<float>(ox + static_cast<double>(p.x_m)),
                                    static_cast<float>(oy + static_cast<double>(p.y_m)), p.z_m);
      }
      const Eigen::Matrix3d cov = sum2 / n - mean * mean.transpose();
      if (end - begin >= 5) {
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
        eig.computeDirect(cov);
        const Eigen::Vector3d& ev = eig.eigenvalues();  // ascending
        if (ev(0) >= 0.0 && ev(0) <= settings_.planarity_ratio * ev(1)) {
          surface.normal = eig.eigenvectors().col(0).normalized().cast<float>();
        }
      }
      if (is_scattered_volume(cloud, keys, begin, end, mean, cov)) {
        surface.permeable = true;
        ++tile->permeable;
      }
      tile->keys.push_back(keys[begin].first);
      tile->surfaces.push_back(surface);
    }
    begin = end;
  }
  FLEETMAP_ASSIGN_OR_RETURN(tile->occupied_index,
                            VoxelColumnIndex::build(tile->keys, static_cast<std::uint32_t>(first_x + kKeyCenter),
                                                    static_cast<std::uint32_t>(first_y + kKeyCenter),
                                                    static_cast<std::uint32_t>(voxels_per_tile_)));
  if (!cloud.viewpoints.empty()) {
    std::vector<SurveyViewpoint> seen_from;
    seen_from.reserve(cloud.viewpoints.size());
    for (const TileViewpoint& v : cloud.viewpoints) {
      seen_from.push_back({Eigen::Vector3d(ox + v.x_m, oy + v.y_m, v.z_m), static_cast<double>(v.max_range_m),
                           static_cast<double>(v.min_elevation_deg), static_cast<double>(v.max_elevation_deg),
                           static_cast<int>(v.beams)});
    }
    FLEETMAP_ASSIGN_OR_RETURN(tile->viewpoints, SurveyViewpoints::create(std::move(seen_from)));
  }
  {
    // Coverage columns: the occupied voxels' xy cells of coverage_column_m, each once.
    const double column = settings_.coverage_column_m;
    std::vector<std::pair<std::int32_t, std::int32_t>> cells;
    cells.reserve(tile->points_m.size());
    for (const Eigen::Vector3f& p : tile->points_m) {
      cells.emplace_back(static_cast<std::int32_t>(std::floor(static_cast<double>(p.x()) / column)),
                         static_cast<std::int32_t>(std::floor(static_cast<double>(p.y()) / column)));
    }
    std::sort(cells.begin(), cells.end());
    cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
    tile->columns_m.reserve(cells.size());
    for (const auto& [cx, cy] : cells) {
      tile->columns_m.emplace_back(static_cast<float>((cx + 0.5) * column), static_cast<float>((cy + 0.5) * column));
    }
    if (!tile->columns_m.empty()) {
      tile->columns_min_m = tile->columns_max_m = tile->columns_m.front();
      for (const Eigen::Vector2f& c : tile->columns_m) {
        tile->columns_min_m = tile->columns_min_m.cwiseMin(c);
        tile->columns_max_m = tile->columns_max_m.cwiseMax(c);
      }
    }
  }
  return std::shared_ptr<const TileTree>(std::move(tile));
}

bool FreeSpaceChecker::is_scattered_volume(const TileCloud& cloud,
                                           const std::vector<std::pair<std::uint64_t, std::uint32_t>>& keys,
                                           std::size_t begin, std::size_t end, const Eigen::Vector3d& mean,
                                           const Eigen::Matrix3d& covariance) const {
  if (end - begin < settings_.volume_min_points) return false;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
  eig.computeDirect(covariance);
  const Eigen::Vector3d& ev = eig.eigenvalues();  // ascending
  if (!(ev(2) > 0.0) || ev(0) < settings_.volume_isotropy * ev(2)) return false;
  // Filled along every axis: the middle half of the points' range along
  // it holds half of a uniform fill's points, and almost none of two faces
  // of a wall (bimodal across it). The range, not the mean: the mean of
  // unevenly sampled faces sits nearer the denser one.
  std::array<double, 3> lo, hi;
  lo.fill(std::numeric_limits<double>::infinity());
  hi.fill(-std::numeric_limits<double>::infinity());
  for (std::size_t i = begin; i < end; ++i) {
    const TilePoint& p = cloud.points[keys[i].second];
    const Eigen::Vector3d d = Eigen::Vector3d(p.x_m, p.y_m, p.z_m) - mean;
    for (int k = 0; k < 3; ++k) {
      const double along = d.dot(eig.eigenvectors().col(k));
      lo[k] = std::min(lo[k], along);
      hi[k] = std::max(hi[k], along);
    }
  }
  std::array<std::uint32_t, 3> central{};
  for (std::size_t i = begin; i < end; ++i) {
    const TilePoint& p = cloud.points[keys[i].second];
    const Eigen::Vector3d d = Eigen::Vector3d(p.x_m, p.y_m, p.z_m) - mean;
    for (int k = 0; k < 3; ++k) {
      const double along = d.dot(eig.eigenvectors().col(k));
      const double quarter = 0.25 * (hi[k] - lo[k]);
      if (along > lo[k] + quarter && along < hi[k] - quarter) ++central[k];
    }
  }
  const double n = static_cast<double>(end - begin);
  for (int k = 0; k < 3; ++k) {
    if (static_cast<double>(central[k]) < settings_.volume_min_central_share * n) return false;
  }
  return true;
}

void FreeSpaceChecker::remove_tile(TileKey key) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = tiles_.find(key);
  if (it == tiles_.end()) return;
  if (!it->second->viewpoints.empty()) --tiles_with_viewpoints_;
  tiles_.erase(it);
}

std::size_t FreeSpaceChecker::tiles_with_viewpoints() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return tiles_with_viewpoints_;
}

bool FreeSpaceChecker::has_tile(TileKey key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return tiles_.count(key) > 0;
}

std::size_t FreeSpaceChecker::tile_count() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return tiles_.size();
}

std::size_t FreeSpaceChecker::occupied_voxels(TileKey key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = tiles_.find(key);
  return it == tiles_.end() ? 0 : it->second->occupied;
}

std::size_t FreeSpaceChecker::permeable_voxels(TileKey key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = tiles_.find(key);
  return it == tiles_.end() ? 0 : it->second->permeable;
}

}  // namespace fleetmap
