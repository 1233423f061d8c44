#include "repair/repair_scan_selection.hpp"

#include <algorithm>
#include <cmath>
#include <set>

namespace fleetmap {
namespace {

double distance_to_box(const Box2d& b, double x, double y) {
  const double dx = std::max({b.min_x - x, 0.0, x - b.max_x});
  const double dy = std::max({b.min_y - y, 0.0, y - b.max_y});
  return std::hypot(dx, dy);
}

}  // namespace

Status ScanSelectionSettings::validate() const {
  if (!(view_radius_m > 0.0)) return InvalidArgument("scan selection: view_radius_m must be positive");
  if (!(merge_gap_s >= 0.0) || !(anchor_margin_s >= 0.0) || !(max_interpolation_gap_s > 0.0)) {
    return InvalidArgument("scan selection: negative time settings");
  }
  return Status::Ok();
}

std::optional<PoseEstimate> interpolate_estimate(const std::vector<PoseEstimate>& poses, double stamp_s,
                                                 double max_gap_s) {
  if (poses.empty()) return std::nullopt;
  auto it = std::lower_bound(poses.begin(), poses.end(), stamp_s,
                             [](const PoseEstimate& p, double t) { return p.stamp_s < t; });
  if (it != poses.end() && std::abs(it->stamp_s - stamp_s) < 1e-9) return *it;
  if (it == poses.begin() || it == poses.end()) return std::nullopt;
  const PoseEstimate& b = *it;
  const PoseEstimate& a = *(it - 1);
  if (b.stamp_s - a.stamp_s > max_gap_s) return std::nullopt;
  const double u = (stamp_s - a.stamp_s) / (b.stamp_s - a.stamp_s);
  PoseEstimate e = u < 0.5 ? a : b;  // status and flags of the nearer row
  e.stamp_s = stamp_s;
  e.position_m = (1.0 - u) * a.position_m + u * b.position_m;
  e.orientation = a.orientation.slerp(u, b.orientation);
  e.std_x_m = std::max(a.std_x_m, b.std_x_m);
  e.std_y_m = std::max(a.std_y_m, b.std_y_m);
  e.std_yaw_rad = std::max(a.std_yaw_rad, b.std_yaw_rad);
  return e;
}

std::optional<Eigen::Isometry3d> interpolate_pose(const std::vector<PoseEstimate>& poses, double stamp_s,
                                                  double max_gap_s) {
  const auto e = interpolate_estimate(poses, stamp_s, max_gap_s);
  if (!e) return std::nullopt;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = e->orientation.normalized().toRotationMatrix();
  T.translation() = e->position_m;
  return T;
}

Result<std::vector<RepairStretch>> select_repair_scans(const std::vector<double>& scan_stamps_s,
                                                       const std::vector<PoseEstimate>& trajectory,
                                                       const TileGrid& grid, const std::vector<TileKey>& tiles,
                                                       const ScanSelectionSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (tiles.empty()) return InvalidArgument("scan selection: no tiles to repair");
  if (!std::is_sorted(scan_stamps_s.begin(), scan_stamps_s.end())) {
    return InvalidArgument("scan selection: scan stamps are not sorted");
  }
  // Which tiles each sweep saw (-1 entries: no pose).
  const std::size_t n = scan_stamps_s.size();
  std::vector<std::vector<TileKey>> seen(n);
  std::vector<char> has_pose(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const auto T = interpolate_pose(trajectory, scan_stamps_s[i], settings.max_interpolation_gap_s);
    if (!T) continue;
    has_pose[i] = 1;
    for (const TileKey& k : tiles) {
      if (distance_to_box(grid.bounds(k), T->translation().x(), T->translation().y()) <= settings.view_radius_m) {
        seen[i].push_back(k);
      }
    }
  }
  std::vector<RepairStretch> out;
  std::size_t i = 0;
  while (i < n) {
    if (seen[i].empty()) {
      ++i;
      continue;
    }
    RepairStretch s;
    s.view_first_scan = s.view_last_scan = i;
    std::set<TileKey> keys(seen[i].begin(), seen[i].end());
    std::size_t j = i + 1;
    for (; j < n; ++j) {
      if (seen[j].empty()) {
        if (scan_stamps_s[j] - scan_stamps_s[s.view_last_scan] > settings.merge_gap_s) break;
        continue;
      }
      s.view_last_scan = j;
      keys.insert(seen[j].begin(), seen[j].end());
    }
    // Extend on both sides while there are poses and time is within the margin.
    std::size_t a = s.view_first_scan;
    while (a > 0 && has_pose[a - 1] &&
           scan_stamps_s[s.view_first_scan] - scan_stamps_s[a - 1] <= settings.anchor_margin_s) {
      --a;
    }
    std::size_t b = s.view_last_scan;
    while (b + 1 < n && has_pose[b + 1] &&
           scan_stamps_s[b + 1] - scan_stamps_s[s.view_last_scan] <= settings.anchor_margin_s) {
      ++b;
    }
    s.first_scan = a;
    s.last_scan = b;
    s.tiles_seen.assign(keys.begin(), keys.end());
    out.push_back(std::move(s));
    i = b + 1;
  }
  return out;
}

}  // namespace fleetmap
