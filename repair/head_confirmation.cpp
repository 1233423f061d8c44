#include "repair/head_confirmation.hpp"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <unordered_set>

namespace fleetmap {
namespace {

std::string fixed3(double v) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(3) << v;
  return s.str();
}

// Whether the segment (ax, ay)-(bx, by) meets the square [0, size]^2
// (Liang-Barsky clipping).
bool segment_meets_square(double ax, double ay, double bx, double by, double size) {
  double t0 = 0.0, t1 = 1.0;
  const double a[2] = {ax, ay}, d[2] = {bx - ax, by - ay};
  for (int k = 0; k < 2; ++k) {
    if (std::abs(d[k]) < 1e-12) {
      if (a[k] < 0.0 || a[k] > size) return false;
      continue;
    }
    double u = -a[k] / d[k], v = (size - a[k]) / d[k];
    if (u > v) std::swap(u, v);
    t0 = std::max(t0, u);
    t1 = std::min(t1, v);
    if (t0 > t1) return false;
  }
  return true;
}

// Column index of a tile-relative position (xy cells of `column_m`).
std::uint64_t column_of(double x_m, double y_m, double column_m) {
  const auto cx = static_cast<std::int64_t>(std::floor(x_m / column_m));
  const auto cy = static_cast<std::int64_t>(std::floor(y_m / column_m));
  return (static_cast<std::uint64_t>(cx) << 32) ^ static_cast<std::uint64_t>(static_cast<std::uint32_t>(cy));
}

}  // namespace

Status HeadConfirmationSettings::validate() const {
  if (!(max_fit_deficit >= 0.0 && max_fit_deficit <= 1.0) ||
      !(max_unsupported_excess >= 0.0 && max_unsupported_excess <= 1.0)) {
    return InvalidArgument("head confirmation: max_fit_deficit and max_unsupported_excess must be in [0, 1]");
  }
  if (!(max_violating_ray_fraction >= 0.0 && max_violating_ray_fraction <= 1.0)) {
    return InvalidArgument("head confirmation: max_violating_ray_fraction must be in [0, 1]");
  }
  if (!(coverage_column_m >= 0.1 && coverage_column_m <= 20.0) ||
      !(min_observed_fraction >= 0.0 && min_observed_fraction <= 1.0)) {
    return InvalidArgument("head confirmation: coverage_column_m in [0.1, 20], min_observed_fraction in [0, 1]");
  }
  return free_space.validate();
}

Result<HeadFigures> measure_head(const std::map<TileKey, TileCloud>& rebuilt, TileKey key, const TileCloud& head,
                                 const std::vector<HeldOutSweep>& heldout, TileSource& map, const TileGrid& grid,
                                 const std::set<TileKey>& excluded, const RepairValidationSettings& validation,
                                 const HeadConfirmationSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (!rebuilt.count(key)) return InvalidArgument("head confirmation: the tile was not rebuilt");
  if (head.points.empty()) return InvalidArgument("head confirmation: the head has no points");
  // One thing differs from the rebuild's validation: this tile's cloud.
  std::map<TileKey, TileCloud> with_head = rebuilt;
  TileCloud& h = with_head[key];
  h = head;
  h.key = key;
  FLEETMAP_ASSIGN_OR_RETURN(RepairValidation v, validate_repair(with_head, heldout, map, grid, excluded, validation));
  HeadFigures out;
  out.key = key;
  out.heldout = v.heldout;
  out.validation = v.tiles.at(key);

  // Free space: the held-out rays through the head's occupied voxels.
  FLEETMAP_ASSIGN_OR_RETURN(auto checker, FreeSpaceChecker::create(settings.free_space, grid.tile_size_m()));
  FLEETMAP_RETURN_IF_ERROR(checker->add_tile(h));
  // Coverage: the head's occupied columns, and those the held-out points reach.
  const double col = settings.coverage_column_m;
  std::unordered_set<std::uint64_t> columns, observed;
  for (const TilePoint& p : h.points) columns.insert(column_of(p.x_m, p.y_m, col));
  const Eigen::Vector3d origin = grid.origin(key);
  const double size = grid.tile_size_m();
  std::vector<Eigen::Vector3d> hits;
  for (const HeldOutSweep& s : heldout) {
    if (s.points_lidar.empty()) continue;
    hits.clear();
    hits.reserve(s.points_lidar.size());
    const Eigen::Vector3d o = s.T_map_lidar.translation() - origin;
    for (const Eigen::Vector3f& p : s.points_lidar) {
      const Eigen::Vector3d pm = s.T_map_lidar * p.cast<double>();
      // Only rays that can cross the tile are cast: the checker's ray budget
      // per sweep goes to the tile, not to the whole sweep.
      if (segment_meets_square(o.x(), o.y(), pm.x() - origin.x(), pm.y() - origin.y(), size)) hits.push_back(pm);
      const auto k = grid.key_of(pm.x(), pm.y());
      if (!k || !(*k == key)) continue;
      const std::uint64_t c = column_of(pm.x() - origin.x(), pm.y() - origin.y(), col);
      if (columns.count(c)) observed.insert(c);
    }
    FLEETMAP_ASSIGN_OR_RETURN(const std::vector<TileRayCounts> counts,
                              checker->check(s.T_map_lidar.translation(), hits));
    for (const TileRayCounts& c : counts) {
      if (!(c.key == key)) continue;
      out.rays += c.rays;
      out.violating_rays += c.violating_rays;
    }
  }
  out.columns = columns.size();
  out.observed_columns = observed.size();
  return out;
}

