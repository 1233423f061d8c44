// The sub-tile window test of small damage (TileMismatchSettings::region_grid):
// a tile's window is also judged region by region, so that a few square
// metres of damage are not diluted by the intact rest of a large tile's rays.
//
// Each region with enough rays of its own (min_rays, and min_violating_rays
// for more than just under one broken window, as for the tile) is scored by
// the tile's violation-ratio rule at its own ray count, its thresholds
// raised for the K regions looked at: K looks give an intact tile K chances,
// so each region is tested at level alpha / K (Bonferroni). The thresholds
// are read as z standard errors above an intact rate of ~0, which the
// 1/sqrt(n) scaling of violation_thresholds already assumes, so testing at
// alpha / K scales them by z(alpha / K) / z(alpha) (region_alpha: the tail
// the tile's thresholds stand for). The strongest region speaks only when
// suspect or worse: a quiet region says nothing the tile's test did not.
#pragma once

#include <array>
#include <cstdint>

#include "localizer/free_space_checker.hpp"

namespace fleetmap {

struct TileMismatchSettings;

// z(alpha / regions) / z(alpha), z the standard normal's upper quantile.
double bonferroni_threshold_scale(double alpha, int regions);

struct RegionStrength {
  double strength = -1.0;  // the strongest region's, or -1 when none is suspect
  int region = -1;         // ...which (row-major), -1 for none
};

// The strongest region of a window (see above); `scale` is bonferroni_threshold_scale's.
RegionStrength region_violation_strength(const TileMismatchSettings& settings, double scale,
                                         const std::array<std::uint32_t, kMaxTileRegions>& rays,
                                         const std::array<std::uint32_t, kMaxTileRegions>& violating_rays);

}  // namespace fleetmap
