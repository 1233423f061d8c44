#include "localizer/tile_mismatch_monitor.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>

#include "localizer/mismatch_point_record.hpp"
#include "localizer/survey_foliage_rays.hpp"
#include "localizer/tile_region_test.hpp"
#include "localizer/voxel_key.hpp"

namespace fleetmap {
namespace {

// Why an unsupported point is not absence evidence (unjudged_).
constexpr std::uint8_t kBeyondHorizon = 1, kBehindFoliage = 2, kHiddenFromSurvey = 3;

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// target.find(key). No memo in front: the target's presence bitmap answers
// the blocks' empty voxels from the cache already, and a memo cost more
// than it saved.
const NdtTarget::Cell* find_cell(const NdtTarget& target, const VoxelKey& key) {
  const std::uint32_t index = target.cell_index(key);
  return index == NdtTarget::kNoCell ? nullptr : &target.cells()[index];
}

// Squared Mahalanobis distance of p to the nearest-fitting cell of the
// 3x3x3 voxel block around it (+inf when the block has no cell), and that
// cell. `own`: the cell of the centre voxel (find_cell), looked up once by the caller.
double best_mahalanobis2(const NdtTarget& target, const Eigen::Vector3d& p_target_m, const VoxelKey& center,
                         const NdtTarget::Cell* own, const NdtTarget::Cell*& best_cell) {
  double best = std::numeric_limits<double>::infinity();
  best_cell = nullptr;
  auto score_cell = [&](const NdtTarget::Cell* cell) {
    if (!cell) return;
    const Eigen::Vector3d q = p_target_m - cell->mean_m;
    const double m2 = q.dot(cell->inverse_covariance * q);
    if (m2 < best) {
      best = m2;
      best_cell = cell;
    }
  };
  // The neighbours' cells are found and their lines prefetched first, then
  // scored in the same order (the same minimum and the same cell): the ~13
  // cells a ray hit finds are mostly cache misses, which a search reading
  // each cell as it finds it waits for one after the other.
  std::uint32_t index[26];
  int n = 0;
  for (int dz = -1; dz <= 1; ++dz) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        if (dx == 0 && dy == 0 && dz == 0) continue;
        const std::uint32_t i = target.cell_index(VoxelKey{center.ix + dx, center.iy + dy, center.iz + dz});
        if (i == NdtTarget::kNoCell) continue;
        const char* line = reinterpret_cast<const char*>(&target.cells()[i]);
        __builtin_prefetch(line);  // a 96-byte cell spans two or three lines
        __builtin_prefetch(line + 64);
        __builtin_prefetch(line + sizeof(NdtTarget::Cell) - 1);
        index[n++] = i;
      }
    }
  }
  score_cell(own);
  for (int k = 0; k < n; ++k) score_cell(&target.cells()[index[k]]);
  return best;
}

// What the 3x3x3 block around p says of it, as best_mahalanobis2's minimum
// would (1: within `gate` of some cell, 2: cells, none within it, 3: no
// cell), but stopping at the first cell within the gate, own voxel first:
// most points fit the cell of their own voxel (`own`, as best_mahalanobis2's).
std::uint8_t block_fit(const NdtTarget& target, const Eigen::Vector3d& p_target_m, const VoxelKey& center,
                       const NdtTarget::Cell* own, double gate) {
  bool any = false;  // a cell at a finite distance: best_mahalanobis2's minimum is finite
  auto cell_fits = [&](const NdtTarget::Cell* cell) {
    if (!cell) return false;
    const Eigen::Vector3d q = p_target_m - cell->mean_m;
    const double m2 = q.dot(cell->inverse_covariance * q);
    any = any || m2 < std::numeric_limits<double>::infinity();
    return m2 <= gate;
  };
  auto fits = [&](const VoxelKey& key) { return cell_fits(find_cell(target, key)); };
  if (cell_fits(own)) return 1;
  for (int dz = -1; dz <= 1; ++dz) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        if (dx == 0 && dy == 0 && dz == 0) continue;
        if (fits(VoxelKey{center.ix + dx, center.iy + dy, center.iz + dz})) return 1;
      }
    }
  }
  return any ? 2 : 3;
}

