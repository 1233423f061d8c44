// TileMismatchMonitor's per-window judgement: at the end of each window, the
// counts gathered per tile by observe() (tile_mismatch_monitor.cpp) become a
// strength of each symptom and the tile's verdict (close_window).
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "localizer/mismatch_point_record.hpp"
#include "localizer/tile_mismatch_monitor.hpp"
#include "localizer/tile_region_test.hpp"
#include "localizer/voxel_key.hpp"

namespace fleetmap {
namespace {

// Violations with fewer than min_violating_rays violating rays: at most just
// under one broken window, so a handful of rays alone never condemns a tile
// in one or two windows (it did as a ratio before the count was required).
constexpr double kFewRaysStrength = 0.99;
// Surfaces seen farther from the robot than this are forgotten first when the
// set is full: a survey line reaches a judged point (at most max_range_m
// away) from at most the survey's range beyond it, 120 m for any lidar here.
constexpr double kSeenSurfacesKeepRadiusM = 200.0;
// Marks a static voxel static by persistence alone (new_structure_persistent_windows)
// in its static_counts_ entry's unexplained count.
constexpr std::uint64_t kPersistentOnlyBit = std::uint64_t{1} << 63;

// 0 at the suspect threshold, 1 at the broken one.
double excess(double value, double suspect, double broken) {
  return (value - suspect) / std::max(broken - suspect, 1e-9);
}

// Log-likelihood ratio broken : intact of k successes in n Bernoulli trials
// (Wald's SPRT step; the binomial coefficient cancels), divided by Kish's
// design effect for a two-stage cluster sample (Kish 1965): trials come in
// clusters of `cluster` trials that are one observation (rho 1 inside),
// correlated by rho between clusters: m + (n - m) rho, 1 + (n - 1) rho for
// unclustered trials.
double design_effect_llr(std::uint64_t n, std::uint64_t k, double rate_intact, double rate_broken, double rho,
                         double cluster) {
  if (n == 0) return 0.0;
  const double trials = static_cast<double>(n);
  const double hits = static_cast<double>(std::min(k, n));
  const double m = std::clamp(cluster, 1.0, trials);
  const double llr = hits * std::log(rate_broken / rate_intact) +
                     (trials - hits) * std::log((1.0 - rate_broken) / (1.0 - rate_intact));
  return llr / (m + (trials - m) * rho);
}

}  // namespace

ViolationThresholds violation_thresholds(const TileMismatchSettings& settings, std::uint32_t rays) {
  ViolationThresholds t{settings.suspect_violation, settings.broken_violation};
  if (settings.violation_reference_rays == 0 || rays <= settings.violation_reference_rays) return t;
  // The standard error of a proportion of n trials goes as 1/sqrt(n): a
  // threshold set at reference_rays is that many standard errors above the
  // intact rate there, and scaled so it stays as many at n (floors never
  // raise a threshold).
  const double shrink = std::sqrt(static_cast<double>(settings.violation_reference_rays) / static_cast<double>(rays));
  t.suspect = std::min(t.suspect, std::max(t.suspect * shrink, settings.suspect_violation_floor));
  t.broken = std::min(t.broken, std::max(t.broken * shrink, settings.broken_violation_floor));
  return t;
}

double TileMismatchMonitor::observation_step(const WindowCounts& w, const NewObservations& fresh) const {
  const TileMismatchSettings& s = settings_;
  // A static voxel's points are one surface patch seen scan after scan
  // (min_static_scans of them at least): one observation, not several.
  const double points_per_patch =
      fresh.static_voxels > 0 ? static_cast<double>(fresh.static_points) / static_cast<double>(fresh.static_voxels)
                              : 1.0;
  const double llr = design_effect_llr(w.rays, w.violating_rays, s.ray_violation_rate_intact,
                                       s.ray_violation_rate_broken, s.ray_correlation, 1.0) +
                     design_effect_llr(fresh.points, fresh.static_unexplained, s.point_unexplained_rate_intact,
                                       s.point_unexplained_rate_broken, s.point_correlation, points_per_patch);
  return std::clamp(llr, -s.observation_window_cap, s.observation_window_cap);
}

TileMismatchMonitor::PlaceObservations TileMismatchMonitor::violated_places_of(WindowCounts& w,
                                                                               const TileTrack& track) {
  // The window's new violated voxels (not yet counted), sorted: the
  // candidates for new places.
  PlaceObservations o;
  new_violated_places_.clear();
  auto& v = w.violations;
  std::sort(v.begin(), v.end());
  for (const auto& crossing : v) {
    if (!track.violated_places.contains(crossing.second)) new_violated_places_.push_back(crossing.second);
  }
  std::sort(new_violated_places_.begin(), new_violated_places_.end());
  new_violated_places_.erase(std::unique(new_violated_places_.begin(), new_violated_places_.end()),
                             new_violated_places_.end());
  // Which of them are places: those not in the survey's foliage.
  place_counts_.assign(new_violated_places_.size(), 1);
  for (std::size_t i = 0; i < new_violated_places_.size(); ++i) {
    const std::uint64_t key = new_violated_places_[i];
    if (in_survey_foliage(key)) {
      place_counts_[i] = 0;
      ++o.foliage_places;
    } else {
      ++o.new_places;
    }
  }
  // By ray: new evidence when one of its violated voxels is a new place;
  // out of the trials when all are counted places or new voxels that are no
  // place (seen again, or what foliage does: no evidence either way).
  std::uint32_t rays_out = 0;
  for (std::size_t b = 0; b < v.size();) {
    std::size_t e = b;
    bool fresh = false, excused = false;
    for (; e < v.size() && v[e].first == v[b].first; ++e) {
      const auto it = std::lower_bound(new_violated_places_.begin(), new_violated_places_.end(), v[e].second);
      if (it == new_violated_places_.end() || *it != v[e].second) continue;  // a counted place
      (place_counts_[static_cast<std::size_t>(it - new_violated_places_.begin())] ? fresh : excused) = true;
    }
    if (fresh) {
      ++o.new_rays;
    } else {
      ++rays_out;
      if (excused) ++o.excused_rays;
    }
    b = e;
  }
  o.trials = w.rays - std::min(w.rays, rays_out);
  o.new_rays = std::min(o.new_rays, o.trials);
  return o;
}

bool TileMismatchMonitor::in_survey_foliage(std::uint64_t key) const {
  if (settings_.place_foliage_radius_voxels <= 0) return false;
  const FreeSpaceChecker::VoxelContext c = checker_->voxel_context(key, settings_.place_foliage_radius_voxels);
  return c.permeable >= settings_.place_foliage_min_voxels &&
         static_cast<double>(c.permeable) >= settings_.place_foliage_min_share * static_cast<double>(c.occupied);
}

double TileMismatchMonitor::place_step(const PlaceObservations& o) const {
  const TileMismatchSettings& s = settings_;
  // The rays through one new place are one observation (a cluster), the
  // clusters correlated by ray_correlation as the window's rays are.
  const double rays_per_place =
      o.new_places > 0 ? static_cast<double>(o.new_rays) / static_cast<double>(o.new_places) : 1.0;
  const double llr = design_effect_llr(o.trials, o.new_rays, s.place_violation_rate_intact,
                                       s.place_violation_rate_broken, s.ray_correlation, rays_per_place);
  return std::clamp(llr, -s.observation_window_cap, s.observation_window_cap);
}

bool TileMismatchMonitor::CountedPlaces::contains(std::uint64_t key) const {
  return std::find(keys.begin(), keys.begin() + static_cast<std::ptrdiff_t>(size), key) !=
         keys.begin() + static_cast<std::ptrdiff_t>(size);
}

void TileMismatchMonitor::CountedPlaces::add(std::uint64_t key) {
  keys[next] = key;
  next = (next + 1) % keys.size();
  size = std::min(size + 1, keys.size());
}

std::uint32_t TileMismatchMonitor::count_static_clusters() {
  // Flood fill over the sorted keys (the fine voxel keys are packed as
  // VoxelKey packs): a neighbour is found by binary search, so nothing is
  // allocated once the scratch vectors have grown.
  constexpr std::uint32_t kUnlabelled = ~std::uint32_t{0};
  const std::vector<std::uint64_t>& keys = static_voxels_;
  static_cluster_of_.assign(keys.size(), kUnlabelled);
  std::uint32_t clusters = 0;
  for (std::size_t seed = 0; seed < keys.size(); ++seed) {
    if (static_cluster_of_[seed] != kUnlabelled) continue;
    const std::uint32_t label = clusters++;
    static_cluster_of_[seed] = label;
    cluster_stack_.clear();
    cluster_stack_.push_back(seed);
    while (!cluster_stack_.empty()) {
      const VoxelKey k = VoxelKey::unpack(keys[cluster_stack_.back()]);
      cluster_stack_.pop_back();
      for (int dx = -1; dx <= 1; ++dx) {
        for (int dy = -1; dy <= 1; ++dy) {
          for (int dz = -1; dz <= 1; ++dz) {
            const std::uint64_t n = VoxelKey{k.ix + dx, k.iy + dy, k.iz + dz}.packed();
            const auto it = std::lower_bound(keys.begin(), keys.end(), n);
            if (it == keys.end() || *it != n) continue;
            const std::size_t i = static_cast<std::size_t>(it - keys.begin());
            if (static_cluster_of_[i] != kUnlabelled) continue;
            static_cluster_of_[i] = label;
            cluster_stack_.push_back(i);
          }
        }
      }
    }
  }
  return clusters;
}

namespace {
// Does the map cell's mean (the origin of the offsets) lie in front of the
// thin surface the scan's points in the cell lie on, between it and the
// sensor? The surface's normal is the scan's thinnest axis, or for a line
// (one ring across the surface) the rays' direction square to the line;
// turned along the rays, the surface lies beyond the mean when the scan's
// mean offset has a positive component along it, or (margin_m > 0) one
// above -margin_m (blob_front_margin_sigmas). A degenerate geometry (the
// rays along the line) says yes: the cell is judged as before.
bool map_in_front_of(const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>& scan, bool line,
                     const Eigen::Vector3d& scan_mean, const Eigen::Vector3d& ray_sum, double margin_m) {
  const Eigen::Vector3d u = ray_sum.normalized();
  Eigen::Vector3d normal = scan.eigenvectors().col(0);
  if (line) {
    const Eigen::Vector3d along = scan.eigenvectors().col(2);
    normal = u - along * along.dot(u);
    if (normal.norm() < 1e-6) return true;
  }
  if (!(margin_m > 0.0)) return normal.dot(u) * normal.dot(scan_mean) > 0.0;
  // The surface's offset beyond the map's mean along the rays (unit normal).
  const Eigen::Vector3d n = normal.normalized();
  const double beyond = (n.dot(u) >= 0.0 ? 1.0 : -1.0) * n.dot(scan_mean);
  return beyond > -margin_m;
}
}  // namespace

TileMismatchMonitor::BlobCellCounts TileMismatchMonitor::judge_blob_cells(TileKey key, std::size_t& next) const {
  BlobCellCounts out;
  while (next < blob_hits_.size() && blob_hits_[next].tile < key) ++next;
  while (next < blob_hits_.size() && blob_hits_[next].tile == key) {
    // One cell: the covariance of the scan's points in it (offsets from the
    // map cell's mean, small numbers: the one-pass sums are exact enough).
    const std::uint64_t cell = blob_hits_[next].cell;
    const double map_thinnest = blob_hits_[next].cell_thinnest_variance;
    std::uint64_t n = 0;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero(), ray_sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d sum2 = Eigen::Matrix3d::Zero();
    for (; next < blob_hits_.size() && blob_hits_[next].tile == key && blob_hits_[next].cell == cell; ++next) {
      ++n;
      const Eigen::Vector3d q = blob_hits_[next].offset.cast<double>();
      sum += q;
      sum2 += q * q.transpose();
      ray_sum += blob_hits_[next].ray.cast<double>();
    }
    if (n < settings_.blob_min_cell_points) continue;
    const double count = static_cast<double>(n);
    const Eigen::Vector3d mean = sum / count;
    const Eigen::Matrix3d covariance = (sum2 - count * mean * mean.transpose()) / (count - 1.0);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
    eig.computeDirect(covariance);
    const double ratio = settings_.blob_max_scan_thickness;
    const double thin = ratio * ratio * map_thinnest;
    const bool line = eig.eigenvalues()(1) <= thin;  // one ring across a surface
    bool surface = line;
    if (!surface && eig.eigenvalues()(0) <= thin) {
      // A plane: a surface, unless its thin axis is the elevation direction
      // (one ring through a volume spreads in azimuth and depth alone).
      const Eigen::Vector3d u = ray_sum.normalized();
      const Eigen::Vector3d horizontal(u.x(), u.y(), 0.0);
      const Eigen::Vector3d elevation =
          horizontal.norm() > 1e-6
              ? Eigen::Vector3d(-u.z() * horizontal.normalized() + horizontal.norm() * Eigen::Vector3d::UnitZ())
              : Eigen::Vector3d::UnitX();
      surface = std::abs(eig.eigenvectors().col(0).dot(elevation)) < settings_.blob_ring_plane_cos;
    }
    const double margin_m = settings_.blob_front_margin_sigmas * std::sqrt(map_thinnest);
    if (surface && settings_.blob_needs_map_in_front && !map_in_front_of(eig, line, mean, ray_sum, margin_m)) {
      ++out.near_face_cells;
      continue;
    }
    if (surface) {
      ++out.blurred_cells;
      out.blurred_points += n;
    } else if (eig.eigenvalues()(0) > thin) {
      ++out.permeable_cells;
    }
  }
  return out;
}

double TileMismatchMonitor::strength_of(const WindowCounts& w, std::uint64_t static_unexplained,
                                        std::uint64_t static_unsupported, double weighted_unsupported,
                                        std::uint32_t static_clusters, const BlobCellCounts& blobs) const {
  const TileMismatchSettings& s = settings_;
  // A symptom without enough data to be measured says nothing: -1 (ok).
  double strength = -1.0;
  if (w.points >= s.min_points) {
    const double points = static_cast<double>(w.points);
    const double unexplained = static_cast<double>(static_unexplained) / points;
    strength = std::max(strength, excess(unexplained, s.suspect_unexplained, s.broken_unexplained));
    const double unsupported = static_cast<double>(static_unsupported) / points;
    strength =
        std::max(strength, excess(unsupported, s.suspect_static_unsupported_ratio, s.broken_static_unsupported_ratio));
    const double blob = static_cast<double>(blobs.blurred_points) / points;
    strength = std::max(strength, excess(blob, s.suspect_blob_ratio, s.broken_blob_ratio));
  }
  if (w.rays >= s.min_rays) {
    const double violation = static_cast<double>(w.violating_rays) / static_cast<double>(w.rays);
    const ViolationThresholds at = violation_thresholds(s, w.rays);
    double v = excess(violation, at.suspect, at.broken);
    if (w.violating_rays < s.min_violating_rays) v = std::min(v, kFewRaysStrength);
    strength = std::max(strength, v);
  }
  double structure =
      excess(static_cast<double>(static_unsupported), static_cast<double>(s.suspect_new_structure_points),
             static_cast<double>(s.broken_new_structure_points));
  if (s.new_structure_range_weight.enabled() && weighted_unsupported > static_cast<double>(static_unsupported)) {
    // Far returns weighted by the surface they stand for; a few of them
    // alone at most just under one broken window (as few violating rays).
    double far = excess(weighted_unsupported, static_cast<double>(s.suspect_new_structure_points),
                        static_cast<double>(s.broken_new_structure_points));
    if (static_unsupported < s.broken_new_structure_points) far = std::min(far, kFewRaysStrength);
    structure = std::max(structure, far);
  }
  // The two place counts speak only when suspect or worse: a few clusters
  // of new static voxels, or a blob cell or two (a small box that fits in
  // one cell is one blob however close), are what intact tiles show, no
  // sign that a tile is intact (as a negative strength the clusters took
  // the ok windows' credit away).
  const auto when_suspect = [](std::uint32_t count, std::uint32_t suspect, std::uint32_t broken) {
    const double e = excess(static_cast<double>(count), static_cast<double>(suspect), static_cast<double>(broken));
    return e >= 0.0 ? e : -1.0;
  };
  const double scattered =
      when_suspect(static_clusters, s.suspect_new_structure_clusters, s.broken_new_structure_clusters);
  const double blurred = when_suspect(blobs.blurred_cells, s.suspect_blob_cells, s.broken_blob_cells);
  return std::max({strength, structure, scattered, blurred});
}

void TileMismatchMonitor::close_window(MismatchUpdate& update) {
  const std::int64_t index = *window_index_;
  // A tile's scatter history lives while its octree does, so its memory is
  // bounded by the resident tiles, not by every tile ever seen.
  for (auto& [key, track] : tracks_) {
    if (track.scatter.voxels() > 0 && !checker_->has_tile(key)) track.scatter = NewStructureScatter();
    if (track.surface.voxels() > 0 && !checker_->has_tile(key)) track.surface = NewStructureSurface();
  }
  // Sorted by tile in window_'s order, then cell: walked along with window_.
  std::sort(blob_hits_.begin(), blob_hits_.end());
  std::size_t next_blob_hit = 0;
  for (auto& [key, w] : window_) {
    // Tiles the map window knows nothing about (beyond it, or still loading)
    // are not judged: no evidence either way.
    if (w.map.presence == TileMapState::Presence::kUnknown) continue;
    const bool enough_points = w.points >= settings_.min_points;
    const bool enough_rays = w.rays >= settings_.min_rays;
    // A window too thin for the window test still adds its rays and points
    // to the per-observation test, at their real (weak) weight.
    const bool observation_test = settings_.observation_condemn_llr > 0.0;
    const bool place_test = settings_.violated_place_condemn_llr > 0.0;
    const bool window_test = enough_points || enough_rays;
    if (!window_test && !observation_test && !place_test) continue;
    if (w.scans > 0 && w.disagreement_sum_m / w.scans > settings_.max_pose_disagreement_m) {
      ++totals_.windows_unposed;
      continue;
    }
    if (w.scans > 0 && 2 * w.shift_explained_scans >= w.scans &&
        static_cast<double>(w.points - w.inliers) >=
            settings_.shift_test_min_misfit_share * static_cast<double>(w.points)) {
      // Most of the window's scans of this tile fit the map once moved
      // along the robot's heading, and most of its points misfit in place:
      // the pose is off, not the map. (A strip of removed points along a
      // facade also fits once moved onto the facade beyond it, but leaves
      // the rest of the tile fitting: sim800c2's (-8,-1), 6 % misfits.)
      ++totals_.windows_shift_explained;
      continue;
    }
    TileTrack& track = tracks_[key];
    if (track.version != w.map.version) {
      // Another version is another map: its history does not carry over.
      track.state = TileJudgement::kOk;
      track.ok_windows = 0;
      track.evidence_sum = 0.0;
      track.version = w.map.version;
      track.observation_llr = 0.0;
      track.counted_places.clear();
      track.place_llr = 0.0;
      track.violated_places.clear();
      track.scatter.clear();
      track.surface.clear();
    }
    // Unsupported points in fine voxels hit by min_static_scans scans or
    // more: static structure the map does not have. Points of a tile without
    // an octree count only when the map has no such tile (not while its
    // octree is still being built).
    // The same persistence tells the unexplained points of static structure
    // from those of moving cars and pedestrians: in a tile glimpsed at 40 m
    // down a cross street (far asphalt returns little) a passing car can be
    // most of the tile's points, all unexplained; it never stays in a fine
    // voxel for min_static_scans scans. Only static ones count.
    std::uint64_t static_unsupported = 0;
    double weighted_unsupported = 0.0;        // ...by range (new_structure_range_weight)
    std::uint64_t descending_unweighted = 0;  // far returns of descending rays, counted 1
    std::uint64_t static_unexplained = 0;
    std::uint64_t vegetation_points = 0;
    std::uint64_t persistent_points = 0;  // ...static by persistence alone (before vegetation)
    NewObservations fresh;
    fresh.points = w.points;
    const double res = checker_->settings().resolution_m;
    static_voxels_.clear();
    new_places_.clear();
    static_counts_.clear();
    {
      auto& cells = w.unsupported_voxels;
      if (w.map.presence == TileMapState::Presence::kAbsent) {
        cells.insert(cells.end(), w.no_octree_voxels.begin(), w.no_octree_voxels.end());
      }
      std::sort(cells.begin(), cells.end(), [](const auto& a, const auto& b) {
        return a.first != b.first ? a.first < b.first : (a.second & kScanMask) < (b.second & kScanMask);
      });
      // The voxels join the tile's history of windows (new_structure_surface.hpp).
      const std::uint32_t persistent_windows = settings_.new_structure_persistent_windows;
      if (persistent_windows > 0) {
        window_voxels_.clear();
        for (const auto& cell : cells) {
          if (window_voxels_.empty() || window_voxels_.back() != cell.first) window_voxels_.push_back(cell.first);
        }
        track.surface.add(window_voxels_, index, persistent_windows, settings_.scatter_history_voxels);
      }
      for (std::size_t b = 0; b < cells.size();) {
        std::size_t e = b;
        std::uint32_t distinct = 0;
        std::uint32_t last_scan = 0;
        std::uint64_t unexplained = 0;
        while (e < cells.size() && cells[e].first == cells[b].first) {
          const std::uint32_t scan = cells[e].second & kScanMask;
          if (e == b || scan != last_scan) ++distinct;
          last_scan = scan;
          if (cells[e].second & kUnexplainedBit) ++unexplained;
          ++e;
        }
        // Static: hit in min_static_scans scans of this window, or in
        // persistent_windows windows of the tile's (a surface a mover is not).
        const bool persistent = distinct < settings_.min_static_scans && persistent_windows > 0 &&
                                track.surface.windows_of(cells[b].first) >= persistent_windows;
        if (persistent) persistent_points += e - b;
        if (distinct >= settings_.min_static_scans || persistent) {
          const VoxelKey k = VoxelKey::unpack(cells[b].first);
          const Eigen::Vector3d centre = (Eigen::Vector3d(k.ix, k.iy, k.iz) + Eigen::Vector3d::Constant(0.5)) * res;
          if (settings_.vegetation_radius_voxels > 0 &&
              checker_->permeable_near(centre, settings_.vegetation_radius_voxels)) {
            vegetation_points += e - b;  // foliage that grew: not structure
          } else {
            static_voxels_.push_back(cells[b].first);  // cells are sorted by key: so is this
            static_counts_.emplace_back(e - b, unexplained | (persistent ? kPersistentOnlyBit : 0));
          }
        }
        b = e;
      }
    }
    // Foliage the map has nothing of (a hedge planted since the survey):
    // clusters whose returns scatter in depth (new_structure_scatter.hpp).
    scatter_judged_points_ = 0;
    scatter_thickness_m_ = 0.0;
    const std::uint64_t scatter_foliage_points =
        settings_.scatter_foliage && !static_voxels_.empty() ? drop_scattering_foliage(track, w) : 0;
    vegetation_points += scatter_foliage_points;
    if (settings_.survey_lines_stop_at_seen_surfaces) {
      seen_pending_.insert(seen_pending_.end(), static_voxels_.begin(), static_voxels_.end());
    }
    for (std::size_t i = 0; i < static_voxels_.size(); ++i) {
      const std::uint64_t points_in_voxel = static_counts_[i].first;
      const std::uint64_t unexplained_in_voxel = static_counts_[i].second & ~kPersistentOnlyBit;
      static_unsupported += points_in_voxel;
      if (settings_.new_structure_range_weight.enabled()) {
        const VoxelKey k = VoxelKey::unpack(static_voxels_[i]);
        const Eigen::Vector3d centre = (Eigen::Vector3d(k.ix, k.iy, k.iz) + Eigen::Vector3d::Constant(0.5)) * res;
        const Eigen::Vector3d d = centre - last_sensor_m_;
        const double range2 = d.squaredNorm();
        const double weight =
            settings_.new_structure_range_weight.weight_at_range2(range2, std::atan2(d.z(), d.head<2>().norm()));
        weighted_unsupported += static_cast<double>(points_in_voxel) * weight;
        if (weight == 1.0 && settings_.new_structure_range_weight.weight_at_range2(range2) > 1.0) {
          descending_unweighted += points_in_voxel;
        }
      } else {
        weighted_unsupported += static_cast<double>(points_in_voxel);
      }
      static_unexplained += unexplained_in_voxel;
      if (unexplained_in_voxel > 0 && track.counted_places.contains(static_voxels_[i])) {
        fresh.points -= std::min<std::uint64_t>(fresh.points, points_in_voxel);  // a counted place seen again
      } else {
        if (unexplained_in_voxel > 0) new_places_.push_back(static_voxels_[i]);
        fresh.static_points += points_in_voxel;
        fresh.static_unexplained += unexplained_in_voxel;
        ++fresh.static_voxels;
      }
    }
    const double points = static_cast<double>(std::max<std::uint64_t>(w.points, 1));
    const double inlier_ratio = enough_points ? static_cast<double>(w.inliers) / points : 1.0;
    const double unexplained_ratio = enough_points ? static_cast<double>(static_unexplained) / points : 0.0;
    const double violation_ratio =
        enough_rays ? static_cast<double>(w.violating_rays) / static_cast<double>(w.rays) : 0.0;
    // Three symptoms, each with a suspect and a broken level: points the
    // NDT map cannot explain at all, rays through map surfaces (a ratio,
    // and enough violating rays that a handful of rays cannot condemn a
    // tile), and static structure the map lacks (a count: a hoarding or a
    // parked container is a change whatever else the tile holds, while a
    // ratio would dilute it in a busy tile).
    // Places are counted on the window's own static voxels: persistent ones
    // add returns, not places (they bridge a far surface's places into one,
    // which the range weight would take for a compact object).
    std::uint32_t static_clusters = 0;
    if (window_test && settings_.new_structure_persistent_windows > 0) {
      window_voxels_.clear();
      for (std::size_t i = 0; i < static_voxels_.size(); ++i) {
        if (!(static_counts_[i].second & kPersistentOnlyBit)) window_voxels_.push_back(static_voxels_[i]);
      }
      static_voxels_.swap(window_voxels_);
      static_clusters = count_static_clusters();
      static_voxels_.swap(window_voxels_);
    } else if (window_test) {
      static_clusters = count_static_clusters();
    }
    // The range weight only where its returns stand for a surface the survey
    // would have sampled (new_structure_range_weight.hpp); else they count 1.
    const bool range_weighted = settings_.new_structure_range_weight.applies(
        static_clusters, w.unsupported + w.no_octree, w.hidden_from_survey);
    if (!range_weighted) weighted_unsupported = static_cast<double>(static_unsupported);
    const BlobCellCounts blobs = window_test ? judge_blob_cells(key, next_blob_hit) : BlobCellCounts{};
    double strength = window_test ? strength_of(w, static_unexplained, static_unsupported, weighted_unsupported,
                                                static_clusters, blobs)
                                  : -1.0;
    // The sub-tile test (region_grid): the tile or its most violated region.
    const bool region_test = window_test && settings_.region_grid > 1;
    const RegionStrength region = region_test ? region_violation_strength(settings_, region_threshold_scale_,
                                                                          w.region_rays, w.region_violating_rays)
                                              : RegionStrength{};
    strength = std::max(strength, region.strength);
    TileJudgement evidence = strength >= 1.0   ? TileJudgement::kBroken
                             : strength >= 0.0 ? TileJudgement::kSuspect
                                               : TileJudgement::kOk;
    if (window_test) ++totals_.windows_judged;

    // Sequential tests (Page's CUSUM): suspect-or-worse windows add their
    // strength, ok ones take back up to ok_credit; every window adds the
    // log-likelihood ratio of its observations (observation_* settings).
    const TileJudgement before = track.state;
    if (window_test) {
      const double step = strength >= 0.0 ? std::min(strength, settings_.condemn_evidence)
                                          : std::max(strength, -1.0) * settings_.ok_credit;
      track.evidence_sum = std::max(0.0, track.evidence_sum + step);
      if (evidence == TileJudgement::kOk) {
        ++track.ok_windows;
      } else {
        track.ok_windows = 0;  // suspect: neither condemns nor clears
      }
    }
    const double observation_llr = observation_test ? observation_step(w, fresh) : 0.0;
    track.observation_llr = std::max(0.0, track.observation_llr + observation_llr);
    for (const std::uint64_t place : new_places_) track.counted_places.add(place);
    // Violated places (violated_place_condemn_llr): every window, thin ones too.
    const PlaceObservations places = place_test ? violated_places_of(w, track) : PlaceObservations{};
    const double place_llr = place_test ? place_step(places) : 0.0;
    track.place_llr = std::max(0.0, track.place_llr + place_llr);
    for (const std::uint64_t place : new_violated_places_) track.violated_places.add(place);
    const bool places_condemn = place_test && track.place_llr >= settings_.violated_place_condemn_llr;
    const bool observations_condemn =
        (observation_test && track.observation_llr >= settings_.observation_condemn_llr) || places_condemn;
    if (track.state != TileJudgement::kBroken) {
      if (track.evidence_sum >= settings_.condemn_evidence || observations_condemn) {
        track.state = TileJudgement::kBroken;
        // The window that condemns says so in its own evidence, too: the
        // fusion weighs a condemning ok window as intact.
        if (evidence == TileJudgement::kOk) evidence = TileJudgement::kSuspect;
        track.ok_windows = 0;
      } else if (window_test) {
        track.state = evidence == TileJudgement::kOk ? TileJudgement::kOk : TileJudgement::kSuspect;
      }
    } else if (track.ok_windows >= settings_.clear_after) {
      track.state = TileJudgement::kOk;
      track.evidence_sum = 0.0;
      track.observation_llr = 0.0;
      track.counted_places.clear();
      track.place_llr = 0.0;
      track.violated_places.clear();
      track.surface.clear();
    }
    if (track.state == TileJudgement::kBroken && before != TileJudgement::kBroken) {
      update.became_broken.push_back(key);
      ++totals_.broken_events;
    } else if (before == TileJudgement::kBroken && track.state != TileJudgement::kBroken) {
      update.became_ok.push_back(key);
      ++totals_.cleared_events;
    }

    // Ok evidence is reported every ok_report_interval_s, also for a tile
    // still judged broken (it stays excluded until clear_after ok windows):
    // the fusion gets fresh positive evidence at one steady rate per tile.
    const bool vegetation_change =
        vegetation_points >= settings_.vegetation_points || w.foliage_rays >= settings_.vegetation_rays;
    const bool quiet = evidence == TileJudgement::kOk && before == track.state && !vegetation_change;  // news
    if (quiet && window_end_stamp_s_ - track.last_report_s < settings_.ok_report_interval_s) continue;
    // A window too thin for the window test is reported only when it changes the tile's state.
    if (!window_test && before == track.state) continue;
    track.last_report_s = window_end_stamp_s_;

    MismatchReport r;
    r.report_uid = report_uid(settings_.robot_id, key, w.map.version, index);
    r.key = key;
    r.robot_id = settings_.robot_id;
    r.observed_unix_ms =
        static_cast<std::int64_t>(std::llround(1000.0 * (window_end_stamp_s_ + settings_.unix_offset_s)));
    r.tile_version = w.map.version;
    r.points_in_tile = w.points;
    r.inlier_ratio = inlier_ratio;
    r.unexplained_ratio = unexplained_ratio;
    r.free_space_violation_ratio = violation_ratio;
    r.pose_disagreement_m = w.scans > 0 ? w.disagreement_sum_m / w.scans : 0.0;
    r.pose_std_m = w.pose_std_m;
    nlohmann::json detail = {
        {"stamp_s", window_end_stamp_s_},
        {"first_seen_s", track.first_seen_s ? *track.first_seen_s : window_end_stamp_s_},
        {"window_index", index},
        {"window_s", settings_.window_s},
        {"judgement", judgement_name(track.state)},
        {"condemns", track.state == TileJudgement::kBroken && before != TileJudgement::kBroken},
        {"evidence", judgement_name(evidence)},
        {"strength", strength},
        {"sequential_evidence", track.evidence_sum},
        {"observation_llr", observation_llr},
        {"observation_evidence", track.observation_llr},
        {"observations_condemn", observations_condemn},
        {"observation_new_places", new_places_.size()},
        {"place_llr", place_llr},
        {"place_evidence", track.place_llr},
        {"places_condemn", places_condemn},
        {"violated_new_places", places.new_places},
        {"violated_new_rays", places.new_rays},
        {"violated_place_trials", places.trials},
        {"violated_foliage_places", places.foliage_places},
        {"violated_excused_rays", places.excused_rays},
        {"window_judged", window_test},
        {"tile_in_map", w.map.presence == TileMapState::Presence::kResident},
        {"scans", w.scans},
        {"points", w.points},
        {"inliers", w.inliers},
        {"unexplained", w.unexplained},
        {"static_unexplained", static_unexplained},
        {"rays", w.rays},
        {"violating_rays", w.violating_rays},
        {"violated_voxels", w.violated_voxels},
        {"supported_rays", w.supported_rays},
        {"unsupported", w.unsupported},
        {"no_octree", w.no_octree},
        {"static_unsupported", static_unsupported},
        {"persistent_points", persistent_points},
        {"static_unsupported_weighted", weighted_unsupported},
        {"static_unsupported_descending", descending_unweighted},
        {"range_weighted", range_weighted},
        {"static_clusters", static_clusters},
        {"blob_points", w.blob_points},
        {"blob_cells", blobs.blurred_cells},
        {"blurred_points", blobs.blurred_points},
        {"permeable_cells", blobs.permeable_cells},
        {"near_face_cells", blobs.near_face_cells},
        {"permeable_rays", w.permeable_rays},
        {"uncovered", w.uncovered},
        {"behind_foliage", w.behind_foliage},
        {"hidden_from_survey", w.hidden_from_survey},
        {"vegetation_points", vegetation_points},
        {"scatter_foliage_points", scatter_foliage_points},
        {"scatter_judged_points", scatter_judged_points_},
        {"scatter_thickness_m", scatter_thickness_m_},
        {"foliage_rays", w.foliage_rays},
        {"vegetation_change", vegetation_change},
    };
    if (region_test) {
      detail["region_strength"] = region.strength;
      detail["region"] = region.region;
      detail["region_rays"] = region.region >= 0 ? w.region_rays[static_cast<std::size_t>(region.region)] : 0u;
      detail["region_violating_rays"] =
          region.region >= 0 ? w.region_violating_rays[static_cast<std::size_t>(region.region)] : 0u;
    }
    r.detail_json = detail.dump();
    ++totals_.reports;
    if (track.state == TileJudgement::kSuspect) ++totals_.reports_suspect;
    if (track.state == TileJudgement::kBroken) ++totals_.reports_broken;
    update.reports.push_back(std::move(r));
  }
  window_.clear();
  blob_hits_.clear();
  seen_surfaces_.add(seen_pending_, last_sensor_m_, kSeenSurfacesKeepRadiusM);
}

}  // namespace fleetmap
