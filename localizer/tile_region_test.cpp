// The sub-tile window test (tile_region_test.hpp).
#include "localizer/tile_region_test.hpp"

#include <algorithm>
#include <cmath>

#include "localizer/tile_mismatch_monitor.hpp"

namespace fleetmap {
namespace {

// Upper quantile of the standard normal: z with P(Z > z) = p, by bisection
// on erfc (called once per monitor).
double upper_normal_quantile(double p) {
  double lo = -10.0, hi = 40.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (0.5 * std::erfc(mid / std::sqrt(2.0)) > p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

double bonferroni_threshold_scale(double alpha, int regions) {
  if (regions <= 1) return 1.0;
  return upper_normal_quantile(alpha / regions) / upper_normal_quantile(alpha);
}

RegionStrength region_violation_strength(const TileMismatchSettings& settings, double scale,
                                         const std::array<std::uint32_t, kMaxTileRegions>& rays,
                                         const std::array<std::uint32_t, kMaxTileRegions>& violating_rays) {
  RegionStrength best;
  const int regions = settings.region_grid * settings.region_grid;
  for (int i = 0; i < regions && i < kMaxTileRegions; ++i) {
    const std::uint32_t n = rays[i];
    if (n < settings.min_rays || n == 0) continue;
    const ViolationThresholds at = violation_thresholds(settings, n);
    const double suspect = std::min(1.0, at.suspect * scale), broken = std::min(1.0, at.broken * scale);
    const double ratio = static_cast<double>(std::min(violating_rays[i], n)) / static_cast<double>(n);
    double v = (ratio - suspect) / std::max(broken - suspect, 1e-9);
    // As for the tile: a handful of violating rays is at most just under one broken window.
    if (violating_rays[i] < settings.min_violating_rays) v = std::min(v, 0.99);
    if (v >= 0.0 && v > best.strength) best = RegionStrength{v, i};
  }
  return best;
}

}  // namespace fleetmap
