#include "repair/vertical_gap_fill.hpp"

#include <cmath>
#include <cstdint>
#include <unordered_map>

namespace fleetmap {
namespace {

struct VoxelIndex {
  std::int64_t x, y, z;
  bool operator==(const VoxelIndex& o) const { return x == o.x && y == o.y && z == o.z; }
};

struct VoxelIndexHash {
  std::size_t operator()(const VoxelIndex& v) const {
    return static_cast<std::size_t>((v.x * 73856093) ^ (v.y * 19349663) ^ (v.z * 83492791));
  }
};

}  // namespace

std::size_t fill_vertical_gaps(const OccupancyFusion& fusion, double max_gap_m, std::vector<FusedPoint>& fused) {
  const double res = fusion.settings().resolution_m;
  const int max_cells = static_cast<int>(std::floor(max_gap_m / res + 1e-9));
  if (max_cells < 1 || fused.empty()) return 0;
  // The fusion's voxels are aligned to multiples of its resolution (its
  // octree is shifted by whole voxels), and a voxel's mean lies inside it.
  const auto index_of = [res](const Eigen::Vector3d& p) {
    return VoxelIndex{static_cast<std::int64_t>(std::floor(p.x() / res)),
                      static_cast<std::int64_t>(std::floor(p.y() / res)),
                      static_cast<std::int64_t>(std::floor(p.z() / res))};
  };
  const auto centre_of = [res](const VoxelIndex& v) {
    return Eigen::Vector3d((static_cast<double>(v.x) + 0.5) * res, (static_cast<double>(v.y) + 0.5) * res,
                           (static_cast<double>(v.z) + 0.5) * res);
  };
  std::unordered_map<VoxelIndex, std::size_t, VoxelIndexHash> by_voxel;
  by_voxel.reserve(fused.size());
  for (std::size_t i = 0; i < fused.size(); ++i) by_voxel.emplace(index_of(fused[i].position_m), i);
  const std::size_t original = fused.size();
  for (std::size_t i = 0; i < original; ++i) {
    const VoxelIndex top = index_of(fused[i].position_m);
    // Walk down from the upper end through untouched voxels to the next
    // occupied one.
    int k = 1;
    std::size_t below = original;
    for (; k <= max_cells + 1; ++k) {
      const VoxelIndex v{top.x, top.y, top.z - k};
      if (auto it = by_voxel.find(v); it != by_voxel.end()) {
        below = it->second;
        break;
      }
      if (fusion.evidence_at(centre_of(v)).touched) break;
    }
    if (below == original || k < 2) continue;
    const VoxelIndex bottom{top.x, top.y, top.z - k};
    const bool continues =
        by_voxel.count({top.x, top.y, top.z + 1}) > 0 || by_voxel.count({top.x, top.y, bottom.z - 1}) > 0;
    if (!continues) continue;
    const Eigen::Vector3d a = fused[i].position_m, b = fused[below].position_m;
    for (int j = 1; j < k; ++j) {
      // On the line between the ends, at the height of the voxel's centre.
      const double zc = centre_of({top.x, top.y, top.z - j}).z();
      const double f = (a.z() - b.z()) > 1e-9 ? (a.z() - zc) / (a.z() - b.z()) : static_cast<double>(j) / k;
      FusedPoint p;
      p.position_m = a + f * (b - a);
      p.position_m.z() = zc;
      p.hits = 0;  // inferred, not measured
      p.occupancy = 0.5f;
      fused.push_back(p);
    }
  }
  return fused.size() - original;
}

}  // namespace fleetmap
