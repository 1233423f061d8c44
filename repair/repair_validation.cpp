#include "repair/repair_validation.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>
#include <unordered_set>

#include "localizer/ndt_target.hpp"
#include "localizer/ndt_voxel_map.hpp"
#include "localizer/voxel_key.hpp"
#include "repair/kd_tree.hpp"

namespace fleetmap {
namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// Smallest Mahalanobis distance^2 of a target-frame point to the cells of
// its voxel and the six face neighbours.
double best_mahalanobis2(const NdtTarget& target, const Eigen::Vector3d& p) {
  const auto key = target.key_of(p);
  if (!key) return std::numeric_limits<double>::infinity();
  static constexpr int kOffsets[7][3] = {{0, 0, 0},  {1, 0, 0}, {-1, 0, 0}, {0, 1, 0},
                                         {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  double best = std::numeric_limits<double>::infinity();
  for (const auto& o : kOffsets) {
    const VoxelKey k{key->ix + o[0], key->iy + o[1], key->iz + o[2]};
    if (const NdtTarget::Cell* c = target.find(k)) {
      const Eigen::Vector3d q = p - c->mean_m;
      best = std::min(best, q.dot(c->inverse_covariance * q));
    }
  }
  return best;
}

}  // namespace

Status RepairValidationSettings::validate() const {
  FLEETMAP_RETURN_IF_ERROR(voxel.validate());
  FLEETMAP_RETURN_IF_ERROR(ndt.validate());
  if (!(inlier_mahalanobis2 > 0.0) || !(seam_band_m > 0.0) || !(seam_search_m > 0.0)) {
    return InvalidArgument("validation: thresholds must be positive");
  }
  if (seam_k < 3 || seam_k > KdTree3f::kMaxK || seam_min_neighbours < 3 || seam_min_neighbours > seam_k) {
    return InvalidArgument("validation: need 3 <= seam_min_neighbours <= seam_k <= 16");
  }
  if (!(completeness_voxel_m >= 0.05 && completeness_voxel_m <= 5.0) || completeness_min_sweeps < 1) {
    return InvalidArgument("validation: completeness_voxel_m in [0.05, 5], completeness_min_sweeps >= 1");
  }
  if (!(seam_min_spread_ratio >= 0.0 && seam_min_spread_ratio <= 1.0)) {
    return InvalidArgument("validation: seam_min_spread_ratio must be in [0, 1]");
  }
  if (!(seam_min_normal_cos >= 0.0 && seam_min_normal_cos <= 1.0)) {
    return InvalidArgument("validation: seam_min_normal_cos must be in [0, 1]");
  }
  if (!(seam_max_edge_facing_cos > 0.0 && seam_max_edge_facing_cos <= 1.0)) {
    return InvalidArgument("validation: seam_max_edge_facing_cos must be in (0, 1]");
  }
  return Status::Ok();
}

namespace {

// A plane through the nearest points of `tree` around p: false where they are
// too few, or not flat and thin enough to define one (edges, vegetation).
bool local_plane(const KdTree3f& tree, const Eigen::Vector3f& p, const RepairValidationSettings& settings,
                 Eigen::Vector3d& mean, Eigen::Vector3d& normal) {
  std::uint32_t idx[KdTree3f::kMaxK];
  float d2[KdTree3f::kMaxK];
  const float r2 = static_cast<float>(settings.seam_search_m * settings.seam_search_m);
  const int n = tree.knn(p, settings.seam_k, r2, idx, d2);
  if (n < settings.seam_min_neighbours) return false;
  mean.setZero();
  for (int k = 0; k < n; ++k) mean += tree.point(idx[k]).cast<double>();
  mean /= n;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d d = tree.point(idx[k]).cast<double>() - mean;
    cov += d * d.transpose();
  }
  cov /= n;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  const Eigen::Vector3d ev = eig.eigenvalues();
  if (!(ev[0] <= settings.seam_planarity_ratio * ev[1]) ||
      std::sqrt(std::max(ev[0], 0.0)) > settings.seam_max_thickness_m ||
      !(ev[1] >= settings.seam_min_spread_ratio * ev[2])) {
    return false;
  }
  normal = eig.eigenvectors().col(0);
  return true;
}

}  // namespace

SeamFigures measure_seam(const TileCloud& rebuilt, const TileCloud& neighbour, const TileGrid& grid,
                         const RepairValidationSettings& settings) {
  SeamFigures f;
  f.neighbour = neighbour.key;
  const int dx = neighbour.key.ix - rebuilt.key.ix;
  const int dy = neighbour.key.iy - rebuilt.key.iy;
  if (std::abs(dx) + std::abs(dy) != 1) return f;  // not edge-adjacent
  const float s = static_cast<float>(grid.tile_size_m());
  const float band = static_cast<float>(settings.seam_band_m);
  const Eigen::Vector3f shift = (grid.origin(neighbour.key) - grid.origin(rebuilt.key)).cast<float>();
  // Distance of a point (rebuilt tile's coordinates) from the shared edge.
  auto edge_distance = [&](const Eigen::Vector3f& p) {
    if (dx == 1) return std::abs(p.x() - s);
    if (dx == -1) return std::abs(p.x());
    if (dy == 1) return std::abs(p.y() - s);
    return std::abs(p.y());
  };
  const int edge_normal_axis = dx != 0 ? 0 : 1;
  std::vector<Eigen::Vector3f> across, ours;
  for (const TilePoint& p : neighbour.points) {
    const Eigen::Vector3f q = Eigen::Vector3f(p.x_m, p.y_m, p.z_m) + shift;
    if (edge_distance(q) <= band) across.push_back(q);
  }
  for (const TilePoint& tp : rebuilt.points) {
    const Eigen::Vector3f p(tp.x_m, tp.y_m, tp.z_m);
    if (edge_distance(p) <= band) ours.push_back(p);
  }
  if (across.size() < static_cast<std::size_t>(settings.seam_min_neighbours) ||
      ours.size() < static_cast<std::size_t>(settings.seam_min_neighbours)) {
    return f;
  }
  KdTree3f theirs_tree, ours_tree;
  theirs_tree.build(across);
  ours_tree.build(ours);
  std::vector<double> abs_d, abs_ground, abs_walls;
  double sum_signed = 0.0;
  for (const Eigen::Vector3f& p : ours) {
    // A point is compared only with the neighbour's surface it belongs to:
    // both sides must see a plane there, facing the same way (the normal
    // compatibility test of point-to-plane ICP). Without it a wall or a pole
    // that ends at the edge is measured against the ground or another wall
    // across it, and two identical maps show steps of a metre.
    Eigen::Vector3d own_mean, own_normal, mean, normal;
    if (!local_plane(ours_tree, p, settings, own_mean, own_normal)) continue;
    if (!local_plane(theirs_tree, p, settings, mean, normal)) continue;
    if (std::abs(own_normal.dot(normal)) < settings.seam_min_normal_cos) continue;
    if (std::abs(normal[edge_normal_axis]) > settings.seam_max_edge_facing_cos) continue;
    // A consistent sign per normal direction, so that a shift shows as a bias.
    const int axis = static_cast<int>(normal.cwiseAbs().maxCoeff() == std::abs(normal.z())
                                          ? 2
                                          : (std::abs(normal.x()) > std::abs(normal.y()) ? 0 : 1));
    if (normal[axis] < 0.0) normal = -normal;
    const double d = normal.dot(p.cast<double>() - mean);
    abs_d.push_back(std::abs(d));
    (std::abs(normal.z()) > 0.7 ? abs_ground : abs_walls).push_back(std::abs(d));
    sum_signed += d;
  }
  f.points = abs_d.size();
  if (f.points == 0) return f;
  double sum = 0.0;
  for (double v : abs_d) sum += v;
  f.mean_abs_m = sum / static_cast<double>(f.points);
  f.mean_signed_m = sum_signed / static_cast<double>(f.points);
  f.ground_points = abs_ground.size();
  f.wall_points = abs_walls.size();
  f.median_abs_ground_m = median(abs_ground);
  f.median_abs_walls_m = median(abs_walls);
  const bool ground_ok = abs_ground.size() >= settings.seam_min_class_points;
  const bool walls_ok = abs_walls.size() >= settings.seam_min_class_points;
  if (!ground_ok && !walls_ok) {
    // Too few compatible points to judge: the seam counts as not checked
    // (a handful of points, or one, must not pass or fail a tile).
    f.points = 0;
    return f;
  }
  f.median_abs_m = std::max(ground_ok ? f.median_abs_ground_m : 0.0, walls_ok ? f.median_abs_walls_m : 0.0);
  return f;
}

Result<RepairValidation> validate_repair(const std::map<TileKey, TileCloud>& rebuilt,
                                         const std::vector<HeldOutSweep>& heldout, TileSource& map,
                                         const TileGrid& grid, const std::set<TileKey>& excluded,
                                         const RepairValidationSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (rebuilt.empty()) return InvalidArgument("validation: nothing rebuilt");
  RepairValidation out;
  // The held-out target: rebuilt tiles plus the valid tiles around them.
  Box2d box = grid.bounds(rebuilt.begin()->first);
  for (const auto& [k, c] : rebuilt) {
    const Box2d b = grid.bounds(k);
    box = {std::min(box.min_x, b.min_x), std::min(box.min_y, b.min_y), std::max(box.max_x, b.max_x),
           std::max(box.max_y, b.max_y)};
  }
  const double m = settings.neighbour_context_m;
  const Box2d context{box.min_x - m, box.min_y - m, box.max_x + m, box.max_y + m};
  FLEETMAP_ASSIGN_OR_RETURN(TileKeyRange range, grid.key_range(context));
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileKey> keys, map.keys_in(range));
  std::map<TileKey, std::shared_ptr<const LoadedTile>> valid;
  std::vector<std::shared_ptr<const TileVoxels>> voxels;
  for (const TileKey& k : keys) {
    if (excluded.count(k) || rebuilt.count(k)) continue;
    auto t = map.fetch(k);
    if (!t.ok()) {
      if (t.status().code() == StatusCode::kNotFound) continue;
      return t.status();
    }
    valid[k] = *t;
    FLEETMAP_ASSIGN_OR_RETURN(auto v, compute_tile_voxels((*t)->cloud, grid.tile_size_m(), settings.voxel));
    voxels.push_back(v);
  }
  for (const auto& [k, c] : rebuilt) {
    FLEETMAP_ASSIGN_OR_RETURN(auto v, compute_tile_voxels(c, grid.tile_size_m(), settings.voxel));
    voxels.push_back(v);
    TileValidation tv;
    tv.key = k;
    tv.points = c.points.size();
    out.tiles[k] = tv;
  }
  std::vector<const std::vector<NdtVoxel>*> lists;
  for (const auto& v : voxels) lists.push_back(&v->voxels);
  const Eigen::Vector3d centre(0.5 * (box.min_x + box.max_x), 0.5 * (box.min_y + box.max_y), 0.0);
  FLEETMAP_ASSIGN_OR_RETURN(auto target, NdtTarget::from_voxels(lists, settings.voxel.resolution_m, centre));
  Eigen::Isometry3d T_map_target = Eigen::Isometry3d::Identity();
  T_map_target.translation() = target->origin_m();
  FLEETMAP_ASSIGN_OR_RETURN(auto matcher, NdtMatcher::create(settings.ndt));