// The normal of a planar cell: the direction of least spread, i.e. the
// dominant eigenvector of the inverse covariance (power iteration; planar
// cells have an eigenvalue ratio of up to 1/min_eigenvalue_ratio, so a few
// steps suffice). Zero when the cell is not clearly planar.
Eigen::Vector3f cell_normal(const NdtTarget::Cell& cell) {
  const Eigen::Matrix3d& A = cell.inverse_covariance;
  Eigen::Vector3d v(0.5773502691896258, 0.5773502691896258, 0.5773502691896258);
  for (int k = 0; k < 6; ++k) {
    v = A * v;
    const double n = v.norm();
    if (!(n > 0.0) || !std::isfinite(n)) return Eigen::Vector3f::Zero();
    v /= n;
  }
  // Rayleigh quotient vs trace: planar when one eigenvalue dominates.
  const double lambda = v.dot(A * v);
  if (lambda > 0.8 * A.trace()) return v.cast<float>();
  return Eigen::Vector3f::Zero();
}

}  // namespace

// Displaced map points fill a cell evenly (on sim800c's noise tiles, 0.6 m
// of displacement gives every 1 m cell 0.23-0.29 m of spread each way)
// where a survey's surfaces are planes (thin in one direction), edges and
// corners (an L of two faces: thinnest / widest variance ~0.25).
namespace {
// The cell's thinnest variance when it is a blob (is_blob_cell), else 0.
double blob_thinnest_variance(const NdtTarget::Cell& cell, const TileMismatchSettings& settings) {
  // The largest precision is at least the largest diagonal entry, so a cell
  // with one above 1 / blob_min_sigma_m^2 (a plane's normal direction, most
  // cells) is thinner than a blob: no eigen solve. The margin keeps the
  // solver's rounding on the same side.
  const Eigen::Matrix3d& a = cell.inverse_covariance;
  const double precision_limit = (1.0 + 1e-6) / (settings.blob_min_sigma_m * settings.blob_min_sigma_m);
  if (a(0, 0) > precision_limit || a(1, 1) > precision_limit || a(2, 2) > precision_limit) return 0.0;
  // ...and the smallest precision is at most the smallest diagonal entry,
  // so one below blob_isotropy times the largest rules out an isotropic cell.
  const double diagonal_max = std::max({a(0, 0), a(1, 1), a(2, 2)});
  const double diagonal_min = std::min({a(0, 0), a(1, 1), a(2, 2)});
  if (diagonal_min < (1.0 - 1e-6) * settings.blob_isotropy * diagonal_max) return 0.0;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
  eig.computeDirect(cell.inverse_covariance, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d precisions = eig.eigenvalues();  // ascending: the widest variance first
  if (!(precisions(0) > 0.0) || !std::isfinite(precisions(2))) return 0.0;
  const double thinnest = 1.0 / precisions(2), widest = 1.0 / precisions(0);
  const bool blob =
      thinnest >= settings.blob_min_sigma_m * settings.blob_min_sigma_m && thinnest >= settings.blob_isotropy * widest;
  return blob ? thinnest : 0.0;
}
}  // namespace

bool is_blob_cell(const NdtTarget::Cell& cell, const TileMismatchSettings& settings) {
  return blob_thinnest_variance(cell, settings) > 0.0;
}

const char* judgement_name(TileJudgement judgement) {
  switch (judgement) {
    case TileJudgement::kOk: return "ok";
    case TileJudgement::kSuspect: return "suspect";
    case TileJudgement::kBroken: return "broken";
  }
  return "unknown";
}

Result<std::unique_ptr<TileMismatchMonitor>> TileMismatchMonitor::create(const TileMismatchSettings& settings,
                                                                         double tile_size_m) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  FreeSpaceSettings free_space = settings.free_space;
  free_space.region_grid = settings.region_grid;  // the checker counts the regions' rays
  FLEETMAP_ASSIGN_OR_RETURN(auto checker, FreeSpaceChecker::create(free_space, tile_size_m));
  return std::unique_ptr<TileMismatchMonitor>(new TileMismatchMonitor(settings, tile_size_m, std::move(checker)));
}

