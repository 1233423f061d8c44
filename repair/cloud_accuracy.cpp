#include "repair/cloud_accuracy.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "repair/kd_tree.hpp"

namespace fleetmap {
namespace {

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const auto k = static_cast<std::ptrdiff_t>(std::min<double>(q * static_cast<double>(v.size()), v.size() - 1.0));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[static_cast<std::size_t>(k)];
}

// Per rebuilt point: its distances and, for a planar neighbourhood, the
// signed offset along the plane normal (oriented to +x, +y or +z).
struct PointMeasure {
  double point_m = 0.0;
  double surface_m = 0.0;
  bool planar = false;
  int axis = -1;  // dominant axis of the normal (|n_axis| > 0.9), else -1
  double signed_m = 0.0;
};

}  // namespace

Status CloudAccuracySettings::validate() const {
  if (!(crop_margin_m >= 0.0) || !(max_distance_m > 0.0) || !(complete_within_m > 0.0)) {
    return InvalidArgument("accuracy: margins and distances must be positive");
  }
  if (surface_k < 3 || surface_k > KdTree3f::kMaxK || !(surface_radius_m > 0.0) || !(planarity_ratio > 0.0)) {
    return InvalidArgument("accuracy: need 3 <= surface_k <= 16 and positive surface radius and planarity ratio");
  }
  return Status::Ok();
}

Result<CloudAccuracy> measure_cloud_accuracy(const TileCloud& rebuilt, const TileGrid& grid,
                                             const std::vector<Eigen::Vector3d>& reference_map_m,
                                             const CloudAccuracySettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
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
  const float s2 = static_cast<float>(settings.surface_radius_m * settings.surface_radius_m);
  auto any = [](std::uint32_t) { return true; };
  std::vector<PointMeasure> measures(ours.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, ours.size(), 1024), [&](const tbb::blocked_range<std::size_t>& r) {
    std::uint32_t idx[KdTree3f::kMaxK];
    float d2[KdTree3f::kMaxK];
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const Eigen::Vector3f& p = ours[i];
      PointMeasure& pm = measures[i];
      std::uint32_t nearest = 0;
      float nd2 = 0.0f;
      pm.point_m = ref_tree.nearest(p, r2, any, nearest, nd2) ? std::sqrt(static_cast<double>(nd2))
                                                              : settings.max_distance_m;
      pm.surface_m = pm.point_m;
      const int n = ref_tree.knn(p, settings.surface_k, s2, idx, d2);
      if (n < 3) continue;
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (int k = 0; k < n; ++k) mean += ref_tree.point(idx[k]).cast<double>();
      mean /= n;
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (int k = 0; k < n; ++k) {
        const Eigen::Vector3d d = ref_tree.point(idx[k]).cast<double>() - mean;
        cov += d * d.transpose();
      }
      cov /= n;
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
      const Eigen::Vector3d ev = eig.eigenvalues();
      if (!(ev[0] <= settings.planarity_ratio * ev[1])) continue;
      Eigen::Vector3d normal = eig.eigenvectors().col(0);
      int axis = -1;
      normal.cwiseAbs().maxCoeff(&axis);
      if (normal[axis] < 0.0) normal = -normal;
      const double d = normal.dot(p.cast<double>() - mean);
      pm.planar = true;
      // Never more than the nearest point: a plane fitted across a corner
      // must not make a point on the corner look far off.
      pm.surface_m = std::min(std::abs(d), pm.point_m);
      pm.axis = std::abs(normal[axis]) > 0.9 ? axis : -1;
      pm.signed_m = d;
    }
  });
  CloudAccuracy a;
  a.points = ours.size();
  a.reference_points = ref_inside.size();
  std::vector<double> surface;
  surface.reserve(measures.size());
  double sum = 0.0, sum_point = 0.0;
  std::size_t planar = 0;
  Eigen::Vector3d offset_sum = Eigen::Vector3d::Zero(), offset_n = Eigen::Vector3d::Zero();
  for (const PointMeasure& pm : measures) {
    surface.push_back(pm.surface_m);
    sum += pm.surface_m;
    sum_point += pm.point_m;
    if (!pm.planar) continue;
    ++planar;
    if (pm.axis >= 0 && pm.point_m < settings.surface_radius_m) {
      offset_sum[pm.axis] += pm.signed_m;
      offset_n[pm.axis] += 1.0;
    }
  }
  const double n = static_cast<double>(measures.size());
  a.mean_m = sum / n;
  a.mean_point_m = sum_point / n;
  a.median_m = quantile(surface, 0.5);
  a.p90_m = quantile(surface, 0.9);
  a.planar_fraction = static_cast<double>(planar) / n;
  for (int k = 0; k < 3; ++k) a.mean_offset_m[k] = offset_n[k] > 0.0 ? offset_sum[k] / offset_n[k] : 0.0;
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
