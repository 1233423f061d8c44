#include "repair/cloud_accuracy.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "repair/kd_tree.hpp"

namespace fleetmap {
namespace {

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::ptrdiff_t>(std::min<double>(q * static_cast<double>(v.size()), v.size() - 1.0));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[static_cast<std::size_t>(k)];
}

}  // namespace

Result<CloudAccuracy> measure_cloud_accuracy(const TileCloud& rebuilt, const TileGrid& grid,
                                             const std::vector<Eigen::Vector3d>& reference_map_m,
                                             const CloudAccuracySettings& settings) {
  if (rebuilt.points.empty()) return InvalidArgument("accuracy: the rebuilt tile has no points");
  const Eigen::Vector3d o = grid.origin(rebuilt.key);
  const double s = grid.tile_size_m();
  float zmin = std::numeric_limits<float>::infinity(), zmax = -zmin;
  std::vector<Eigen::Vector3f> ours;
  ours.reserve(rebuilt.points.size());
  for (const TilePoint& p : rebuilt.points) {
    ours.emplace_back(p.x_m, p.y_m, p.z_m);
    zmin = std::min(zmin, p.z_m);
    zmax = std::max(zmax, p.z_m);
  }
  const double m = settings.crop_margin_m;
  const double z_lo = static_cast<double>(zmin), z_hi = static_cast<double>(zmax);
  std::vector<Eigen::Vector3f> ref, ref_inside;
  for (const Eigen::Vector3d& p : reference_map_m) {
    const Eigen::Vector3d q = p - o;
    if (q.x() < -m || q.y() < -m || q.x() >= s + m || q.y() >= s + m) continue;
    if (q.z() < z_lo - m || q.z() > z_hi + m) continue;
    ref.push_back(q.cast<float>());
    if (q.x() >= 0.0 && q.y() >= 0.0 && q.x() < s && q.y() < s && q.z() >= z_lo && q.z() <= z_hi) {
      ref_inside.push_back(q.cast<float>());
    }
  }
  if (ref.empty()) return InvalidArgument("accuracy: the reference has no points in this tile");
  KdTree3f ref_tree, our_tree;
  ref_tree.build(ref);
  our_tree.build(ours);
  const float r2 = static_cast<float>(settings.max_distance_m * settings.max_distance_m);
  auto any = [](std::uint32_t) { return true; };
  std::vector<double> d;
  d.reserve(ours.size());
  for (const Eigen::Vector3f& p : ours) {
    std::uint32_t idx = 0;
    float d2 = 0.0f;
    d.push_back(ref_tree.nearest(p, r2, any, idx, d2) ? std::sqrt(static_cast<double>(d2)) : settings.max_distance_m);
  }
  CloudAccuracy a;
  a.points = ours.size();
  a.reference_points = ref_inside.size();
  double sum = 0.0;
  for (double v : d) sum += v;
  a.mean_m = sum / static_cast<double>(d.size());
  a.median_m = quantile(d, 0.5);
  a.p90_m = quantile(d, 0.9);
  std::size_t covered = 0;
  const float c2 = static_cast<float>(settings.complete_within_m * settings.complete_within_m);
  for (const Eigen::Vector3f& p : ref_inside) {
    std::uint32_t idx = 0;
    float d2 = 0.0f;
    if (our_tree.nearest(p, c2, any, idx, d2)) ++covered;
  }
  a.completeness = ref_inside.empty() ? 0.0 : static_cast<double>(covered) / static_cast<double>(ref_inside.size());
  return a;
}

}  // namespace fleetmap