HeadConfirmation judge_head(const HeadFigures& head, const TileValidation& rebuilt, const RepairGateSettings& gate,
                            const HeadConfirmationSettings& settings) {
  HeadConfirmation d;
  if (!settings.enabled) {
    d.reasons.push_back("head confirmation is off");
    return d;
  }
  // The gate's own rules, on the head's figures.
  const GateDecision g = judge_repair(head.heldout, head.validation, gate);
  for (const std::string& r : g.reasons) d.reasons.push_back("head: " + r);
  const double head_fit = head.validation.rebuilt_fit.inlier_fraction();
  const double rebuild_fit = rebuilt.rebuilt_fit.inlier_fraction();
  if (rebuilt.rebuilt_fit.points == 0) {
    d.reasons.push_back("no held-out points in the rebuild: the head is not compared with it");
  } else if (head_fit < rebuild_fit - settings.max_fit_deficit) {
    d.reasons.push_back("head's held-out inlier fraction " + fixed3(head_fit) + " < the rebuild's " +
                        fixed3(rebuild_fit));
  }
  const double head_gap = head.validation.completeness.fraction();
  const double rebuild_gap = rebuilt.completeness.fraction();
  if (head_gap > rebuild_gap + settings.max_unsupported_excess) {
    d.reasons.push_back("head leaves " + fixed3(head_gap) +
                        " of the held-out points with no map near > the rebuild's " + fixed3(rebuild_gap));
  }
  if (head.rays < settings.min_rays) {
    d.reasons.push_back(std::to_string(head.rays) + " held-out rays crossed the head (< " +
                        std::to_string(settings.min_rays) + "): free space not checked");
  } else if (head.violating_fraction() > settings.max_violating_ray_fraction) {
    d.reasons.push_back("held-out rays see through the head: " + fixed3(head.violating_fraction()) + " of " +
                        std::to_string(head.rays) + " rays > " + fixed3(settings.max_violating_ray_fraction));
  }
  if (head.validation.completeness.views < settings.min_views) {
    d.reasons.push_back(std::to_string(head.validation.completeness.views) + " held-out views of the tile (< " +
                        std::to_string(settings.min_views) + ")");
  }
  if (head.observed_fraction() < settings.min_observed_fraction) {
    d.reasons.push_back("held-out points reach " + fixed3(head.observed_fraction()) + " of the head's " +
                        std::to_string(head.columns) + " columns (< " + fixed3(settings.min_observed_fraction) + ")");
  }
  d.confirm = d.reasons.empty();
  return d;
}

}  // namespace fleetmap
