// Foliage the map never had: a hedge planted since the survey is
// vegetation change, a hoarding of the same size new structure
// (TileMismatchSettings::scatter_foliage, new_structure_scatter.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <random>

#include "localizer/new_structure_scatter.hpp"
#include "localizer/tile_mismatch_monitor.hpp"
#include "localizer/voxel_downsample.hpp"
#include "tests/localizer/mismatch_monitor_fixture.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"

namespace fleetmap {
namespace {

// Where nothing stood in the survey (a map of two_tile_world, no foliage
// at all): a hedge 14 m long, 0.8 m thick and 1.4 m tall (the simulator's
// planted hedge, extinction in its 3-6 /m), or a hoarding (a solid sheet
// 0.12 m thick) of the same length, 5 m from the sensor.
const testing::FoliageBox kPlantedHedge{{22.0, 15.0, 0.0}, {36.0, 15.8, 1.4}, 4.0};
const WorldBox kHoarding{{22.0, 15.0, 0.0}, {36.0, 15.12, 1.4}};

struct PlantedRun {
  bool condemned = false, vegetation_change = false;
  std::uint64_t scatter_foliage_points = 0, new_structure_points = 0;
};

// 6 s of scans at 10 Hz from kSensor, as the localizer hands them to the
// monitor: 2 cm range noise, downsampled to one centroid per 0.6 m leaf.
PlantedRun run_planted(bool scatter_foliage, const std::vector<testing::FoliageBox>& foliage,
                       const std::vector<WorldBox>& world) {
  TileMismatchSettings s;
  s.scatter_foliage = scatter_foliage;
  s.ok_report_interval_s = 0.0;
  Scene scene(testing::two_tile_world(), s);
  std::mt19937 rng(11);
  std::normal_distribution<double> range_noise(0.0, 0.02);
  PlantedRun run;
  for (int k = 0; k < 61; ++k) {
    std::vector<Eigen::Vector3f> sweep =
        testing::simulate_sweep_with_foliage(world, foliage, kSensor, 300 + static_cast<unsigned>(k));
    for (Eigen::Vector3f& p : sweep) p *= static_cast<float>(1.0 + range_noise(rng) / static_cast<double>(p.norm()));
    auto downsampled = voxel_downsample(sweep, 0.6);
    EXPECT_TRUE(downsampled.ok());
    if (!downsampled.ok()) break;
    auto update = scene.observe(*downsampled, kSensor, 0.05 + 0.1 * k);
    EXPECT_TRUE(update.ok());
    if (!update.ok()) break;
    run.condemned = run.condemned || !update->became_broken.empty();
    for (const auto& r : update->reports) {
      if (r.key != TileKey{1, 0}) continue;
      const auto detail = nlohmann::json::parse(r.detail_json);
      run.vegetation_change = run.vegetation_change || detail.at("vegetation_change").get<bool>();
      run.scatter_foliage_points += detail.at("scatter_foliage_points").get<std::uint64_t>();
      run.new_structure_points += detail.at("static_unsupported").get<std::uint64_t>();
    }
  }
  return run;
}

TEST(TileMismatchMonitor, AHedgePlantedWhereTheMapHasNoFoliageIsVegetationChange) {
  // No map foliage near, so only the returns can tell: each beam returns
  // from a new depth inside the hedge every sweep, so its points fill a
  // volume. Vegetation change, never condemned; with scatter_foliage off
  // the same scans condemn the tile as new structure.
  const PlantedRun judged = run_planted(true, {kPlantedHedge}, testing::two_tile_world());
  EXPECT_FALSE(judged.condemned) << judged.new_structure_points;
  EXPECT_TRUE(judged.vegetation_change);
  EXPECT_GT(judged.scatter_foliage_points, 2 * judged.new_structure_points);
  const PlantedRun off = run_planted(false, {kPlantedHedge}, testing::two_tile_world());
  EXPECT_TRUE(off.condemned);
  EXPECT_EQ(off.scatter_foliage_points, 0u);
}

TEST(TileMismatchMonitor, AHoardingWhereTheHedgeWouldStandIsStillNewStructure) {
  // A solid sheet returns on its face every sweep, spread only by the
  // range noise: new structure, condemned with the rule on or off.
  std::vector<WorldBox> world = testing::two_tile_world();
  world.push_back(kHoarding);
  for (const bool scatter_foliage : {true, false}) {
    SCOPED_TRACE(scatter_foliage ? "scatter judged" : "scatter off");
    const PlantedRun run = run_planted(scatter_foliage, {}, world);
    EXPECT_TRUE(run.condemned);
    EXPECT_FALSE(run.vegetation_change);
    EXPECT_EQ(run.scatter_foliage_points, 0u);
    EXPECT_GT(run.new_structure_points, 100u);
  }
}

TEST(NewStructureScatter, AVolumeIsThickAPlaneAsThinAsItsNoise) {
  // Points of a 1.2 m patch: on a plane with 1 cm noise, or filling a
  // 0.4 m deep slab. The neighbourhood of the middle voxel sees all of them.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> across(0.0, 1.2), deep(0.0, 0.4);
  std::normal_distribution<double> noise(0.0, 0.01);
  const auto key_of = [](const Eigen::Vector3f& p) { return VoxelKey::of(p, 0.4)->packed(); };
  for (const bool volume : {false, true}) {
    std::vector<std::pair<std::uint64_t, Eigen::Vector3f>> points;
    for (int i = 0; i < 300; ++i) {
      const Eigen::Vector3f p(static_cast<float>(across(rng)),
                              static_cast<float>(0.6 + (volume ? deep(rng) - 0.2 : noise(rng))),
                              static_cast<float>(across(rng)));
      points.emplace_back(key_of(p), p);
    }
    std::sort(points.begin(), points.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    NewStructureScatter scatter;
    scatter.add(points, 1000);
    const auto around = scatter.around(key_of(Eigen::Vector3f(0.6f, 0.6f, 0.6f)));
    EXPECT_NEAR(around.points, 300.0, 1e-9);
    if (volume) {
      EXPECT_GT(around.thickness_m, 0.1);
    } else {
      EXPECT_LT(around.thickness_m, 0.015);
    }
  }
  // Bounded: voxels beyond the cap are not kept.
  NewStructureScatter capped;
  std::vector<std::pair<std::uint64_t, Eigen::Vector3f>> spread;
  for (int i = 0; i < 10; ++i) {
    const Eigen::Vector3f p(0.4f * static_cast<float>(i) + 0.1f, 0.1f, 0.1f);
    spread.emplace_back(key_of(p), p);
  }
  capped.add(spread, 4);
  EXPECT_EQ(capped.voxels(), 4u);
}

}  // namespace
}  // namespace fleetmap