TileMismatchMonitor::TileMismatchMonitor(const TileMismatchSettings& settings, double tile_size_m,
                                         std::unique_ptr<FreeSpaceChecker> checker)
    : settings_(settings),
      tile_size_m_(tile_size_m),
      region_threshold_scale_(
          bonferroni_threshold_scale(settings.region_alpha, settings.region_grid * settings.region_grid)),
      checker_(std::move(checker)),
      seen_surfaces_(checker_->settings().resolution_m) {}

TileMismatchMonitor::~TileMismatchMonitor() = default;

Status TileMismatchMonitor::on_tile_loaded(const TileCloud& cloud, bool rebuilt) {
  return checker_->add_tile(cloud,
                            rebuilt ? FreeSpaceChecker::TileContent::kLater : FreeSpaceChecker::TileContent::kSurvey);
}
void TileMismatchMonitor::on_tile_unloaded(TileKey key) { checker_->remove_tile(key); }
Status TileMismatchMonitor::on_tile_loaded_ahead(const TileCloud& cloud, bool rebuilt) {
  return checker_->prepare_tile(
      cloud, rebuilt ? FreeSpaceChecker::TileContent::kLater : FreeSpaceChecker::TileContent::kSurvey);
}
void TileMismatchMonitor::on_tile_dropped_ahead(TileKey key) { checker_->drop_prepared_tile(key); }

std::string TileMismatchMonitor::report_uid(const std::string& robot_id, TileKey key, std::int64_t version,
                                            std::int64_t window_index) {
  std::ostringstream uid;
  uid << robot_id << "/" << key.ix << "," << key.iy << "/v" << version << "/w" << window_index;
  return uid.str();
}

TileKey TileMismatchMonitor::tile_of(const Eigen::Vector3d& p) const {
  return TileKey{static_cast<std::int32_t>(std::floor(p.x() / tile_size_m_)),
                 static_cast<std::int32_t>(std::floor(p.y() / tile_size_m_))};
}

TileJudgement TileMismatchMonitor::judgement(TileKey key) const {
  auto it = tracks_.find(key);
  return it == tracks_.end() ? TileJudgement::kOk : it->second.state;
}

double TileMismatchMonitor::evidence_sum(TileKey key) const {
  auto it = tracks_.find(key);
  return it == tracks_.end() ? 0.0 : it->second.evidence_sum;
}

double TileMismatchMonitor::observation_evidence(TileKey key) const {
  auto it = tracks_.find(key);
  return it == tracks_.end() ? 0.0 : it->second.observation_llr;
}

double TileMismatchMonitor::place_evidence(TileKey key) const {
  auto it = tracks_.find(key);
  return it == tracks_.end() ? 0.0 : it->second.place_llr;
}

namespace {
// The azimuth sector of p_m seen from sensor_m, of `bins` (> 0) from -pi.
std::size_t horizon_bin(const Eigen::Vector3d& sensor_m, const Eigen::Vector3d& p_m, std::size_t bins) {
  constexpr double kPi = 3.14159265358979323846;
  const double dx = p_m.x() - sensor_m.x(), dy = p_m.y() - sensor_m.y();
  return std::min(static_cast<std::size_t>((std::atan2(dy, dx) + kPi) / (2.0 * kPi) * static_cast<double>(bins)),
                  bins - 1);
}

// Whether p_m lies beyond the map's horizon (non-empty) in its sector `bin`.
bool beyond_sector_horizon(const std::vector<float>& horizon_m, const TileMismatchSettings& settings,
                           const Eigen::Vector3d& sensor_m, const Eigen::Vector3d& p_m, std::size_t bin) {
  const double dx = p_m.x() - sensor_m.x(), dy = p_m.y() - sensor_m.y();
  const double horizon = horizon_m[bin];
  return horizon >= settings.coverage_min_range_m &&
         std::sqrt(dx * dx + dy * dy) > horizon - settings.coverage_margin_m;
}
}  // namespace

