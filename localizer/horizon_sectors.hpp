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

#include <cstdint>
#include <vector>

namespace fleetmap {

// horizon_m: the sectors (sector 0 starts at -pi, counter-clockwise).
// (dx_m, dy_m): the column's centre from the sensor; reach_m: its half
// diagonal. The sectors its width covers, as map_horizon always computed
// them, are raised to hypot(dx, dy) + reach_m.
void raise_horizon(double dx_m, double dy_m, double reach_m, std::vector<float>& horizon_m);

// Whether a column centred anywhere in the box [min_x, max_x] x [min_y,
// max_y] (from the sensor), of half diagonal reach_m, may raise one of the
// sectors with wanted[sector] set: false only when raise_horizon of every
// such column leaves all of them as they were, so a caller that needs only
// those sectors may skip the box's columns. A superset test: the box grown
// by reach_m holds every such column's disc, and so the sectors it spans
// (its corners' angles, a sector of margin each side for rounding) hold
// every sector a column covers.
bool box_may_raise(double min_x_m, double min_y_m, double max_x_m, double max_y_m, double reach_m,
                   const std::vector<std::uint8_t>& wanted);

// The cheap angle's bound: |approximate_atan2(y, x) - atan2(y, x)| (mod
// 2 pi) stays below kApproximateAtan2Error (tests/localizer/horizon_sectors_test.cpp).
inline constexpr double kApproximateAtan2Error = 0.005;
double approximate_atan2(double y, double x);

}  // namespace fleetmap
