#include "localizer/voxel_stats.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <utility>

#include "localizer/voxel_key_sort.hpp"

namespace fleetmap {

Result<std::vector<VoxelStatsEntry>> compute_voxel_stats(const std::vector<Eigen::Vector3d>& points_m,
                                                         double resolution_m, std::size_t* skipped) {
  if (!(resolution_m > 0.0) || !std::isfinite(resolution_m)) {
    return InvalidArgument("voxel resolution must be positive and finite");
  }
  // Points sorted by voxel instead of hashed (a linear-time radix sort for
  // any cloud spanning fewer than 2^32 voxels): contiguous runs of one key
  // are one voxel, in key order, each voxel's points in index order.
  const std::vector<KeyedPoint> keyed = sorted_voxel_keys(points_m, resolution_m);
  if (skipped) *skipped = points_m.size() - keyed.size();

  std::vector<VoxelStatsEntry> out;
  for (std::size_t begin = 0; begin < keyed.size();) {
    std::size_t end = begin;
    VoxelStatsEntry entry;
    entry.key = *VoxelKey::of(points_m[keyed[begin].index], resolution_m);
    const Eigen::Vector3d center = entry.key.center(resolution_m);
    while (end < keyed.size() && keyed[end].key == keyed[begin].key) {
      entry.stats.add(points_m[keyed[end].index] - center);
      ++end;
    }
    out.push_back(entry);
    begin = end;
  }
  return out;
}

namespace {

// floor(i / factor) for negative i too.
std::int32_t floor_div(std::int32_t i, std::int32_t factor) {
  const std::int32_t q = i / factor;
  return (i % factor != 0 && i < 0) ? q - 1 : q;
}

}  // namespace

Result<std::vector<VoxelStatsEntry>> compose_voxel_stats(const std::vector<VoxelStatsEntry>& fine,
                                                         double fine_resolution_m, int factor) {
  if (!(fine_resolution_m > 0.0) || !std::isfinite(fine_resolution_m)) {
    return InvalidArgument("voxel resolution must be positive and finite");
  }
  if (factor < 1) return InvalidArgument("coarse voxel factor must be >= 1");
  // (coarse packed key, fine index), sorted: runs of one key are one coarse
  // voxel, as in compute_voxel_stats. Coarse indices of valid fine indices
  // are valid (|floor(i / f)| <= |i|).
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed;
  keyed.reserve(fine.size());
  for (std::size_t i = 0; i < fine.size(); ++i) {
    const VoxelKey& k = fine[i].key;
    const VoxelKey coarse{floor_div(k.ix, factor), floor_div(k.iy, factor), floor_div(k.iz, factor)};
    keyed.emplace_back(coarse.packed(), static_cast<std::uint32_t>(i));
  }
  std::sort(keyed.begin(), keyed.end());

  const double r = fine_resolution_m;
  const double half_coarse = 0.5 * factor;  // coarse centre, in fine cells from its corner
  std::vector<VoxelStatsEntry> out;
  for (std::size_t begin = 0; begin < keyed.size();) {
    VoxelStatsEntry entry;
    entry.key = VoxelKey::unpack(keyed[begin].first);
    std::size_t end = begin;
    while (end < keyed.size() && keyed[end].first == keyed[begin].first) {
      const VoxelStatsEntry& f = fine[keyed[end].second];
      // Fine centre relative to the coarse centre, from integer differences.
      const Eigen::Vector3d d_m((f.key.ix - entry.key.ix * factor + 0.5 - half_coarse) * r,
                                (f.key.iy - entry.key.iy * factor + 0.5 - half_coarse) * r,
                                (f.key.iz - entry.key.iz * factor + 0.5 - half_coarse) * r);
      entry.stats.add_shifted(f.stats, d_m);
      ++end;
    }
    out.push_back(entry);
    begin = end;
  }
  return out;
}

int NdtVoxelSettings::origin_multiple() const {
  long long multiple = 1;
  for (const int f : coarse_factors) {
    if (f < 1) continue;  // validate() reports it
    long long a = multiple, b = f;
    while (b != 0) {
      const long long t = a % b;
      a = b;
      b = t;
    }
    multiple = multiple / a * f;
    if (multiple > (1 << 16)) return 1 << 16;  // validate() bounds the factors; stay finite anyway
  }
  return static_cast<int>(multiple);
}

Status NdtVoxelSettings::validate() const {
  if (!(resolution_m > 0.0) || !std::isfinite(resolution_m)) return InvalidArgument("NDT resolution_m must be > 0");
  if (min_points_per_voxel < 3) return InvalidArgument("NDT min_points_per_voxel must be >= 3");
  if (!(min_eigenvalue_ratio > 0.0 && min_eigenvalue_ratio <= 1.0)) {
    return InvalidArgument("NDT min_eigenvalue_ratio must be in (0, 1]");
  }
  if (!(min_variance_m2 > 0.0) || !std::isfinite(min_variance_m2)) {
    return InvalidArgument("NDT min_variance_m2 must be > 0");
  }
  for (std::size_t i = 0; i < coarse_factors.size(); ++i) {
    if (coarse_factors[i] < 2 || coarse_factors[i] > 64) {
      return InvalidArgument("NDT coarse_factors must be integers in [2, 64]");
    }
    if (i > 0 && coarse_factors[i] >= coarse_factors[i - 1]) {
      return InvalidArgument("NDT coarse_factors must be strictly decreasing (coarsest first)");
    }
  }
  if (origin_multiple() >= (1 << 16)) return InvalidArgument("NDT coarse_factors: least common multiple too large");
  return Status::Ok();
}

std::optional<NdtVoxel> finalize_voxel(const VoxelStatsEntry& entry, const NdtVoxelSettings& settings) {
  if (entry.stats.count < settings.min_points_per_voxel || entry.stats.count < 2) return std::nullopt;
  NdtVoxel voxel;
  voxel.key = entry.key;
  voxel.mean_offset_m = entry.stats.mean_offset_m();
  // Magnusson 2009, section 6.2: clamp small eigenvalues to a fraction of the
  // largest so that flat (planar) cells stay invertible and do not dominate.
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(entry.stats.covariance_m2());
  Eigen::Vector3d eigenvalues = solver.eigenvalues();  // ascending
  const double largest = std::max(eigenvalues(2), settings.min_variance_m2);
  const double floor = std::max(settings.min_eigenvalue_ratio * largest, settings.min_variance_m2);
  for (int i = 0; i < 3; ++i) eigenvalues(i) = std::max(eigenvalues(i), floor);
  const Eigen::Matrix3d& vectors = solver.eigenvectors();
  voxel.covariance_m2 = vectors * eigenvalues.asDiagonal() * vectors.transpose();
  voxel.inverse_covariance = vectors * eigenvalues.cwiseInverse().asDiagonal() * vectors.transpose();
  return voxel;
}

std::vector<NdtVoxel> finalize_voxels(const std::vector<VoxelStatsEntry>& stats, const NdtVoxelSettings& settings) {
  std::vector<NdtVoxel> out;
  out.reserve(stats.size());
  for (const auto& entry : stats) {
    if (auto voxel = finalize_voxel(entry, settings)) out.push_back(*voxel);
  }
  return out;
}

}  // namespace fleetmap
