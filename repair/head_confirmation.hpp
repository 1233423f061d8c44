// Confirming a flagged tile's head (issue 16, "the loop closes"): when the
// repair finds that the tile it was asked to rebuild was right all along.
//
// The validity model flags a tile from the robots' mismatch reports; some
// flags are false (foliage, glazing, a far tile seen at a grazing angle).
// The repair then rebuilds a tile that is no better than the head, the gate
// rightly keeps the rebuild proposed, and the head stays flagged for ever.
// So before committing, the repair judges the head by the same comparison
// the gate judges the rebuild by (repair/repair_gate.hpp): the held-out
// sweeps of the same recording are matched against the map with the head in
// the rebuild's place (validate_repair, every other rebuilt tile as rebuilt),
// and the head is *confirmed* only when all of these hold:
//  - the head passes every rule of the gate on its own figures (enough
//    held-out sweeps and points in the tile, residuals, fit against the
//    surroundings, completeness, seams);
//  - it explains the held-out sweeps at least as well as the rebuild: its
//    inlier fraction is not below the rebuild's, and its share of held-out
//    points with no map near is not above the rebuild's (max_fit_deficit,
//    max_unsupported_excess, both 0 by default; a tie goes to the head,
//    which explains the recording as well);
//  - the held-out rays do not see through it: the detector's free-space test
//    (localizer/free_space_checker.hpp) over the held-out sweeps' rays
//    whose horizontal path meets the tile (only those can cross it) finds
//    violating rays in at most max_violating_ray_fraction of the rays that
//    crossed the head (a demolished wall fits the sweeps' points, it only
//    shows as rays through it), from at least min_rays rays;
//  - coverage: the held-out points fall in at least min_observed_fraction of
//    the head's occupied columns (coverage_column_m cells), from at least
//    min_views views (held-out sweeps with completeness_min_view_points in
//    the tile): a head seen in one corner is not confirmed by that corner.
// Any rule not met, or not measurable, refuses the confirmation (named in
// the reasons); the tile then goes the gate's way.
//
// Thread safety: pure functions; measure_head reads the TileSource.
#pragma once

#include <map>
#include <set>
#include <string>
#include <vector>

#include "localizer/free_space_checker.hpp"
#include "mapserver/tile_grid.hpp"
#include "mapserver/tile_source.hpp"
#include "repair/repair_gate.hpp"
#include "repair/repair_validation.hpp"
#include "repair/tile_rebuild.hpp"
#include "storage/tile_cloud.hpp"

namespace fleetmap {

struct HeadConfirmationSettings {
  bool enabled = true;
  double max_fit_deficit = 0.0;         // head inlier fraction >= rebuild's - this
  double max_unsupported_excess = 0.0;  // head unsupported share <= rebuild's + this
  // The validity model's "healthy" free-space ratio (ValidityFusionSettings::
  // free_space): a head the held-out rays see through more than this would
  // be reported as suspect by the next robot.
  double max_violating_ray_fraction = 0.10;
  std::size_t min_rays = 200;
  double coverage_column_m = 2.0;
  double min_observed_fraction = 0.2;
  std::size_t min_views = 3;
  // The detector's test, but with more rays per sweep than a robot casts
  // live (FreeSpaceSettings::max_rays, 600, a time budget per scan): a tile
  // 30-40 m from the route is crossed by a few dozen of those.
  FreeSpaceSettings free_space = detector_rays(5000);
  Status validate() const;
  static FreeSpaceSettings detector_rays(std::size_t max_rays) {
    FreeSpaceSettings s;
    s.max_rays = max_rays;
    return s;
  }
};

// The head's figures, measured as the rebuild's are.
struct HeadFigures {
  TileKey key;
  HeldOutFigures heldout;     // the held-out match with the head in place of the rebuild
  TileValidation validation;  // the gate's figures of the head
  std::size_t rays = 0;       // held-out rays that crossed the head's occupied voxels' tile
  std::size_t violating_rays = 0;
  std::size_t columns = 0;           // the head's occupied columns
  std::size_t observed_columns = 0;  // ...with held-out points in them
  double violating_fraction() const {
    return rays == 0 ? 0.0 : static_cast<double>(violating_rays) / static_cast<double>(rays);
  }
  double observed_fraction() const {
    return columns == 0 ? 0.0 : static_cast<double>(observed_columns) / static_cast<double>(columns);
  }
};

struct HeadConfirmation {
  bool confirm = false;
  std::vector<std::string> reasons;  // why not (empty when confirmed)
};

// `rebuilt` as given to validate_repair (every tile of the stretch), `head`
// the current head of `key` (key set, points relative to its tile origin).
// kInvalidArgument when `key` is not in `rebuilt` or the settings are invalid.
Result<HeadFigures> measure_head(const std::map<TileKey, TileCloud>& rebuilt, TileKey key, const TileCloud& head,
                                 const std::vector<HeldOutSweep>& heldout, TileSource& map, const TileGrid& grid,
                                 const std::set<TileKey>& excluded, const RepairValidationSettings& validation,
                                 const HeadConfirmationSettings& settings = {});

// The rules above: `rebuilt` is the rebuild's validation of the same tile.
HeadConfirmation judge_head(const HeadFigures& head, const TileValidation& rebuilt, const RepairGateSettings& gate,
                            const HeadConfirmationSettings& settings = {});

}  // namespace fleetmap
