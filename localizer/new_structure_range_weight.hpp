// How much surface one return of new static structure stands for at its
// range (issue 16, the latency tail): a lidar's returns on a surface fall as
// 1/r^2 (beams spaced by fixed azimuth and elevation steps: the footprint of
// one return is r^2 d_azimuth d_elevation), so the new-structure count's
// thresholds, set on surfaces beside the route, ask a hoarding first seen at
// 45 m for five times the surface it asks at 20 m. A return at range r counts
// (r / reference)^2 returns, at least 1 and at most max_weight (the few
// returns of a far surface are a noisy area estimate). The weight applies only
// to new structure scattered over at least min_clusters places: an extended
// surface is crossed by several rings (at 45 m a VLP-16's rings are 1.6 m
// apart, each crossing its own cluster of fine voxels), a compact object the
// survey lacks (a parked car, a bin) by one or two, and its area is that of
// the same object near the route.
#pragma once

#include <algorithm>
#include <cstdint>

namespace fleetmap {

struct NewStructureRangeWeight {
  double reference_range_m = 0.0;  // 0: off (every return counts 1)
  double max_weight = 4.0;
  std::uint32_t min_clusters = 4;

  bool enabled() const { return reference_range_m > 0.0; }
  // The weight of one return at range_m (squared range avoids a sqrt per voxel).
  double weight_at_range2(double range2_m2) const {
    if (!enabled()) return 1.0;
    return std::clamp(range2_m2 / (reference_range_m * reference_range_m), 1.0, max_weight);
  }
};

}  // namespace fleetmap
