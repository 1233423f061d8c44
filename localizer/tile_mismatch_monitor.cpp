#include "localizer/tile_mismatch_monitor.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "localizer/voxel_key.hpp"

namespace fleetmap {
namespace {

// Unsupported-point records carry the scan number and, in the top bit,
// whether the point was unexplained.
constexpr std::uint32_t kUnexplainedBit = 0x80000000u;
constexpr std::uint32_t kScanMask = 0x7fffffffu;
// Violations with fewer than min_violating_rays violating rays: at most just
// under one broken window, so a handful of rays alone never condemns a tile
// in one or two windows (it did as a ratio before the count was required).
constexpr double kFewRaysStrength = 0.99;
// Why an unsupported point is not absence evidence (unjudged_).
constexpr std::uint8_t kBeyondHorizon = 1, kBehindFoliage = 2, kHiddenFromSurvey = 3;

// 0 at the suspect threshold, 1 at the broken one.
double excess(double value, double suspect, double broken) {
  return (value - suspect) / std::max(broken - suspect, 1e-9);
}

// Log-likelihood ratio broken : intact of k successes in n Bernoulli trials
// (Wald's SPRT step; the binomial coefficient cancels), divided by Kish's
// design effect 1 + (n - 1) rho for trials correlated within the window.
double design_effect_llr(std::uint64_t n, std::uint64_t k, double rate_intact, double rate_broken, double rho) {
  if (n == 0) return 0.0;
  const double trials = static_cast<double>(n);
  const double hits = static_cast<double>(std::min(k, n));
  const double llr = hits * std::log(rate_broken / rate_intact) +
                     (trials - hits) * std::log((1.0 - rate_broken) / (1.0 - rate_intact));
  return llr / (1.0 + (trials - 1.0) * rho);
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Squared Mahalanobis distance of p to the nearest-fitting cell of the
// 3x3x3 voxel block around it (+inf when the block has no cell), and that cell.
double best_mahalanobis2(const NdtTarget& target, const Eigen::Vector3d& p_target_m, const VoxelKey& center,
                         const NdtTarget::Cell*& best_cell) {
  double best = std::numeric_limits<double>::infinity();
  best_cell = nullptr;
  auto score = [&](const VoxelKey& key) {
    if (const NdtTarget::Cell* cell = target.find(key)) {
      const Eigen::Vector3d q = p_target_m - cell->mean_m;
      const double m2 = q.dot(cell->inverse_covariance * q);
      if (m2 < best) {
        best = m2;
        best_cell = cell;
      }
    }
  };
  score(center);
  for (int dz = -1; dz <= 1; ++dz) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        if (dx == 0 && dy == 0 && dz == 0) continue;
        score(VoxelKey{center.ix + dx, center.iy + dy, center.iz + dz});
      }
    }
  }
  return best;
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

Status TileMismatchSettings::validate() const {
  FLEETMAP_RETURN_IF_ERROR(free_space.validate());
  if (robot_id.empty()) return InvalidArgument("mismatch: robot_id must not be empty");
  if (survey_lines < 1 || survey_lines > 64) return InvalidArgument("mismatch: survey_lines must be in [1, 64]");
  if (!(window_s > 0.0) || !std::isfinite(window_s) || !(max_range_m > 0.0) || !(inlier_gate_mahalanobis2 > 0.0)) {
    return InvalidArgument("mismatch: window, range and gate must be positive");
  }
  auto ratio_ok = [](double lo, double hi) { return lo >= 0.0 && lo <= hi && hi <= 1.0; };
  if (!ratio_ok(suspect_unexplained, broken_unexplained) || !ratio_ok(suspect_violation, broken_violation)) {
    return InvalidArgument("mismatch: need 0 <= suspect <= broken <= 1 thresholds");
  }
  if (!(condemn_evidence > 0.0) || !std::isfinite(condemn_evidence) || !(ok_credit >= 0.0) ||
      !std::isfinite(ok_credit)) {
    return InvalidArgument("mismatch: condemn_evidence must be > 0 and ok_credit >= 0");
  }
  if (clear_after < 1 || min_points == 0 || min_rays == 0 || min_static_scans == 0 ||
      suspect_new_structure_points == 0 || suspect_new_structure_points > broken_new_structure_points) {
    return InvalidArgument(
        "mismatch: clear_after, min_points, min_rays and min_static_scans must be >= 1, "
        "0 < suspect_new_structure_points <= broken_new_structure_points");
  }
  if (suspect_new_structure_clusters == 0 || suspect_new_structure_clusters >= broken_new_structure_clusters) {
    return InvalidArgument("mismatch: 0 < suspect_new_structure_clusters < broken_new_structure_clusters");
  }
  if (!(max_pose_disagreement_m > 0.0)) return InvalidArgument("mismatch: max_pose_disagreement_m must be > 0");
  const auto rates_ok = [](double intact, double broken) { return intact > 0.0 && intact < broken && broken < 1.0; };
  if (!rates_ok(ray_violation_rate_intact, ray_violation_rate_broken) ||
      !rates_ok(point_unexplained_rate_intact, point_unexplained_rate_broken) || !ratio_ok(ray_correlation, 1.0) ||
      !ratio_ok(point_correlation, 1.0) || !(observation_window_cap > 0.0) || !std::isfinite(observation_window_cap) ||
      !(observation_condemn_llr >= 0.0) || !std::isfinite(observation_condemn_llr)) {
    return InvalidArgument(
        "mismatch: observation test needs 0 < intact rate < broken rate < 1, correlations in [0, 1], "
        "a window cap > 0 and observation_condemn_llr >= 0");
  }
  if (!ratio_ok(suspect_static_unsupported_ratio, broken_static_unsupported_ratio)) {
    return InvalidArgument("mismatch: need 0 <= suspect <= broken <= 1 static unsupported ratios");
  }
  if (!(blob_min_sigma_m > 0.0) || !(blob_isotropy > 0.0 && blob_isotropy <= 1.0) ||
      !ratio_ok(suspect_blob_ratio, broken_blob_ratio)) {
    return InvalidArgument(
        "mismatch: blurred-map test needs sigma > 0, isotropy in (0, 1] and "
        "0 <= suspect <= broken <= 1 blob ratios");
  }
  if (suspect_blob_cells < 1 || broken_blob_cells <= suspect_blob_cells) {
    return InvalidArgument("mismatch: 0 < suspect_blob_cells < broken_blob_cells");
  }
  if (blob_min_cell_points < 4 || !(blob_max_scan_thickness > 0.0) ||
      !(blob_ring_plane_cos > 0.0 && blob_ring_plane_cos <= 1.0)) {
    return InvalidArgument(
        "mismatch: blob_min_cell_points >= 4, blob_max_scan_thickness > 0, "
        "blob_ring_plane_cos in (0, 1]");
  }
  if (vegetation_radius_voxels < 0 || vegetation_radius_voxels > 4) {
    return InvalidArgument("mismatch: vegetation_radius_voxels in [0, 4]");
  }
  if (coverage_bins < 0 || coverage_bins > 4096 || !(coverage_margin_m >= 0.0) || !(coverage_min_range_m >= 0.0)) {
    return InvalidArgument("mismatch: coverage_bins in [0, 4096], coverage margins >= 0");
  }
  if (shift_test_min_misfits < 1 || shift_test_points < 1 || !ratio_ok(shift_test_min_misfit_share, 1.0) ||
      !(shift_test_step_m > 0.0) || !(shift_test_max_m >= shift_test_step_m) ||
      shift_test_max_m / shift_test_step_m > 31.0 || !(shift_test_min_m >= 0.0) ||
      !(shift_test_fit_share > 0.0 && shift_test_fit_share <= 1.0)) {
    return InvalidArgument(
        "mismatch: shift test needs >= 1 misfit and point, a step > 0, at most 31 steps each way and "
        "a fit share in (0, 1]");
  }
  if (!std::isfinite(unix_offset_s) || !(ok_report_interval_s >= 0.0)) {
    return InvalidArgument("mismatch: unix_offset_s finite, ok_report_interval_s >= 0");
  }
  return Status::Ok();
}

Result<std::unique_ptr<TileMismatchMonitor>> TileMismatchMonitor::create(const TileMismatchSettings& settings,
                                                                         double tile_size_m) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  FLEETMAP_ASSIGN_OR_RETURN(auto checker, FreeSpaceChecker::create(settings.free_space, tile_size_m));
  return std::unique_ptr<TileMismatchMonitor>(new TileMismatchMonitor(settings, tile_size_m, std::move(checker)));
}

