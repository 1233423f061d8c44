#include "repair/repair_gate.hpp"

#include <iomanip>
#include <sstream>

namespace fleetmap {
namespace {

// "what VALUE op LIMIT unit", values to 3 decimals.
std::string compare(const std::string& what, double value, const char* op, double limit, const char* unit) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(3) << what << " " << value << unit << " " << op << " " << limit << unit;
  return s.str();
}

}  // namespace

GateDecision judge_repair(const HeldOutFigures& heldout, const TileValidation& tile,
                          const RepairGateSettings& settings) {
  GateDecision d;
  if (tile.points < settings.min_rebuilt_points) {
    d.reasons.push_back("rebuilt tile has " + std::to_string(tile.points) + " points (< " +
                        std::to_string(settings.min_rebuilt_points) + ")");
  }
  if (heldout.converged < settings.min_heldout_sweeps) {
    d.reasons.push_back(std::to_string(heldout.converged) + " held-out sweeps matched (< " +
                        std::to_string(settings.min_heldout_sweeps) + ")");
  }
  if (tile.rebuilt_fit.points < settings.min_tile_points) {
    d.reasons.push_back(std::to_string(tile.rebuilt_fit.points) + " held-out points in the tile (< " +
                        std::to_string(settings.min_tile_points) + ")");
  }
  if (heldout.median_residual_m > settings.max_median_residual_m) {
    d.reasons.push_back(
        compare("held-out median residual", heldout.median_residual_m, ">", settings.max_median_residual_m, " m"));
  }
  if (heldout.median_residual_rad > settings.max_median_residual_rad) {
    d.reasons.push_back(compare("held-out median rotation residual", heldout.median_residual_rad, ">",
                                settings.max_median_residual_rad, " rad"));
  }
  const double fit = tile.rebuilt_fit.inlier_fraction();
  const double surroundings = tile.neighbour_fit.inlier_fraction();
  if (tile.neighbour_fit.points == 0) {
    d.reasons.push_back("no valid neighbour points in the held-out sweeps: fit not compared with the surroundings");
  } else if (fit < settings.min_fit_ratio * surroundings) {
    d.reasons.push_back(
        compare("held-out inlier fraction in the tile", fit, "<", settings.min_fit_ratio * surroundings, "") + " (" +
        std::to_string(settings.min_fit_ratio) + " x the surroundings' " + std::to_string(surroundings) + ")");
  }
  if (tile.completeness.fraction() > settings.max_unsupported_fraction) {
    d.reasons.push_back(compare("share of the tile's held-out points with no map near", tile.completeness.fraction(),
                                ">", settings.max_unsupported_fraction, ""));
  }
  if (tile.seam_points < settings.min_seam_points) {
    // An interior tile of a repaired area: its own edges meet other rebuilt
    // tiles (the same fusion, consistent by construction) or nothing; the
    // area's seams with the valid map decide.
    if (tile.region_seam_points < settings.min_seam_points) {
      d.reasons.push_back("fewer than " + std::to_string(settings.min_seam_points) +
                          " points on a valid neighbour edge of the tile or of the area rebuilt with it: seam not "
                          "checked");
    } else if (tile.region_seam_step_m > settings.max_seam_step_m) {
      d.reasons.push_back(compare("seam step of the area rebuilt with the tile (none on its own edges)",
                                  tile.region_seam_step_m, ">", settings.max_seam_step_m, " m"));
    }
  } else if (tile.seam_step_m > settings.max_seam_step_m) {
    d.reasons.push_back(compare("seam step", tile.seam_step_m, ">", settings.max_seam_step_m, " m"));
  }
  d.publish = d.reasons.empty();
  return d;
}

}  // namespace fleetmap
