#include "localizer/new_structure_scatter.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "localizer/voxel_key.hpp"

namespace fleetmap {

void NewStructureScatter::add(const std::vector<std::pair<std::uint64_t, Eigen::Vector3f>>& sorted_points,
                              std::size_t max_voxels) {
  if (sorted_points.empty()) return;
  if (!has_origin_) {
    origin_ = sorted_points.front().second.cast<double>();
    has_origin_ = true;
  }
  incoming_.clear();
  for (const auto& [key, p] : sorted_points) {
    if (incoming_.empty() || incoming_.back().key != key) incoming_.push_back(Sums{key});
    Sums& s = incoming_.back();
    const Eigen::Vector3d q = p.cast<double>() - origin_;
    s.n += 1.0;
    s.sum += q;
    s.sum2 += q * q.transpose();
  }
  // Merge the two sorted lists; new voxels only while there is room.
  merged_.clear();
  std::size_t a = 0, b = 0;
  while (a < sums_.size() || b < incoming_.size()) {
    if (b == incoming_.size() || (a < sums_.size() && sums_[a].key < incoming_[b].key)) {
      merged_.push_back(sums_[a++]);
    } else if (a < sums_.size() && sums_[a].key == incoming_[b].key) {
      Sums s = sums_[a++];
      const Sums& t = incoming_[b++];
      s.n += t.n;
      s.sum += t.sum;
      s.sum2 += t.sum2;
      merged_.push_back(s);
    } else {
      if (merged_.size() + (sums_.size() - a) < max_voxels) {
        merged_.push_back(incoming_[b]);
      }
      ++b;
    }
  }
  sums_.swap(merged_);
}

NewStructureScatter::Neighbourhood NewStructureScatter::around(std::uint64_t voxel) const {
  const VoxelKey c = VoxelKey::unpack(voxel);
  double n = 0.0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d sum2 = Eigen::Matrix3d::Zero();
  for (int dx = -1; dx <= 1; ++dx) {
    for (int dy = -1; dy <= 1; ++dy) {
      // The dz run of one (dx, dy) is contiguous in key order.
      const std::uint64_t lo = VoxelKey{c.ix + dx, c.iy + dy, c.iz - 1}.packed();
      const std::uint64_t hi = VoxelKey{c.ix + dx, c.iy + dy, c.iz + 1}.packed();
      auto it =
          std::lower_bound(sums_.begin(), sums_.end(), lo, [](const Sums& s, std::uint64_t k) { return s.key < k; });
      for (; it != sums_.end() && it->key <= hi; ++it) {
        n += it->n;
        sum += it->sum;
        sum2 += it->sum2;
      }
    }
  }
  Neighbourhood out;
  out.points = n;
  if (n < 3.0) return out;
  const Eigen::Vector3d mean = sum / n;
  const Eigen::Matrix3d covariance = sum2 / n - mean * mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
  eig.compute(covariance, Eigen::EigenvaluesOnly);
  out.thickness_m = std::sqrt(std::max(0.0, eig.eigenvalues()(0)));
  return out;
}

}  // namespace fleetmap
