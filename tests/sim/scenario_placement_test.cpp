// Where make_scenario puts its regions along the route: the default (the
// whole loop, away from the start) must not move, because shared datasets
// (/work/data/sim800c, sim800c2) and the figures tuned on them depend on it;
// an explicit stretch must hold every region, whole, inside it.
#include <gtest/gtest.h>

#include <cmath>

#include "tools/sim/dataset_simulation.hpp"
#include "tools/sim/random.hpp"
#include "tools/sim/scenario.hpp"
#include "tools/sim/trajectory.hpp"
#include "tools/sim/world.hpp"

namespace fleetmap::sim {
namespace {

// The full-size district of `fleetmap sim --world-seed N` (default WorldConfig).
World district(std::uint64_t world_seed) {
  WorldConfig c;
  c.seed = world_seed;
  auto w = generate_world(c);
  EXPECT_TRUE(w.ok()) << w.status();
  return std::move(w).value();
}

// The scenario run_simulation builds for `--corrupt 2 --change 1`, with the
// same seed derivation (tools/sim/dataset_simulation.cpp).
ScenarioConfig cli_scenario(std::uint64_t world_seed, int corrupt, int change) {
  ScenarioConfig sc;
  sc.seed = derive_seed(world_seed, 0x5343454e /* "SCEN" */);
  sc.corrupt_count = corrupt;
  sc.change_count = change;
  sc.moving_actors = false;  // actors draw from their own stream: placement does not depend on them
  return sc;
}

struct RecordedRegion {
  RegionKind kind;
  double center_x_m, center_y_m, route_s_m;
};

void expect_regions(const Scenario& sc, const std::vector<RecordedRegion>& recorded) {
  std::vector<const AffectedRegion*> all;
  for (const AffectedRegion& r : sc.corruptions) all.push_back(&r);
  for (const AffectedRegion& r : sc.changes) all.push_back(&r);
  ASSERT_EQ(all.size(), recorded.size());
  for (std::size_t k = 0; k < all.size(); ++k) {
    SCOPED_TRACE("region " + std::to_string(k + 1));
    EXPECT_EQ(all[k]->kind, recorded[k].kind);
    // Bit-for-bit would be EXPECT_EQ; 1e-9 m leaves room for a compiler's
    // floating-point contraction while still catching any change of draw.
    EXPECT_NEAR(all[k]->area.center_m.x(), recorded[k].center_x_m, 1e-9);
    EXPECT_NEAR(all[k]->area.center_m.y(), recorded[k].center_y_m, 1e-9);
    EXPECT_NEAR(all[k]->route_s_m, recorded[k].route_s_m, 1e-9);
  }
}

// Values recorded from truth/regions.json of /work/data/sim800c (world 1) and
// sim800c2 (world 2), generated with `--corrupt 2 --change 1` before the
// placement stretch existed.
TEST(SimScenarioPlacement, DefaultPlacementIsUnchanged) {
  {
    auto sc = make_scenario(district(1), cli_scenario(1, 2, 1));
    ASSERT_TRUE(sc.ok()) << sc.status();
    expect_regions(*sc, {{RegionKind::kCorruptRemoved, -150.48761101961531, -33.576264720245675, 908.9762199017299},
                         {RegionKind::kCorruptNoise, -2.2595972102233475, 101.6584073464102, 627.6725893779358},
                         {RegionKind::kChangeAdded, 74.69927825480168, -105.1584073464102, 200.13859648442877}});
  }
  {
    auto sc = make_scenario(district(2), cli_scenario(2, 2, 1));
    ASSERT_TRUE(sc.ok()) << sc.status();
    expect_regions(*sc, {{RegionKind::kCorruptRemoved, -150.48761101961531, 17.077279347467794, 858.3226758340163},
                         {RegionKind::kCorruptNoise, -111.22561219443654, 101.6584073464102, 736.6386043621471},
                         {RegionKind::kChangeAdded, 25.029373731266205, 105.1584073464102, 600.3836184364463}});
  }
}

// Each region's extent along the route: its centre's arc length +- half its length.
double half_length_m(const AffectedRegion& r, const ScenarioConfig& sc) {
  const bool corrupt = r.kind == RegionKind::kCorruptRemoved || r.kind == RegionKind::kCorruptNoise;
  return 0.5 * (corrupt ? sc.corrupt_length_m : sc.change_length_m);
}

TEST(SimScenarioPlacement, AStretchHoldsEveryRegionWhole) {
  const World w = district(1);
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    ScenarioConfig sc = cli_scenario(seed, 2, 1);
    sc.stretch = {70.0, 270.0};  // 200 m for 110 m of regions and 80 m of gaps: a tight fit
    auto scenario = make_scenario(w, sc);
    ASSERT_TRUE(scenario.ok()) << scenario.status();
    ASSERT_EQ(scenario->corruptions.size(), 2u);
    ASSERT_EQ(scenario->changes.size(), 1u);
    std::vector<const AffectedRegion*> all;
    for (const AffectedRegion& r : scenario->corruptions) all.push_back(&r);
    for (const AffectedRegion& r : scenario->changes) all.push_back(&r);
    for (const AffectedRegion* r : all) {
      EXPECT_GE(r->route_s_m - half_length_m(*r, sc), sc.stretch.from_m) << region_kind_name(r->kind);
      EXPECT_LE(r->route_s_m + half_length_m(*r, sc), sc.stretch.to_m) << region_kind_name(r->kind);
      for (const AffectedRegion* o : all) {
        if (o == r) continue;
        EXPECT_GE(std::abs(o->route_s_m - r->route_s_m), half_length_m(*o, sc) + half_length_m(*r, sc) + sc.min_gap_m);
      }
    }
  }
}

TEST(SimScenarioPlacement, ABadOrTooShortStretchIsRefused) {
  const World w = district(1);
  ScenarioConfig sc = cli_scenario(1, 2, 1);
  sc.stretch = {70.0, 150.0};  // 80 m: two 40 m corruptions 40 m apart cannot fit
  EXPECT_EQ(make_scenario(w, sc).status().code(), StatusCode::kInvalidArgument);
  sc.stretch = {70.0, 100.0};  // shorter than one region
  EXPECT_EQ(make_scenario(w, sc).status().code(), StatusCode::kInvalidArgument);
  sc.stretch = {-10.0, 200.0};
  EXPECT_EQ(make_scenario(w, sc).status().code(), StatusCode::kInvalidArgument);
  sc.stretch = {100.0, w.route_length_m + 1.0};
  EXPECT_EQ(make_scenario(w, sc).status().code(), StatusCode::kInvalidArgument);
}

// `fleetmap sim --duration 170 --regions-in-run`: the robot really drives
// over every region, from before its start to past its end, within the run.
TEST(SimScenarioPlacement, TheDrivenStretchIsDrivenOverInTheRun) {
  const World w = district(1);
  TrajectoryConfig tc;
  tc.duration_s = 170.0;
  auto trajectory = Trajectory::build(w, tc);
  ASSERT_TRUE(trajectory.ok()) << trajectory.status();
  const std::vector<PoseStamped> poses = trajectory->sample(10.0);
  auto passes_within = [&](const Eigen::Vector2d& p) {
    double best = 1e18;
    for (const PoseStamped& q : poses) best = std::min(best, (q.position_m.head<2>() - p).norm());
    return best;
  };
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    SCOPED_TRACE("world seed " + std::to_string(seed));
    const World world = seed == 1 ? w : district(seed);
    ScenarioConfig sc = cli_scenario(seed, 1, 1);
    auto stretch = driven_route_stretch(world, tc, sc.start_clearance_m, 30.0);
    ASSERT_TRUE(stretch.ok()) << stretch.status();
    auto run = Trajectory::build(world, tc);
    ASSERT_TRUE(run.ok());
    EXPECT_DOUBLE_EQ(stretch->from_m, sc.start_clearance_m);
    EXPECT_NEAR(stretch->to_m, run->distance_m() - 30.0, 1e-9);
    sc.stretch = *stretch;
    auto scenario = make_scenario(world, sc);
    ASSERT_TRUE(scenario.ok()) << scenario.status();
    ASSERT_EQ(scenario->corruptions.size() + scenario->changes.size(), 2u);
    if (seed != 1) continue;  // positions below are checked against world 1's sampled poses
    for (const auto* list : {&scenario->corruptions, &scenario->changes}) {
      for (const AffectedRegion& r : *list) {
        SCOPED_TRACE(region_kind_name(r.kind));
        const double half = half_length_m(r, sc);
        // Both ends and the middle of the region's stretch are driven over
        // (corner smoothing moves the driven line by well under a metre).
        EXPECT_LT(passes_within(route_position_at(w, r.route_s_m - half)), 1.0);
        EXPECT_LT(passes_within(route_position_at(w, r.route_s_m)), 1.0);
        EXPECT_LT(passes_within(route_position_at(w, r.route_s_m + half)), 1.0);
        // ... and not at the very end of the run: it drives 30 m on.
        EXPECT_GT((poses.back().position_m.head<2>() - route_position_at(w, r.route_s_m + half)).norm(), 10.0);
      }
    }
  }
  // Too short a run for any region: a clear error, not a scenario nobody meets.
  tc.duration_s = 40.0;
  EXPECT_EQ(driven_route_stretch(w, tc, 60.0, 30.0).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap::sim
