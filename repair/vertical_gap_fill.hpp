// Vertical gap fill: closes short unobserved gaps in a fused wall, so that a
// rebuilt surface continues between the rows a spinning lidar sampled.
//
// Why: a repair's recording sees a wall from the street with a few rings
// (a VLP-16's are 2 deg apart: half a metre at 15 m), so its fused voxels
// come in rows with bands between them that no ray of the recording ever
// reached (unknown, not free: OctoMap's three states, Hornung et al. 2013).
// A survey's denser scanner fills those bands. The robots' free-space test
// tells a ray skimming over a wall's top from one through the wall by the
// map points below the ray's closest approach (FreeSpaceSettings::edge_*,
// the rim test): with only the top row there, the ray reads as passing
// through the map's surface, and the rebuilt tile is condemned for it.
// A gap is closed only where the fusion's own evidence allows it: each voxel
// between the two occupied ends was never touched by a ray (hit or carved),
// the gap is at most max_gap_m, and the surface continues vertically past
// one of its ends (a wall, not a bench over the ground or a canopy over a
// kerb). Filled points lie on the straight line between the two ends'
// points, the surface a planar wall has there.
//
// Thread safety: a pure function of its inputs (reads the fusion).
#pragma once

#include <cstddef>
#include <vector>

#include "repair/occupancy_fusion.hpp"

namespace fleetmap {

// Appends the filled points to `fused` (the fusion's occupied voxels of one
// box, as OccupancyFusion::occupied returns them) and returns how many.
// max_gap_m <= 0 fills nothing.
std::size_t fill_vertical_gaps(const OccupancyFusion& fusion, double max_gap_m, std::vector<FusedPoint>& fused);

}  // namespace fleetmap
