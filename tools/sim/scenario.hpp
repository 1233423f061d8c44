// Scenarios: what differs between the prior map and the world the robot drives in.
//
//  - Corruption (`--corrupt K`): K regions of the *map* are damaged after the
//    survey, as in the paper's Fig. 2: their points removed, or strong noise
//    added (points displaced by N(0, corrupt_noise_std_m) and spurious points
//    scattered through the region's volume) so NDT cannot match there. The
//    world itself is unchanged.
//  - Change (`--change K`): the *world* changes after the survey, so the map
//    is outdated there: a new wall or construction hoarding on the sidewalk,
//    a removed building (with its facade detail), parked cars moved along a
//    curb. The kinds cycle in that order.
//  - Vegetation change (`--vegetation-change K`): the world's foliage
//    changed, not its structure: a hedge grew thicker and taller, or trees
//    lost their leaves (their crowns' extinction much lower). Kept apart from
//    the changes (Scenario::vegetation_changes, "vegetation_changes" in the
//    truth) so scoring can tell it from structural change.
//  - Moving actors: cars and pedestrians in the run's scans (never in the map).
//
// Regions are placed along the route (oriented along it, about a tile or two
// long), away from the start (where localizers initialise) and from each other:
// anywhere on the loop by default, or all within one stretch of it
// (ScenarioConfig::stretch) so that a short run meets every one of them.
// Everything is a pure function of the surveyed world and ScenarioConfig.
#pragma once

#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "storage/status.hpp"
#include "tools/sim/actors.hpp"
#include "tools/sim/survey.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim {

enum class RegionKind : std::uint8_t {
  kCorruptRemoved = 0,  // map points deleted
  kCorruptNoise,        // map points displaced + spurious points
  kChangeAdded,         // a structure exists now that the map lacks (wall, hoarding)
  kChangeRemoved,       // a structure in the map is gone (building demolished)
  kChangeMoved,         // parked cars moved: some gone, some new
  kChangeVegetation,    // foliage changed: a hedge grew, trees lost their leaves
};
const char* region_kind_name(RegionKind kind);  // "corrupt_removed", ...

struct AffectedRegion {
  std::uint32_t id = 0;
  RegionKind kind = RegionKind::kCorruptRemoved;
  OrientedBox2d area;                                // map frame; z range included
  double route_s_m = 0.0;                            // arc length of the route point at its centre
  std::vector<std::uint32_t> added_primitive_ids;    // in Scenario::current_world
  std::vector<std::uint32_t> removed_primitive_ids;  // from the surveyed world
  std::string description;
};

// A stretch of the route by arc length from the route's start, metres.
struct RouteStretch {
  double from_m = 0.0;
  double to_m = 0.0;
  bool empty() const { return !(to_m > from_m); }
};

struct ScenarioConfig {
  std::uint64_t seed = 1;  // suggest derive_seed(world_seed, ...) so laps/robots share it
  int corrupt_count = 0;
  int change_count = 0;
  int vegetation_change_count = 0;
  double leafless_extinction_factor = 0.15;  // a crown's extinction after it lost its leaves
  bool moving_actors = true;
  ActorConfig actors;
  double corrupt_length_m = 40.0;  // along the route
  double corrupt_width_m = 40.0;   // across: street, sidewalks and facades
  double corrupt_noise_std_m = 0.6;
  double corrupt_spurious_per_m3 = 0.5;  // for kCorruptNoise
  double change_length_m = 30.0;
  double start_clearance_m = 60.0;  // no region within this arc length of the start
  double min_gap_m = 40.0;          // between regions along the route
  // Empty (the default): regions anywhere on the loop, start_clearance_m from
  // the start. Otherwise every region lies whole (its length along the route)
  // within this stretch, and start_clearance_m is not applied: the stretch
  // already says where the run wants them. Must lie within [0, route length].
  RouteStretch stretch;
};

struct Scenario {
  World current_world;                             // the world at run time (changes applied)
  std::vector<AffectedRegion> corruptions;         // of the map
  std::vector<AffectedRegion> changes;             // of the world
  std::vector<AffectedRegion> vegetation_changes;  // of the world's foliage
  std::vector<MovingActor> actors;                 // empty when moving_actors is off
};

// kInvalidArgument for negative counts, a stretch outside the route, or when
// the route (or the stretch) is too short to place the regions apart;
// otherwise the scenario.
Result<Scenario> make_scenario(const World& surveyed_world, const ScenarioConfig& config);

// Applies the corruptions to survey output, chunk by chunk, as a filter
// between run_survey and the PCD writer: points inside kCorruptRemoved
// regions are dropped, inside kCorruptNoise displaced; the spurious points of
// noise regions come from spurious_points() (once). Deterministic per point
// (noise keyed on the point's quantised position) so chunking does not matter.
class MapCorruptor {
 public:
  MapCorruptor(std::vector<AffectedRegion> corruptions, const ScenarioConfig& config);
  void apply(std::vector<MapPoint>& chunk) const;
  std::vector<MapPoint> spurious_points() const;
  // Convenience: wraps a sink so chunks pass through apply() first.
  MapPointSink wrap(MapPointSink sink) const;

 private:
  std::vector<AffectedRegion> regions_;
  ScenarioConfig config_;
};

// The scenario's truth, for the dataset (regions with kind, box, corners,
// primitive ids; actor count). The dense current-scene cloud is produced
// separately by run_survey on current_world.
nlohmann::json scenario_truth_to_json(const Scenario& scenario);

}  // namespace fleetmap::sim
