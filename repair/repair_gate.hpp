// The replay gate: decides whether a rebuilt tile may be published without
// an operator (issue 6: "publishes it only if held-out scans localize on it
// at least as well as the surroundings and its seams agree").
//
// Rules, all required (each failed one is named in the decision):
//  - enough held-out evidence: sweeps matched, and points of them in the tile;
//  - the held-out sweeps stay where the pose graph put them (median
//    residual), i.e. the tile does not pull a robot away;
//  - the tile's inlier fraction is at least min_fit_ratio of the valid
//    neighbours' over the same sweeps ("as well as the surroundings");
//  - the held-out sweeps' returns are explained by the rebuilt map
//    (completeness, repair_validation.hpp): few static held-out points in
//    the tile have no map near them; a tile that leaves such gaps is
//    flagged again by the next robot's detector, whose support test this
//    is. (The worst single view is reported, not judged: a maximum over
//    hundreds of views is too noisy to refuse a tile on.)
//  - the seam step with every valid neighbour is within max_seam_step_m; a
//    tile with no measurable valid edge of its own (inside a repaired area)
//    is held to the worst seam of the tiles rebuilt with it.
// A rule that cannot be checked (no valid neighbour points in the held-out
// sweeps, too few points on a neighbour edge) fails: an unchecked seam is not
// an agreeing one, and on the corrupted simulated run such tiles lay a metre
// off the true scene.
// Anything else stays proposed for an operator (`fleetmap tiles publish|reject`).
#pragma once

#include <string>
#include <vector>

#include "repair/repair_validation.hpp"

namespace fleetmap {

struct RepairGateSettings {
  std::size_t min_heldout_sweeps = 3;
  std::size_t min_tile_points = 200;  // held-out points that fell in the tile
  double max_median_residual_m = 0.10;
  double max_median_residual_rad = 0.01;
  double min_fit_ratio = 0.9;
  // Completeness: static unsupported held-out points, as a share of the
  // tile's held-out points.
  double max_unsupported_fraction = 0.1;
  double max_seam_step_m = 0.05;
  std::size_t min_seam_points = 30;
  std::size_t min_rebuilt_points = 100;  // an empty tile is not a repair
};

struct GateDecision {
  bool publish = false;
  std::vector<std::string> reasons;  // why not, checks that could not be made included (empty when publish)
};

GateDecision judge_repair(const HeldOutFigures& heldout, const TileValidation& tile,
                          const RepairGateSettings& settings = {});

}  // namespace fleetmap