  // The map after the repair, as the detector's support test sees it: which
  // completeness voxels hold a point of a rebuilt or valid tile.
  const double cv = settings.completeness_voxel_m;
  std::unordered_set<std::uint64_t> support;
  const auto add_support = [&](const TileCloud& c, TileKey k) {
    const Eigen::Vector3d o = grid.origin(k);
    for (const TilePoint& p : c.points) {
      if (auto key = VoxelKey::of(Eigen::Vector3d(o + Eigen::Vector3d(p.x_m, p.y_m, p.z_m)), cv)) {
        support.insert(key->packed());
      }
    }
  };
  for (const auto& [k, c] : rebuilt) add_support(c, k);
  for (const auto& [k, t] : valid) add_support(t->cloud, k);
  const auto supported = [&](const VoxelKey& k) {
    for (int a = -1; a <= 1; ++a) {
      for (int b = -1; b <= 1; ++b) {
        for (int c = -1; c <= 1; ++c) {
          if (support.count(VoxelKey{k.ix + a, k.iy + b, k.iz + c}.packed())) return true;
        }
      }
    }
    return false;
  };
  // Per held-out sweep, its unsupported points in rebuilt tiles (tile, voxel),
  // and per voxel how many held-out sweeps hit it.
  std::vector<std::vector<std::pair<TileKey, std::uint64_t>>> unsupported_of_sweep;
  std::vector<std::map<TileKey, std::size_t>> points_of_sweep;
  std::unordered_map<std::uint64_t, std::uint32_t> sweeps_of_voxel;

