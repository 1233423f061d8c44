// The map's horizon per azimuth sector (FreeSpaceChecker::map_horizon): how
// far from the sensor the survey's occupied coverage columns reach.
//
// raise_horizon adds one column: every sector its width covers is raised
// to the distance of its far side. Most columns raise nothing (a nearer
// column behind which the horizon already lies farther), and those are
// found without the exact angles (atan2, asin): a bound on the sectors
// the column can cover (a cheap angle of known error, asin(x) <= pi x / 2)
// and, when no sector there lies below the column's reach, the column is
// skipped, which is exact because raising is a maximum.
#pragma once

#include <vector>

namespace fleetmap {

// horizon_m: the sectors (sector 0 starts at -pi, counter-clockwise).
// (dx_m, dy_m): the column's centre from the sensor; reach_m: its half
// diagonal. The sectors its width covers, as map_horizon always computed
// them, are raised to hypot(dx, dy) + reach_m.
void raise_horizon(double dx_m, double dy_m, double reach_m, std::vector<float>& horizon_m);

// The cheap angle's bound: |approximate_atan2(y, x) - atan2(y, x)| (mod
// 2 pi) stays below kApproximateAtan2Error (tests/localizer/horizon_sectors_test.cpp).
inline constexpr double kApproximateAtan2Error = 0.005;
double approximate_atan2(double y, double x);

}  // namespace fleetmap
