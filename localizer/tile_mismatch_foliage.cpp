// TileMismatchMonitor: new static clusters that scatter as foliage does
// (scatter_foliage; new_structure_scatter.hpp, docs/validity.md, "Foliage
// the map never had").
#include <algorithm>
#include <cmath>

#include "localizer/tile_mismatch_monitor.hpp"
#include "localizer/voxel_key.hpp"

namespace fleetmap {

std::uint64_t TileMismatchMonitor::drop_scattering_foliage(TileTrack& track, WindowCounts& w) {
  // The window's points in its static voxels (both lists sorted by key)
  // join the tile's history.
  auto& points = w.unsupported_points;
  std::sort(points.begin(), points.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  static_points_.clear();
  for (std::size_t i = 0, v = 0; i < points.size() && v < static_voxels_.size();) {
    if (points[i].first < static_voxels_[v]) {
      ++i;
    } else if (static_voxels_[v] < points[i].first) {
      ++v;
    } else {
      static_points_.push_back(points[i++]);
    }
  }
  track.scatter.add(static_points_, settings_.scatter_history_voxels);

  // Does the map have ground under each voxel? Probes one fine voxel apart
  // straight down, as far as scatter_foliage_ground_reach_m.
  const double res = checker_->settings().resolution_m;
  const int probes = std::max(1, static_cast<int>(std::ceil(settings_.scatter_foliage_ground_reach_m / res)));
  ground_probes_.clear();
  for (const std::uint64_t key : static_voxels_) {
    const VoxelKey k = VoxelKey::unpack(key);
    const Eigen::Vector3d centre = (Eigen::Vector3d(k.ix, k.iy, k.iz) + Eigen::Vector3d::Constant(0.5)) * res;
    for (int d = 1; d <= probes; ++d) ground_probes_.push_back(centre - Eigen::Vector3d(0.0, 0.0, d * res));
  }
  checker_->map_support(ground_probes_, ground_support_);

  const std::uint32_t clusters = count_static_clusters();
  cluster_tally_.assign(clusters, {0, 0, 0, 0});
  double thickness_sum = 0.0;
  for (std::size_t i = 0; i < static_voxels_.size(); ++i) {
    const std::uint64_t n = static_counts_[i].first;
    auto& tally = cluster_tally_[static_cluster_of_[i]];
    tally[0] += n;
    const NewStructureScatter::Neighbourhood around = track.scatter.around(static_voxels_[i]);
    if (around.points >= settings_.scatter_foliage_min_points) {
      tally[1] += n;
      thickness_sum += static_cast<double>(n) * around.thickness_m;
      if (around.thickness_m >= settings_.scatter_foliage_min_thickness_m) tally[2] += n;
    }
    const auto first = ground_support_.begin() + static_cast<std::ptrdiff_t>(i * static_cast<std::size_t>(probes));
    if (std::find(first, first + probes, FreeSpaceChecker::PointSupport::kSupported) != first + probes) tally[3] += n;
  }
  // A cluster is foliage when most of it is judged, most of what is judged
  // scatters, and most of it stands on mapped ground.
  const double share = settings_.scatter_foliage_min_share;
  std::uint64_t foliage_points = 0;
  std::size_t kept = 0;
  for (std::size_t i = 0; i < static_voxels_.size(); ++i) {
    const auto& t = cluster_tally_[static_cluster_of_[i]];
    const auto all = static_cast<double>(t[0]);
    const bool foliage = t[1] > 0 && static_cast<double>(t[1]) >= share * all &&
                         static_cast<double>(t[2]) >= share * static_cast<double>(t[1]) &&
                         static_cast<double>(t[3]) >= share * all;
    if (foliage) {
      foliage_points += static_counts_[i].first;
    } else {
      static_voxels_[kept] = static_voxels_[i];
      static_counts_[kept++] = static_counts_[i];
    }
  }
  static_voxels_.resize(kept);
  static_counts_.resize(kept);
  std::uint64_t judged = 0;
  for (const auto& t : cluster_tally_) judged += t[1];
  scatter_judged_points_ = judged;
  scatter_thickness_m_ = judged > 0 ? thickness_sum / static_cast<double>(judged) : 0.0;
  return foliage_points;
}

}  // namespace fleetmap