  // Neighbour fit is counted per rebuilt tile over the same sweeps that saw it.
  std::vector<double> residual_m, residual_rad;
  double score_sum = 0.0;
  for (const HeldOutSweep& h : heldout) {
    if (h.points_lidar.empty()) continue;
    ++out.heldout.sweeps;
    FLEETMAP_ASSIGN_OR_RETURN(NdtResult r,
                              matcher->align(*target, h.points_lidar, T_map_target.inverse() * h.T_map_lidar));
    if (!r.converged && r.termination != NdtTermination::kMaxIterations) continue;
    ++out.heldout.converged;
    const Eigen::Isometry3d T = T_map_target * r.T_target_source;
    residual_m.push_back((T.translation() - h.T_map_lidar.translation()).norm());
    residual_rad.push_back(Eigen::AngleAxisd(T.linear().transpose() * h.T_map_lidar.linear()).angle());
    score_sum += r.num_points ? r.score / static_cast<double>(r.num_points) : 0.0;
    // Per-point fit at the matched pose, by the tile each point lands in.
    std::map<TileKey, TileFit> rebuilt_fit;
    TileFit neighbour_fit;
    auto& unsupported = unsupported_of_sweep.emplace_back();
    std::unordered_set<std::uint64_t> voxels_of_this_sweep;
    for (const Eigen::Vector3f& p : h.points_lidar) {
      const Eigen::Vector3d pm = T * p.cast<double>();
      const auto key = grid.key_of(pm.x(), pm.y());
      if (!key) continue;
      const bool is_rebuilt = rebuilt.count(*key) > 0;
      if (is_rebuilt) {
        if (const auto v = VoxelKey::of(pm, cv)) {
          if (voxels_of_this_sweep.insert(v->packed()).second) ++sweeps_of_voxel[v->packed()];
          if (!supported(*v)) unsupported.emplace_back(*key, v->packed());
        }
      }
      if (!is_rebuilt && !valid.count(*key)) continue;
      const bool inlier = best_mahalanobis2(*target, pm - target->origin_m()) <= settings.inlier_mahalanobis2;
      TileFit& f = is_rebuilt ? rebuilt_fit[*key] : neighbour_fit;
      ++f.points;
      f.inliers += inlier ? 1 : 0;
    }
    auto& in_tiles = points_of_sweep.emplace_back();
    for (const auto& [k, f] : rebuilt_fit) in_tiles[k] = f.points;
    for (const auto& [k, f] : rebuilt_fit) {
      TileValidation& tv = out.tiles[k];
      tv.rebuilt_fit.points += f.points;
      tv.rebuilt_fit.inliers += f.inliers;
      tv.neighbour_fit.points += neighbour_fit.points;
      tv.neighbour_fit.inliers += neighbour_fit.inliers;
    }
  }
  // Completeness: the static unsupported points, per tile and per view.
  for (std::size_t i = 0; i < unsupported_of_sweep.size(); ++i) {
    std::map<TileKey, std::size_t> view_unsupported;
    for (const auto& [k, v] : unsupported_of_sweep[i]) {
      if (sweeps_of_voxel[v] >= settings.completeness_min_sweeps) ++view_unsupported[k];
    }
    for (const auto& [k, n] : points_of_sweep[i]) {
      TileCompleteness& c = out.tiles[k].completeness;
      const std::size_t u = view_unsupported.count(k) ? view_unsupported[k] : 0;
      c.points += n;
      c.unsupported += u;
      if (n < settings.completeness_min_view_points) continue;
      ++c.views;
      c.worst_view_fraction = std::max(c.worst_view_fraction, static_cast<double>(u) / static_cast<double>(n));
    }
  }
  out.heldout.median_residual_m = median(residual_m);
  out.heldout.max_residual_m = residual_m.empty() ? 0.0 : *std::max_element(residual_m.begin(), residual_m.end());
  out.heldout.median_residual_rad = median(residual_rad);
  out.heldout.mean_score = out.heldout.converged ? score_sum / static_cast<double>(out.heldout.converged) : 0.0;

  // Seams with every valid edge neighbour.
  for (auto& [k, tv] : out.tiles) {
    const TileCloud& c = rebuilt.at(k);
    for (const TileKey n :
         {TileKey{k.ix + 1, k.iy}, TileKey{k.ix - 1, k.iy}, TileKey{k.ix, k.iy + 1}, TileKey{k.ix, k.iy - 1}}) {
      auto it = valid.find(n);
      if (it == valid.end()) continue;
      TileCloud neighbour = it->second->cloud;
      neighbour.key = n;
      SeamFigures f = measure_seam(c, neighbour, grid, settings);
      if (f.points == 0) continue;
      tv.seam_step_m = std::max(tv.seam_step_m, f.median_abs_m);
      tv.seam_points += f.points;
      tv.seams.push_back(f);
    }
  }
  double region_step = 0.0;
  std::size_t region_points = 0;
  for (const auto& [k, tv] : out.tiles) {
    region_step = std::max(region_step, tv.seam_step_m);
    region_points += tv.seam_points;
  }
  for (auto& [k, tv] : out.tiles) {
    tv.region_seam_step_m = region_step;
    tv.region_seam_points = region_points;
  }
  return out;
}

}  // namespace fleetmap
