// select_ray_hits: the hits of a scan the free-space test casts rays to.
#include "localizer/ray_selection.hpp"

#include <algorithm>
#include <cmath>

namespace fleetmap {

void select_ray_hits(const RaySelectionSettings& settings, const Eigen::Vector3d& origin_m,
                     const std::vector<Eigen::Vector3d>& hits_m, std::vector<std::uint32_t>& chosen,
                     std::vector<float>& weights) {
  chosen.clear();
  const std::size_t n = hits_m.size();
  const std::size_t budget = settings.max_rays;
  if (n <= budget) {
    for (std::size_t i = 0; i < n; ++i) chosen.push_back(static_cast<std::uint32_t>(i));
    return;
  }
  if (!(settings.range_exponent > 0.0)) {
    const std::size_t stride = (n + budget - 1) / budget;
    for (std::size_t i = 0; i < n; i += stride) chosen.push_back(static_cast<std::uint32_t>(i));
    return;
  }
  // Weights r^e; hits the test would skip (too far, not finite) weigh nothing.
  weights.resize(n);
  const double max_length2 = settings.max_ray_length_m * settings.max_ray_length_m;
  const double half_exponent = 0.5 * settings.range_exponent;
  double total = 0.0;
  std::size_t positive = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double r2 = (hits_m[i] - origin_m).squaredNorm();
    double w = 0.0;
    if (std::isfinite(r2) && r2 > 0.0 && r2 <= max_length2) w = half_exponent == 1.0 ? r2 : std::pow(r2, half_exponent);
    weights[i] = static_cast<float>(w);
    total += static_cast<double>(weights[i]);
    if (weights[i] > 0.0f) ++positive;
  }
  if (positive <= budget) {
    for (std::size_t i = 0; i < n; ++i) {
      if (weights[i] > 0.0f) chosen.push_back(static_cast<std::uint32_t>(i));
    }
    return;
  }
  // Water-filling: p_i = 1 for w_i >= threshold, else scale * w_i, with
  // sum p_i = budget. Each round saturates the hits the last scale puts at
  // or over 1; the set only grows, and it settles in a few rounds.
  double scale = static_cast<double>(budget) / total;
  double threshold = 1.0 / scale;
  std::size_t saturated = 0;
  for (int round = 0; round < 64; ++round) {
    std::size_t count = 0;
    double saturated_weight = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      if (weights[i] >= threshold) {
        ++count;
        saturated_weight += static_cast<double>(weights[i]);
      }
    }
    if (count == saturated) break;
    saturated = count;
    const double rest_weight = total - saturated_weight;
    if (saturated >= budget || !(rest_weight > 0.0)) {
      scale = 0.0;  // the saturated hits fill the budget
      break;
    }
    scale = static_cast<double>(budget - saturated) / rest_weight;
    threshold = 1.0 / scale;
  }
  // Systematic sampling along the scan: the carried remainder decides.
  double carry = 0.5;
  for (std::size_t i = 0; i < n && chosen.size() < budget; ++i) {
    const double w = static_cast<double>(weights[i]);
    carry += w >= threshold ? 1.0 : std::min(1.0, w * scale);
    if (carry >= 1.0) {
      chosen.push_back(static_cast<std::uint32_t>(i));
      carry -= 1.0;
    }
  }
}

}  // namespace fleetmap
