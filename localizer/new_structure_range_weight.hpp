// How much surface one return of new static structure stands for at its
// range (issue 16, the latency tail): a lidar's returns on a surface fall as
// 1/r^2 (beams spaced by fixed azimuth and elevation steps: the footprint of
// one return is r^2 d_azimuth d_elevation), so the new-structure count's
// thresholds, set on surfaces beside the route, ask a hoarding first seen at
// 45 m for five times the surface it asks at 20 m. A return at range r counts
// (r / reference)^2 returns, at least 1 and at most max_weight (the few
// returns of a far surface are a noisy area estimate).
//
// The weight extrapolates a few returns to a surface, so it applies only
// where they sample one the survey would have sampled too:
// - scattered over at least min_clusters places: a compact object the
//   survey lacks (a parked car, a bin) has the area of the same object near
//   the route;
// - per return, from a ray at or above min_elevation_deg (level): a ray
//   descending 1-2 deg that returns from 45 m meets a flat top near the
//   ground at grazing incidence, where one return stands for a sliver
//   1/sin(incidence) longer than the face-on footprint and where a survey
//   driven at the same height sampled little (the demo's second pass, a
//   kerb-high top in (-3,-8)); a rising ray returns from a standing face;
// - mostly where the survey saw: at most max_hidden_share of the window's
//   unmapped returns in the tile are hidden from every survey viewpoint. A
//   facade the survey saw only past its edge shows judged returns at the
//   fringe of its hidden ones, where the line-of-sight test is least sure
//   (urban-corrupt-s103 (4,-4)).
#pragma once

#include <algorithm>
#include <cstdint>

namespace fleetmap {

struct NewStructureRangeWeight {
  double reference_range_m = 20.0;  // 0: off (every return counts 1)
  double max_weight = 4.0;
  std::uint32_t min_clusters = 4;
  double min_elevation_deg = 0.0;  // rays below this (descending) count 1; -90: any ray
  double max_hidden_share = 0.5;   // 1: any share

  bool enabled() const { return reference_range_m > 0.0; }
  // The weight of one return at range_m (squared range avoids a sqrt per
  // voxel) seen at elevation_rad from the sensor (the ray's, + up).
  double weight_at_range2(double range2_m2, double elevation_rad = 0.0) const {
    if (!enabled() || elevation_rad * (180.0 / 3.14159265358979323846) < min_elevation_deg) return 1.0;
    return std::clamp(range2_m2 / (reference_range_m * reference_range_m), 1.0, max_weight);
  }
  // Whether a window's weighted returns stand for a surface: clusters of new
  // structure and the window's unmapped returns judged vs hidden from the survey.
  bool applies(std::uint32_t clusters, std::uint64_t judged_unmapped, std::uint64_t hidden_from_survey) const {
    if (!enabled() || clusters < min_clusters) return false;
    const std::uint64_t all = judged_unmapped + hidden_from_survey;
    return all == 0 || static_cast<double>(hidden_from_survey) <= max_hidden_share * static_cast<double>(all);
  }
};

}  // namespace fleetmap