TileMismatchMonitor::TileMismatchMonitor(const TileMismatchSettings& settings, double tile_size_m,
                                         std::unique_ptr<FreeSpaceChecker> checker)
    : settings_(settings), tile_size_m_(tile_size_m), checker_(std::move(checker)) {}

TileMismatchMonitor::~TileMismatchMonitor() = default;

Status TileMismatchMonitor::on_tile_loaded(const TileCloud& cloud) { return checker_->add_tile(cloud); }
void TileMismatchMonitor::on_tile_unloaded(TileKey key) { checker_->remove_tile(key); }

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

double TileMismatchMonitor::observation_step(const WindowCounts& w, std::uint64_t static_unexplained) const {
  const TileMismatchSettings& s = settings_;
  const double llr = design_effect_llr(w.rays, w.violating_rays, s.ray_violation_rate_intact,
                                       s.ray_violation_rate_broken, s.ray_correlation) +
                     design_effect_llr(w.points, static_unexplained, s.point_unexplained_rate_intact,
                                       s.point_unexplained_rate_broken, s.point_correlation);
  return std::clamp(llr, -s.observation_window_cap, s.observation_window_cap);
}

std::uint32_t TileMismatchMonitor::count_static_clusters() {
  // Flood fill over the sorted keys (the fine voxel keys are packed as
  // VoxelKey packs): a neighbour is found by binary search, so nothing is
  // allocated once the scratch vectors have grown.
  const std::vector<std::uint64_t>& keys = static_voxels_;
  static_visited_.assign(keys.size(), 0);
  std::uint32_t clusters = 0;
  for (std::size_t seed = 0; seed < keys.size(); ++seed) {
    if (static_visited_[seed]) continue;
    ++clusters;
    static_visited_[seed] = 1;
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
            if (static_visited_[i]) continue;
            static_visited_[i] = 1;
            cluster_stack_.push_back(i);
          }
        }
      }
    }
  }
  return clusters;
}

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
    bool surface = eig.eigenvalues()(1) <= thin;  // a line: one ring across a surface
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
    if (surface) {
      ++out.blurred_cells;
      out.blurred_points += n;
    } else if (eig.eigenvalues()(0) > thin) {
      ++out.permeable_cells;
    }
  }
  return out;
}