void TileMismatchMonitor::compute_horizon(const Eigen::Vector3d& sensor_m) {
  horizon_m_.resize(static_cast<std::size_t>(settings_.coverage_bins));
  // Only the sectors of this scan's unsupported points are read (beyond_horizon).
  checker_->map_horizon(sensor_m, horizon_m_, &horizon_wanted_);
}

bool TileMismatchMonitor::beyond_horizon(const Eigen::Vector3d& sensor_m, const Eigen::Vector3d& p_m) const {
  if (horizon_m_.empty()) return false;
  return beyond_sector_horizon(horizon_m_, settings_, sensor_m, p_m, horizon_bin(sensor_m, p_m, horizon_m_.size()));
}

std::vector<TileKey> TileMismatchMonitor::broken_tiles() const {
  std::vector<TileKey> out;
  for (const auto& [key, track] : tracks_) {
    if (track.state == TileJudgement::kBroken) out.push_back(key);
  }
  return out;
}

Result<MismatchUpdate> TileMismatchMonitor::observe(const MismatchScan& scan, const TileMapLookup& lookup) {
  if (!scan.target || !scan.points_sensor) return InvalidArgument("mismatch: scan without target or points");
  if (!std::isfinite(scan.stamp_s) || !scan.T_map_sensor.matrix().allFinite()) {
    return InvalidArgument("mismatch: non-finite stamp or pose");
  }
  const auto start = std::chrono::steady_clock::now();
  MismatchUpdate update;
  const auto window_index = static_cast<std::int64_t>(std::floor(scan.stamp_s / settings_.window_s));
  if (window_index_ && window_index != *window_index_) close_window(update);
  window_index_ = window_index;
  window_end_stamp_s_ = scan.stamp_s;

  const NdtTarget& target = *scan.target;
  const std::vector<Eigen::Vector3f>& points = *scan.points_sensor;
  const Eigen::Vector3d sensor_m = scan.T_map_sensor.translation();
  last_sensor_m_ = sensor_m;
  const double max_range2 = settings_.max_range_m * settings_.max_range_m;
  const double gate = settings_.inlier_gate_mahalanobis2;
  verdicts_.resize(points.size());
  hits_m_.clear();
  hits_m_.reserve(points.size());
  hit_points_.clear();
  hit_points_.reserve(points.size());

  // The judged points (finite, in range, on the target's grid) in scan
  // order: the hits of the map support and ray tests. Known before the
  // per-point pass, so that pass knows which hits become rays.
  for (std::size_t i = 0; i < points.size(); ++i) {
    verdicts_[i].kind = 0;
    const Eigen::Vector3d p_sensor = points[i].cast<double>();
    if (!p_sensor.allFinite() || p_sensor.squaredNorm() > max_range2) continue;
    const Eigen::Vector3d p_map = scan.T_map_sensor * p_sensor;
    if (!target.key_of(p_map - target.origin_m())) continue;
    hits_m_.push_back(p_map);
    hit_points_.push_back(static_cast<std::uint32_t>(i));
  }
  // Only the hits check() casts rays to need the normal of their surface,
  // and only those need the best-fitting cell; for the others the first
  // cell within the gate settles what the map says.
  checker_->select_rays(sensor_m, hits_m_, ray_hits_, ray_weights_);
  normals_.assign(hits_m_.size(), Eigen::Vector3f::Zero());

  // Per judged point: its tile and what the map says about it (parallel, no allocation).
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, hits_m_.size(), 1024), [&](const tbb::blocked_range<std::size_t>& range) {
        // The first hit in the range that check() casts a ray to.
        auto next_ray = std::lower_bound(ray_hits_.begin(), ray_hits_.end(), static_cast<std::uint32_t>(range.begin()));
        const NdtTarget::Cell* last_own = nullptr;  // blob_thinnest_variance of the last hit's own cell
        double last_thinnest = 0.0;
        for (std::size_t h = range.begin(); h != range.end(); ++h) {
          PointVerdict& v = verdicts_[hit_points_[h]];
          const Eigen::Vector3d& p_map = hits_m_[h];
          v.tile = tile_of(p_map);
          const Eigen::Vector3d p_target = p_map - target.origin_m();
          const VoxelKey key = *target.key_of(p_target);
          const NdtTarget::Cell* own = find_cell(target, key);
          if (next_ray != ray_hits_.end() && *next_ray == h) {
            ++next_ray;
            const NdtTarget::Cell* cell = nullptr;
            const double m2 = best_mahalanobis2(target, p_target, key, own, cell);
            v.kind = m2 <= gate ? 1 : (std::isfinite(m2) ? 2 : 3);
            // The surface the ray ends on, for its free-space stop distance.
            if (v.kind == 1) normals_[h] = cell_normal(*cell);
          } else {
            v.kind = block_fit(target, p_target, key, own, gate);
          }
          // The blurred-map test judges the cell of the voxel the point
          // falls in (the best-fitting of 27 blurred cells is a lottery).
          // A function of the cell alone: runs of hits in one cell (the scan
          // comes voxel-sorted from the downsampling) reuse the last one's.
          if (own != last_own) {
            last_own = own;
            last_thinnest = own ? blob_thinnest_variance(*own, settings_) : 0.0;
          }
          const double thinnest = last_thinnest;
          v.in_blob = thinnest > 0.0;
          v.cell = key.packed();
          if (v.in_blob) {
            v.offset = (p_target - own->mean_m).cast<float>();
            v.ray = (p_map - sensor_m).normalized().cast<float>();
            v.cell_thinnest_variance = static_cast<float>(thinnest);
          }
        }
      });
  // Per tile sums (few tiles: a cached linear lookup into the window map).
  struct ScanTileCounts {
    std::size_t points = 0;   // of this scan in the tile, for first_seen
    std::size_t misfits = 0;  // ...of which not inliers, for the shift test
  };
  std::map<TileKey, ScanTileCounts> scan_tiles;
  auto tile_counts = scan_tiles.end();  // the last point's: runs of points share a tile
  for (const std::uint32_t i : hit_points_) {
    const PointVerdict& v = verdicts_[i];
    if (tile_counts == scan_tiles.end() || tile_counts->first != v.tile) {
      tile_counts = scan_tiles.try_emplace(v.tile).first;
    }
    ++tile_counts->second.points;
    if (v.kind != 1) ++tile_counts->second.misfits;
  }
  checker_->hit_keys(hits_m_, hit_keys_);  // shared by map_support and check
  checker_->map_support(hit_keys_, support_);
  // Points with no map support say something is new only where the survey
  // would have seen it: not beyond the map's horizon, not through foliage.
  // The horizon only for scans with such points (a few in most scans, none in many).
  bool have_horizon = false;
  unjudged_.assign(hits_m_.size(), 0);
  ask_.assign(hits_m_.size(), 0);
  horizon_wanted_.assign(static_cast<std::size_t>(settings_.coverage_bins), 0);
  // Each unsupported hit's sector, computed once for both loops (one atan2
  // a hit); horizon_m_ gets as many sectors (compute_horizon). Scratch of
  // this thread (observe is not reentrant), reused scan after scan.
  thread_local std::vector<std::uint32_t> horizon_bins;
  horizon_bins.resize(hits_m_.size());
  if (!horizon_wanted_.empty()) {
    for (std::size_t i = 0; i < hits_m_.size(); ++i) {
      if (support_[i] != FreeSpaceChecker::PointSupport::kSupported) {
        horizon_bins[i] = static_cast<std::uint32_t>(horizon_bin(sensor_m, hits_m_[i], horizon_wanted_.size()));
        horizon_wanted_[horizon_bins[i]] = 1;
      }
    }
  }
  for (std::size_t i = 0; i < hits_m_.size(); ++i) {
    if (support_[i] == FreeSpaceChecker::PointSupport::kSupported) continue;
    if (!have_horizon) {
      compute_horizon(sensor_m);
      have_horizon = true;
    }
    if (!horizon_m_.empty() && beyond_sector_horizon(horizon_m_, settings_, sensor_m, hits_m_[i], horizon_bins[i])) {
      unjudged_[i] = kBeyondHorizon;
    } else {
      ask_[i] = settings_.behind_foliage_unjudged ? 1 : 0;
    }
  }
  checker_->seen_through_foliage(sensor_m, hits_m_, ask_, foliage_);
  for (std::size_t i = 0; i < hits_m_.size(); ++i) {
    if (foliage_[i]) unjudged_[i] = kBehindFoliage;
  }
  const SurveyViewpoints* map_wide = settings_.survey_viewpoints && !settings_.survey_viewpoints->empty()
                                         ? settings_.survey_viewpoints.get()
                                         : nullptr;
  if (settings_.use_survey_viewpoints && (map_wide || checker_->tiles_with_viewpoints() > 0)) {
    const auto view_start = std::chrono::steady_clock::now();
    for (std::size_t i = 0; i < hits_m_.size(); ++i) {
      ask_[i] = support_[i] != FreeSpaceChecker::PointSupport::kSupported && unjudged_[i] == 0 ? 1 : 0;
    }
    const bool with_normals = settings_.survey_sees_traced_faces_from_front || settings_.survey_level_places;
    if (settings_.survey_sees_traced_faces_from_front) {
      traced_faces_.compute(sensor_m, hits_m_, ask_, settings_.traced_faces, face_normals_);
    } else if (with_normals) {
      face_normals_.assign(hits_m_.size(), Eigen::Vector3f::Zero());
    }
    if (settings_.survey_level_places) {
      level_places_.compute(sensor_m, hits_m_, ask_, settings_.level_places, face_normals_);
    }
    checker_->hidden_from_survey(map_wide, settings_.survey_lines, hits_m_, ask_, hidden_,
                                 settings_.survey_lines_stop_at_seen_surfaces ? &seen_surfaces_.keys() : nullptr,
                                 settings_.survey_seen_surface_min_distance_m, with_normals ? &face_normals_ : nullptr);
    for (std::size_t i = 0; i < hits_m_.size(); ++i) {
      if (hidden_[i]) unjudged_[i] = kHiddenFromSurvey;
    }
    totals_.survey_view_s += seconds_since(view_start);
  }
  const std::uint32_t scan_number = scan_counter_++;
  for (const auto& [key, c] : scan_tiles) {
    WindowCounts& w = window_[key];
    w.points += c.points;
    ++w.scans;
    w.disagreement_sum_m += scan.prediction_disagreement_m;
    w.pose_std_m = scan.pose_std_m;
    if (lookup) w.map = lookup(key);
    TileTrack& track = tracks_[key];
    if (!track.first_seen_s && c.points >= settings_.min_points_first_seen) track.first_seen_s = scan.stamp_s;
    if (c.misfits >= settings_.shift_test_min_misfits && explained_by_a_shift(scan, key, c.misfits)) {
      ++w.shift_explained_scans;
    }
  }
  {
    // hits_m_ holds the judged points (kind != 0) in scan order: h walks along.
    const double res = checker_->settings().resolution_m;
    auto it = window_.end();
    std::size_t h = 0;
    for (std::size_t i = 0; i < points.size(); ++i) {
      const PointVerdict& v = verdicts_[i];
      if (v.kind == 0) continue;
      const std::size_t hit = h++;
      if (it == window_.end() || it->first != v.tile) it = window_.find(v.tile);
      WindowCounts& w = it->second;
      if (v.kind == 1) ++w.inliers;
      if (v.in_blob) {
        ++w.blob_points;
        blob_hits_.push_back(BlobHit{v.tile, v.cell, v.offset, v.ray, v.cell_thinnest_variance});
      }
      const FreeSpaceChecker::PointSupport support = support_[hit];
      if (unjudged_[hit] == kBeyondHorizon) {
        ++w.uncovered;  // where the survey did not reach: no evidence of absence
        continue;
      }
      if (unjudged_[hit] == kBehindFoliage) {
        ++w.behind_foliage;  // seen through foliage, by chance as the survey was
        continue;
      }
      if (unjudged_[hit] == kHiddenFromSurvey) {
        ++w.hidden_from_survey;  // a place the survey never saw: the map knows nothing of it
        continue;
      }
      const bool no_octree = support == FreeSpaceChecker::PointSupport::kNoTile;
      // Unexplained needs both maps to agree: no NDT distribution near the
      // point and no map point within a fine voxel of it (or no such tile
      // in the map). The NDT target alone also lacks the cells of tiles at
      // the edge of its window and of sparse voxels (< 6 points), where the
      // tile's points are still there.
      if (v.kind == 3 && (support == FreeSpaceChecker::PointSupport::kUnsupported ||
                          (no_octree && w.map.presence == TileMapState::Presence::kAbsent))) {
        ++w.unexplained;
      }
      if (support == FreeSpaceChecker::PointSupport::kSupported) continue;
      if (no_octree) {
        ++w.no_octree;
      } else {
        ++w.unsupported;
      }
      // Fine voxel key, packed as VoxelKey packs (count_static_clusters
      // unpacks it; 21 bits per axis: +-4e5 voxels, far beyond a map frame).
      const Eigen::Vector3d& p = hits_m_[hit];
      const auto index = [&](double c) { return static_cast<std::int32_t>(std::floor(c / res)); };
      const bool unexplained = v.kind == 3 && (support == FreeSpaceChecker::PointSupport::kUnsupported ||
                                               w.map.presence == TileMapState::Presence::kAbsent);
      const std::uint64_t voxel = VoxelKey{index(p.x()), index(p.y()), index(p.z())}.packed();
      (no_octree ? w.no_octree_voxels : w.unsupported_voxels)
          .emplace_back(voxel, (scan_number & kScanMask) | (unexplained ? kUnexplainedBit : 0u));
      if (settings_.scatter_foliage && !no_octree) w.unsupported_points.emplace_back(voxel, p.cast<float>());
    }
  }
  // Free space: rays through the tiles' occupancy.
  const auto rays_start = std::chrono::steady_clock::now();
  const bool place_test = settings_.violated_place_condemn_llr > 0.0;
  const bool foliage_rays = settings_.survey_foliage_rays_are_vegetation && settings_.place_foliage_radius_voxels > 0;
  FLEETMAP_ASSIGN_OR_RETURN(
      std::vector<TileRayCounts> rays,
      checker_->check(sensor_m, hits_m_, &normals_, place_test || foliage_rays ? &violated_ : nullptr, &hit_keys_));
  if (foliage_rays) {
    const SurveyFoliageTest foliage{settings_.place_foliage_radius_voxels, settings_.place_foliage_min_voxels,
                                    settings_.place_foliage_min_share};
    count_survey_foliage_rays_as_foliage(*checker_, foliage, violated_, rays);
  }
  if (place_test) {
    auto it = window_.end();
    for (const ViolatedVoxel& v : violated_) {
      if (it == window_.end() || it->first != v.tile) it = window_.find(v.tile);
      if (it == window_.end()) it = window_.emplace(v.tile, WindowCounts{}).first;
      it->second.violations.emplace_back((std::uint64_t{scan_number} << 32) | v.ray, v.voxel);
    }
  }
  for (const TileRayCounts& c : rays) {
    WindowCounts& w = window_[c.key];
    w.rays += c.rays;
    w.violating_rays += c.violating_rays;
    w.violated_voxels += c.violated_voxels;
    w.supported_rays += c.supported_rays;
    w.permeable_rays += c.permeable_rays;
    w.foliage_rays += c.foliage_rays;
    for (int i = 0; i < kMaxTileRegions; ++i) {
      w.region_rays[i] += c.region_rays[i];
      w.region_violating_rays[i] += c.region_violating_rays[i];
    }
    if (lookup && w.map.presence == TileMapState::Presence::kUnknown) w.map = lookup(c.key);
  }
  totals_.free_space_s += seconds_since(rays_start);
  ++totals_.scans;
  const double elapsed = seconds_since(start);
  totals_.total_s += elapsed;
  totals_.max_s = std::max(totals_.max_s, elapsed);
  return update;
}

