#include "repair/loam_features.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "localizer/voxel_key.hpp"

namespace fleetmap {
namespace {

constexpr double kPi = 3.14159265358979323846;

enum Label : std::int8_t { kLessFlat = -2, kFlat = -1, kNone = 0, kLessSharp = 1, kSharp = 2 };

}  // namespace

Status LoamFeatureConfig::validate() const {
  if (neighbours_per_side < 1 || neighbours_per_side > 50) return InvalidArgument("loam features: neighbours_per_side must be in [1, 50]");
  if (sectors_per_ring < 1) return InvalidArgument("loam features: sectors_per_ring must be >= 1");
  if (max_sharp_per_sector < 0 || max_less_sharp_per_sector < max_sharp_per_sector) {
    return InvalidArgument("loam features: need 0 <= max_sharp_per_sector <= max_less_sharp_per_sector");
  }
  if (max_flat_per_sector < 0) return InvalidArgument("loam features: max_flat_per_sector must be >= 0");
  if (!(edge_curvature_threshold > 0.0) || !(plane_curvature_threshold > 0.0) ||
      plane_curvature_threshold > edge_curvature_threshold) {
    return InvalidArgument("loam features: need 0 < plane_curvature_threshold <= edge_curvature_threshold");
  }
  if (!(range_noise_m >= 0.0) || !(noise_sigmas >= 0.0)) return InvalidArgument("loam features: range_noise_m and noise_sigmas must be >= 0");
  if (!(min_range_m >= 0.0) || !(max_range_m > min_range_m)) return InvalidArgument("loam features: need 0 <= min_range_m < max_range_m");
  if (!(occlusion_relative_depth_jump > 0.0)) return InvalidArgument("loam features: occlusion_relative_depth_jump must be > 0");
  if (!(max_incidence_deg > 0.0 && max_incidence_deg < 90.0)) return InvalidArgument("loam features: max_incidence_deg must be in (0, 90)");
  if (!(max_window_column_ratio >= 1.0)) return InvalidArgument("loam features: max_window_column_ratio must be >= 1");
  if (!(less_flat_voxel_m > 0.0)) return InvalidArgument("loam features: less_flat_voxel_m must be > 0");
  return Status::Ok();
}

Result<LoamFeatureExtractor> LoamFeatureExtractor::create(RingModel ring_model, LoamFeatureConfig config) {
  FLEETMAP_RETURN_IF_ERROR(config.validate());
  if (ring_model.ring_count() == 0) return InvalidArgument("loam features: the ring model has no rings");
  return LoamFeatureExtractor(std::move(ring_model), config);
}

LoamFeatureExtractor::LoamFeatureExtractor(RingModel ring_model, LoamFeatureConfig config)
    : ring_model_(std::move(ring_model)), config_(config) {
  incidence_factor_ = 1.0 / std::cos(config_.max_incidence_deg * kPi / 180.0);
  ring_begin_.assign(static_cast<std::size_t>(ring_model_.ring_count()) + 1, 0);
  ring_fill_.assign(static_cast<std::size_t>(ring_model_.ring_count()), 0);
}

Status LoamFeatureExtractor::extract(const LidarScan& scan, LoamFeatures& out) {
  out.clear();
  const int rings = ring_model_.ring_count();
  const float min_range = static_cast<float>(config_.min_range_m);
  const float max_range = static_cast<float>(config_.max_range_m);

  // Bucket the usable points by ring (a counting sort into one flat array),
  // remembering each point's azimuth for the per-ring ordering.
  point_azimuth_.resize(scan.points.size());
  std::fill(ring_begin_.begin(), ring_begin_.end(), 0);
  for (std::size_t i = 0; i < scan.points.size(); ++i) {
    const LidarPoint& p = scan.points[i];
    if (p.ring >= rings) {
      return InvalidArgument("loam features: point " + std::to_string(i) + " has ring " + std::to_string(p.ring) +
                             " but the ring model has " + std::to_string(rings) + " rings");
    }
    point_azimuth_[i] = std::numeric_limits<float>::quiet_NaN();
    if (!std::isfinite(p.x_m) || !std::isfinite(p.y_m) || !std::isfinite(p.z_m)) continue;
    const float range = std::sqrt(p.x_m * p.x_m + p.y_m * p.y_m + p.z_m * p.z_m);
    if (!(range >= min_range && range <= max_range)) continue;
    point_azimuth_[i] = std::atan2(p.y_m, p.x_m);
    ++ring_begin_[static_cast<std::size_t>(p.ring) + 1];
  }
  for (int r = 0; r < rings; ++r) ring_begin_[static_cast<std::size_t>(r) + 1] += ring_begin_[static_cast<std::size_t>(r)];
  const std::size_t usable = static_cast<std::size_t>(ring_begin_.back());
  order_.resize(usable);
  depth_.resize(usable);
  azimuth_.resize(usable);
  curvature_.resize(usable);
  eligible_.resize(usable);
  label_.resize(usable);
  suppressed_.resize(usable);
  sort_buffer_.resize(usable);
  std::copy(ring_begin_.begin(), ring_begin_.end() - 1, ring_fill_.begin());
  for (std::size_t i = 0; i < scan.points.size(); ++i) {
    if (std::isnan(point_azimuth_[i])) continue;
    order_[static_cast<std::size_t>(ring_fill_[scan.points[i].ring]++)] = static_cast<std::int32_t>(i);
  }

  tbb::parallel_for(tbb::blocked_range<int>(0, rings), [&](const tbb::blocked_range<int>& range) {
    for (int ring = range.begin(); ring != range.end(); ++ring) process_ring(scan, ring);
  });

  // Gather in ring order (deterministic whatever the thread schedule).
  less_flat_raw_.clear();
  for (std::size_t slot = 0; slot < usable; ++slot) {
    const std::int8_t label = label_[slot];
    if (label == kNone) continue;
    const LidarPoint& p = scan.points[static_cast<std::size_t>(order_[slot])];
    FeaturePoint f;
    f.p_m = Eigen::Vector3f(p.x_m, p.y_m, p.z_m);
    f.time_offset_s = p.time_offset_s;
    f.curvature = curvature_[slot];
    f.ring = p.ring;
    if (label == kSharp) out.sharp.push_back(f);
    if (label >= kLessSharp) out.less_sharp.push_back(f);
    if (label == kFlat) out.flat.push_back(f);
    if (label <= kFlat) less_flat_raw_.push_back(f);
  }
  downsample_less_flat(out);
  return Status::Ok();
}

void LoamFeatureExtractor::process_ring(const LidarScan& scan, int ring) {
  const int K = config_.neighbours_per_side;
  const std::size_t row = static_cast<std::size_t>(ring_begin_[static_cast<std::size_t>(ring)]);
  const int n = ring_begin_[static_cast<std::size_t>(ring) + 1] - ring_begin_[static_cast<std::size_t>(ring)];
  std::int32_t* image = order_.data() + row;
  float* depth = depth_.data() + row;
  float* azimuth = azimuth_.data() + row;
  float* curvature = curvature_.data() + row;
  std::uint8_t* eligible = eligible_.data() + row;
  std::int8_t* label = label_.data() + row;
  std::uint8_t* suppressed = suppressed_.data() + row;

  // Azimuth order along the ring (in place: no allocation).
  std::sort(image, image + n, [&](std::int32_t a, std::int32_t b) {
    return point_azimuth_[static_cast<std::size_t>(a)] < point_azimuth_[static_cast<std::size_t>(b)];
  });
  for (int k = 0; k < n; ++k) {
    const LidarPoint& p = scan.points[static_cast<std::size_t>(image[k])];
    azimuth[k] = point_azimuth_[static_cast<std::size_t>(image[k])];
    depth[k] = std::sqrt(p.x_m * p.x_m + p.y_m * p.y_m + p.z_m * p.z_m);
  }
  std::fill(label, label + n, static_cast<std::int8_t>(kNone));
  std::fill(eligible, eligible + n, std::uint8_t{0});
  std::fill(suppressed, suppressed + n, std::uint8_t{0});
  if (n < 2 * K + 1) return;

  auto point = [&](int k) {
    const LidarPoint& p = scan.points[static_cast<std::size_t>(image[k])];
    return Eigen::Vector3f(p.x_m, p.y_m, p.z_m);
  };
  const double step = ring_model_.azimuth_resolution_rad();
  const float max_span_rad = static_cast<float>(config_.max_window_column_ratio * 2 * K * step);

  // Curvature (Eq. 1) and the window test: the 2K neighbours must be
  // contiguous in azimuth (no gap of missing returns inside). The ends of
  // the row have no full window (and the sweep's start/end seam is there).
  for (int k = K; k < n - K; ++k) {
    if (azimuth[k + K] - azimuth[k - K] > max_span_rad) continue;
    const Eigen::Vector3f xi = point(k);
    Eigen::Vector3f sum = Eigen::Vector3f::Zero();
    for (int j = 1; j <= K; ++j) sum += point(k - j) + point(k + j);
    sum -= static_cast<float>(2 * K) * xi;
    curvature[k] = static_cast<float>(static_cast<double>(sum.norm()) / (2.0 * K * static_cast<double>(depth[k]) * step));
    eligible[k] = 1;
  }

  // Criterion (a): a surface nearly parallel to the beam. At incidence i
  // the spacing of neighbours is about depth * (azimuth gap) / cos(i).
  for (int k = 1; k < n - 1; ++k) {
    if (!eligible[k]) continue;
    const Eigen::Vector3f xi = point(k);
    const double prev_gap = static_cast<double>((point(k - 1) - xi).norm());
    const double next_gap = static_cast<double>((point(k + 1) - xi).norm());
    const double expected_prev = static_cast<double>(depth[k] * (azimuth[k] - azimuth[k - 1])) * incidence_factor_;
    const double expected_next = static_cast<double>(depth[k] * (azimuth[k + 1] - azimuth[k])) * incidence_factor_;
    if (prev_gap > expected_prev && next_gap > expected_next) eligible[k] = 0;
  }

  // Criterion (b): the far side of a depth jump may be occluded from the
  // next viewpoint; drop the K points on that side.
  for (int k = 0; k + 1 < n; ++k) {
    const float near = std::min(depth[k], depth[k + 1]);
    if (static_cast<double>(std::abs(depth[k] - depth[k + 1])) <= config_.occlusion_relative_depth_jump * static_cast<double>(near)) continue;
    if (depth[k] > depth[k + 1]) {
      for (int j = std::max(0, k - K + 1); j <= k; ++j) eligible[j] = 0;
    } else {
      for (int j = k + 1; j <= std::min(n - 1, k + K); ++j) eligible[j] = 0;
    }
  }

  // Selection per sector over the points that have a full window.
  const int first = K;
  const int last = n - K;  // exclusive
  const int sectors = config_.sectors_per_ring;
  std::int32_t* order = sort_buffer_.data() + row;
  const float edge_thr = static_cast<float>(config_.edge_curvature_threshold);
  const float plane_thr = static_cast<float>(config_.plane_curvature_threshold);
  // Curvature range noise gives a flat surface at depth d: noise_scale / d.
  const float noise_scale = static_cast<float>(config_.noise_sigmas * std::sqrt(4.0 * K * K + 2.0 * K) *
                                               config_.range_noise_m / (2.0 * K * step));
  auto suppress_around = [&](int k) {
    for (int j = std::max(0, k - K); j <= std::min(n - 1, k + K); ++j) suppressed[j] = 1;
  };
  for (int s = 0; s < sectors; ++s) {
    const int begin = first + (last - first) * s / sectors;
    const int end = first + (last - first) * (s + 1) / sectors;
    if (end <= begin) continue;
    int m = 0;
    for (int k = begin; k < end; ++k) {
      if (eligible[k]) order[m++] = k;
    }
    std::sort(order, order + m, [&](std::int32_t a, std::int32_t b) { return curvature[a] < curvature[b]; });
    int edges = 0;
    for (int i = m - 1; i >= 0 && edges < config_.max_less_sharp_per_sector; --i) {
      const int k = order[i];
      if (curvature[k] <= edge_thr) break;
      if (curvature[k] <= noise_scale / depth[k]) continue;
      if (suppressed[k]) continue;
      label[k] = edges < config_.max_sharp_per_sector ? kSharp : kLessSharp;
      ++edges;
      suppress_around(k);
    }
    int planes = 0;
    for (int i = 0; i < m && planes < config_.max_flat_per_sector; ++i) {
      const int k = order[i];
      if (curvature[k] >= std::max(plane_thr, noise_scale / depth[k])) continue;
      if (suppressed[k]) continue;
      label[k] = kFlat;
      ++planes;
      suppress_around(k);
    }
    // Every other eligible smooth point is "less flat" (suppression only
    // spreads the strongest features; it does not thin the planar set).
    for (int i = 0; i < m; ++i) {
      const int k = order[i];
      if (curvature[k] >= std::max(plane_thr, noise_scale / depth[k])) continue;
      if (label[k] == kNone) label[k] = kLessFlat;
    }
  }
}

void LoamFeatureExtractor::downsample_less_flat(LoamFeatures& out) {
  // Sort packed voxel keys (small_gicp's idea), keep per voxel the point
  // with the lowest curvature: a real measured point, so ring and time stay.
  voxel_keys_.clear();
  for (std::uint32_t i = 0; i < less_flat_raw_.size(); ++i) {
    const auto key = VoxelKey::of(less_flat_raw_[i].p_m, config_.less_flat_voxel_m);
    if (key) voxel_keys_.emplace_back(key->packed(), i);
  }
  std::sort(voxel_keys_.begin(), voxel_keys_.end());
  for (std::size_t i = 0; i < voxel_keys_.size();) {
    std::size_t best = i;
    std::size_t j = i + 1;
    for (; j < voxel_keys_.size() && voxel_keys_[j].first == voxel_keys_[i].first; ++j) {
      if (less_flat_raw_[voxel_keys_[j].second].curvature < less_flat_raw_[voxel_keys_[best].second].curvature) best = j;
    }
    out.less_flat.push_back(less_flat_raw_[voxel_keys_[best].second]);
    i = j;
  }
}

}  // namespace fleetmap