void TileMismatchMonitor::compute_horizon(const Eigen::Vector3d& sensor_m) {
  horizon_m_.resize(static_cast<std::size_t>(settings_.coverage_bins));
  checker_->map_horizon(sensor_m, horizon_m_);
}

bool TileMismatchMonitor::beyond_horizon(const Eigen::Vector3d& sensor_m, const Eigen::Vector3d& p_m) const {
  if (horizon_m_.empty()) return false;
  constexpr double kPi = 3.14159265358979323846;
  const double dx = p_m.x() - sensor_m.x(), dy = p_m.y() - sensor_m.y();
  const double bins = static_cast<double>(horizon_m_.size());
  const auto bin =
      std::min(static_cast<std::size_t>((std::atan2(dy, dx) + kPi) / (2.0 * kPi) * bins), horizon_m_.size() - 1);
  const double horizon = horizon_m_[bin];
  return horizon >= settings_.coverage_min_range_m &&
         std::sqrt(dx * dx + dy * dy) > horizon - settings_.coverage_margin_m;
}

double TileMismatchMonitor::strength_of(const WindowCounts& w, std::uint64_t static_unexplained,
                                        std::uint64_t static_unsupported, std::uint32_t static_clusters,
                                        const BlobCellCounts& blobs) const {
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
    double v = excess(violation, s.suspect_violation, s.broken_violation);
    if (w.violating_rays < s.min_violating_rays) v = std::min(v, kFewRaysStrength);
    strength = std::max(strength, v);
  }
  const double structure =
      excess(static_cast<double>(static_unsupported), static_cast<double>(s.suspect_new_structure_points),
             static_cast<double>(s.broken_new_structure_points));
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
  const double max_range2 = settings_.max_range_m * settings_.max_range_m;
  const double gate = settings_.inlier_gate_mahalanobis2;
  verdicts_.resize(points.size());
  hits_m_.clear();
  hits_m_.reserve(points.size());
  normals_.clear();
  normals_.reserve(points.size());

  // Per point: its tile and what the map says about it (parallel, no allocation).
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 256),
                    [&](const tbb::blocked_range<std::size_t>& range) {
                      for (std::size_t i = range.begin(); i != range.end(); ++i) {
                        PointVerdict& v = verdicts_[i];
                        v.kind = 0;
                        const Eigen::Vector3d p_sensor = points[i].cast<double>();
                        if (!p_sensor.allFinite() || p_sensor.squaredNorm() > max_range2) continue;
                        const Eigen::Vector3d p_map = scan.T_map_sensor * p_sensor;
                        v.tile = tile_of(p_map);
                        const Eigen::Vector3d p_target = p_map - target.origin_m();
                        const auto key = target.key_of(p_target);
                        if (!key) continue;
                        const NdtTarget::Cell* cell = nullptr;
                        const double m2 = best_mahalanobis2(target, p_target, *key, cell);
                        v.kind = m2 <= gate ? 1 : (std::isfinite(m2) ? 2 : 3);
                        // The surface the ray ends on, for its free-space stop distance.
                        v.normal = v.kind == 1 ? cell_normal(*cell) : Eigen::Vector3f::Zero();
                        // The blurred-map test judges the cell of the voxel the point
                        // falls in (the best-fitting of 27 blurred cells is a lottery).
                        const NdtTarget::Cell* own = target.find(*key);
                        const double thinnest = own ? blob_thinnest_variance(*own, settings_) : 0.0;
                        v.in_blob = thinnest > 0.0;
                        v.cell = key->packed();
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
  for (std::size_t i = 0; i < points.size(); ++i) {
    const PointVerdict& v = verdicts_[i];
    if (v.kind == 0) continue;
    hits_m_.push_back(scan.T_map_sensor * points[i].cast<double>());
    normals_.push_back(v.normal);
    ScanTileCounts& c = scan_tiles[v.tile];
    ++c.points;
    if (v.kind != 1) ++c.misfits;
  }
  checker_->map_support(hits_m_, support_);
  // Points with no map support say something is new only where the survey
  // would have seen it: not beyond the map's horizon, not through foliage.
  compute_horizon(sensor_m);
  unjudged_.assign(hits_m_.size(), 0);
  ask_.assign(hits_m_.size(), 0);
  for (std::size_t i = 0; i < hits_m_.size(); ++i) {
    if (support_[i] == FreeSpaceChecker::PointSupport::kSupported) continue;
    if (beyond_horizon(sensor_m, hits_m_[i])) {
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
    checker_->hidden_from_survey(map_wide, settings_.survey_lines, hits_m_, ask_, hidden_);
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
      (no_octree ? w.no_octree_voxels : w.unsupported_voxels)
          .emplace_back(VoxelKey{index(p.x()), index(p.y()), index(p.z())}.packed(),
                        (scan_number & kScanMask) | (unexplained ? kUnexplainedBit : 0u));
    }
  }
  // Free space: rays through the tiles' occupancy.
  const auto rays_start = std::chrono::steady_clock::now();
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileRayCounts> rays, checker_->check(sensor_m, hits_m_, &normals_));
  for (const TileRayCounts& c : rays) {
    WindowCounts& w = window_[c.key];
    w.rays += c.rays;
    w.violating_rays += c.violating_rays;
    w.violated_voxels += c.violated_voxels;
    w.supported_rays += c.supported_rays;
    w.permeable_rays += c.permeable_rays;
    w.foliage_rays += c.foliage_rays;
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
      const NdtTarget::Cell* cell = nullptr;
      if (best_mahalanobis2(target, q, *qkey, cell) <= s.inlier_gate_mahalanobis2) ++counts[j];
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

void TileMismatchMonitor::close_window(MismatchUpdate& update) {
  const std::int64_t index = *window_index_;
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
    const bool window_test = enough_points || enough_rays;
    if (!window_test && !observation_test) continue;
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
    std::uint64_t static_unexplained = 0;
    std::uint64_t vegetation_points = 0;
    const double res = checker_->settings().resolution_m;
    static_voxels_.clear();
    {
      auto& cells = w.unsupported_voxels;
      if (w.map.presence == TileMapState::Presence::kAbsent) {
        cells.insert(cells.end(), w.no_octree_voxels.begin(), w.no_octree_voxels.end());
      }
      std::sort(cells.begin(), cells.end(), [](const auto& a, const auto& b) {
        return a.first != b.first ? a.first < b.first : (a.second & kScanMask) < (b.second & kScanMask);
      });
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
        if (distinct >= settings_.min_static_scans) {
          const VoxelKey k = VoxelKey::unpack(cells[b].first);
          const Eigen::Vector3d centre = (Eigen::Vector3d(k.ix, k.iy, k.iz) + Eigen::Vector3d::Constant(0.5)) * res;
          if (settings_.vegetation_radius_voxels > 0 &&
              checker_->permeable_near(centre, settings_.vegetation_radius_voxels)) {
            vegetation_points += e - b;  // foliage that grew: not structure
          } else {
            static_voxels_.push_back(cells[b].first);  // cells are sorted by key: so is this
            static_unsupported += e - b;
            static_unexplained += unexplained;
          }
        }
        b = e;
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
    const std::uint32_t static_clusters = window_test ? count_static_clusters() : 0;
    const BlobCellCounts blobs = window_test ? judge_blob_cells(key, next_blob_hit) : BlobCellCounts{};
    const double strength =
        window_test ? strength_of(w, static_unexplained, static_unsupported, static_clusters, blobs) : -1.0;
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
    const double observation_llr = observation_test ? observation_step(w, static_unexplained) : 0.0;
    track.observation_llr = std::max(0.0, track.observation_llr + observation_llr);
    const bool observations_condemn = observation_test && track.observation_llr >= settings_.observation_condemn_llr;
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
        {"static_clusters", static_clusters},
        {"blob_points", w.blob_points},
        {"blob_cells", blobs.blurred_cells},
        {"blurred_points", blobs.blurred_points},
        {"permeable_cells", blobs.permeable_cells},
        {"permeable_rays", w.permeable_rays},
        {"uncovered", w.uncovered},
        {"behind_foliage", w.behind_foliage},
        {"hidden_from_survey", w.hidden_from_survey},
        {"vegetation_points", vegetation_points},
        {"foliage_rays", w.foliage_rays},
        {"vegetation_change", vegetation_change},
    };
    r.detail_json = detail.dump();
    ++totals_.reports;
    if (track.state == TileJudgement::kSuspect) ++totals_.reports_suspect;
    if (track.state == TileJudgement::kBroken) ++totals_.reports_broken;
    update.reports.push_back(std::move(r));
  }
  window_.clear();
  blob_hits_.clear();
}

}  // namespace fleetmap