bool TileMismatchMonitor::explained_by_a_shift(const MismatchScan& scan, TileKey key, std::size_t misfits) const {
  // A pose error along the heading is the one the localizer cannot see in
  // a uniform street (NDT agrees with its own prediction; sim800c2 drifted
  // 1.7 m at sigma 0.04 m after 45 s with every tile in view condemned):
  // then every tile ahead looks broken. Displace a sample of the tile's
  // misfits along the horizontal heading and count inliers: when some
  // shift of >= shift_test_min_m makes most of them fit, the map there is
  // as it was and the pose is not. Removed map points fit nowhere, a
  // hoarding beside a wall stays off the wall when moved along it, a
  // blurred map fits already.
  const TileMismatchSettings& s = settings_;
  const NdtTarget& target = *scan.target;
  const std::vector<Eigen::Vector3f>& points = *scan.points_sensor;
  Eigen::Vector3d heading = scan.T_map_sensor.linear().col(0);
  heading.z() = 0.0;
  if (!(heading.norm() > 1e-6)) return false;
  heading.normalize();
  // Up to shift_test_points of the tile's misfits (points that are not
  // inliers), evenly spread: the shifts that make most of them fit.
  const std::size_t stride = std::max<std::size_t>(1, misfits / s.shift_test_points);
  std::size_t k = 0, sampled = 0;
  std::uint32_t counts[64] = {0};
  const int steps = static_cast<int>(std::floor(s.shift_test_max_m / s.shift_test_step_m + 1e-9));
  const int shifts = 2 * steps + 1;  // <= 63 (validate)
  for (std::size_t i = 0; i < points.size(); ++i) {
    const PointVerdict& v = verdicts_[i];
    if (v.kind <= 1 || !(v.tile == key)) continue;
    if (k++ % stride != 0) continue;
    ++sampled;
    const Eigen::Vector3d p_target = scan.T_map_sensor * points[i].cast<double>() - target.origin_m();
    for (int j = 0; j < shifts; ++j) {
      if (std::abs(j - steps) * s.shift_test_step_m < s.shift_test_min_m - 1e-9) continue;
      const Eigen::Vector3d q = p_target + (j - steps) * s.shift_test_step_m * heading;
      const auto qkey = target.key_of(q);
      if (!qkey) continue;
      if (block_fit(target, q, *qkey, find_cell(target, *qkey), s.inlier_gate_mahalanobis2) == 1) ++counts[j];
    }
  }
  if (sampled == 0) return false;
  for (int j = 0; j < shifts; ++j) {
    if (static_cast<double>(counts[j]) >= s.shift_test_fit_share * static_cast<double>(sampled)) return true;
  }
  return false;
}

MismatchUpdate TileMismatchMonitor::finish() {
  MismatchUpdate update;
  if (window_index_) close_window(update);
  window_index_.reset();
  return update;
}

}  // namespace fleetmap
