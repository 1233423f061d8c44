// The mismatch monitor's blurred-map test: a map displaced by noise against
// a sharp world, and the foliage, near faces and survey lidars it must not
// take for blur.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <random>

#include "localizer/tile_mismatch_monitor.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "tests/localizer/mismatch_monitor_fixture.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"
#include "tests/mapserver/io_test_util.hpp"

namespace fleetmap {
namespace {

constexpr double kFacadeBlurM = 0.3;

// The survey of two_tile_world with every point of tile (1,0) east of
// from_x_m displaced by N(0, sigma) per axis, as the simulator's
// corrupt_noise does.
std::vector<Eigen::Vector3d> survey_with_noisy_tile(double sigma_m, double from_x_m = kTile) {
  std::vector<Eigen::Vector3d> points = testing::sample_world(testing::two_tile_world(), 40.0, 3);
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, sigma_m);
  for (Eigen::Vector3d& p : points) {
    if (p.x() >= std::max(from_x_m, kTile)) p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  }
  return points;
}

struct BlobCounts {
  std::uint64_t points = 0, blob_points = 0;
};

// Sums of the blurred-map test's counts of a tile over its reports.
BlobCounts blobs_of(const std::vector<MismatchReport>& reports, TileKey key) {
  BlobCounts c;
  for (const auto& r : reports) {
    if (r.key != key) continue;
    const auto detail = nlohmann::json::parse(r.detail_json);
    c.points += detail.at("points").get<std::uint64_t>();
    c.blob_points += detail.at("blob_points").get<std::uint64_t>();
  }
  return c;
}

// The free-space cue off: a displaced map also has points in the rays'
// way, and these tests are about what the blurred-map test sees alone.
TileMismatchSettings without_violations() {
  TileMismatchSettings s;
  s.suspect_violation = s.broken_violation = 1.0;
  s.min_violating_rays = 1000000;
  return s;
}

TEST(TileMismatchMonitor, NoiseDisplacedMapIsBlurredWhereTheWorldIsSharp) {
  // Map points of tile (1,0) displaced by 0.6 m (sim800c's corrupt_noise):
  // every 1 m cell there is an isotropic blob ~0.25-0.29 m each way, while
  // tile (0,0) has the same walls and floor intact (planes, edges,
  // corners). Most scan points still fit the wide cells (inliers): the
  // blurred-map test alone condemns the tile.
  const TileMismatchSettings s = without_violations();
  Scene scene(survey_with_noisy_tile(0.6), s);
  std::vector<double> condemned_at;
  const auto reports = run_windows(
      scene, 3, [](int) { return testing::two_tile_world(); }, &condemned_at);
  const BlobCounts noisy = blobs_of(reports, TileKey{1, 0});
  const BlobCounts intact = blobs_of(reports, TileKey{0, 0});
  ASSERT_GT(intact.points, 1000u);
  ASSERT_GT(noisy.points, 1000u);
  EXPECT_LT(static_cast<double>(intact.blob_points), 0.02 * static_cast<double>(intact.points))
      << intact.blob_points << " of " << intact.points;
  EXPECT_GT(static_cast<double>(noisy.blob_points), s.broken_blob_ratio * static_cast<double>(noisy.points))
      << noisy.blob_points << " of " << noisy.points;
  // At least a broken window each (share >= broken_blob_ratio): condemned
  // when the second window closes (t = 1.05) at the latest.
  ASSERT_EQ(condemned_at.size(), 1u);
  EXPECT_LE(condemned_at[0], 1.05 + 1e-9);
  EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  EXPECT_EQ(scene.monitor->judgement(TileKey{0, 0}), TileJudgement::kOk);
}

TEST(TileMismatchMonitor, MapNoiseWithinTheSurveyLidarsIsNotBlurred) {
  // 3 cm of displacement (a survey lidar's own noise) leaves every cell
  // as thin as a surface but for the pillar's: a 1 m box that falls in one
  // cell is a hollow blob there (faces 1 m apart each way). A few such
  // cells are a small share of a tile's points: the whole map stays ok.
  Scene scene(survey_with_noisy_tile(0.03), TileMismatchSettings{});
  const auto reports = run_windows(scene, 4, [](int) { return testing::two_tile_world(); });
  const BlobCounts c = blobs_of(reports, TileKey{1, 0});
  ASSERT_GT(c.points, 1000u);
  EXPECT_LT(static_cast<double>(c.blob_points),
            0.5 * scene.monitor->settings().suspect_blob_ratio * static_cast<double>(c.points))
      << c.blob_points << " of " << c.points;
  // However close, the pillar is one cell (or the few it straddles).
  for (const auto& r : reports) {
    EXPECT_LT(nlohmann::json::parse(r.detail_json).at("blob_cells").get<std::uint32_t>(),
              scene.monitor->settings().suspect_blob_cells);
  }
  EXPECT_TRUE(scene.monitor->broken_tiles().empty());
}

TEST(TileMismatchMonitor, ARealSurveyMapHasAlmostNoBlobCells) {
  // The blurred-map cues assume a survey's surfaces are planes, edges and
  // corners, never round blobs. The one real prebuilt map we have
  // (hdl_localization's map2.pcd, 30 x 29 m of buildings, ground and
  // vegetation): fewer than 1 % of its NDT cells are blobs.
  const std::string path = testing::shared_data("hdl_map/map2.pcd");
  FLEETMAP_REQUIRE_FILE(path);
  auto reader = PcdStreamReader::open(path);
  ASSERT_TRUE(reader.ok()) << reader.status();
  auto points = testing::read_all(**reader);
  ASSERT_TRUE(points.ok()) << points.status();
  std::vector<Eigen::Vector3d> map;
  for (const SourcePoint& p : *points) map.emplace_back(p.x, p.y, p.z);
  auto target = NdtTarget::from_points(map, NdtVoxelSettings{}, Eigen::Vector3d::Zero());
  ASSERT_TRUE(target.ok()) << target.status();
  const auto& cells = (*target)->cells();
  ASSERT_GT(cells.size(), 1000u);
  const auto blobs = std::count_if(cells.begin(), cells.end(),
                                   [](const NdtTarget::Cell& c) { return is_blob_cell(c, TileMismatchSettings{}); });
  std::printf("%td of %zu cells are blobs\n", blobs, cells.size());
  EXPECT_LT(static_cast<double>(blobs), 0.01 * static_cast<double>(cells.size()));
}

// The east wall's face lies 0.2 m inside its 1 m cells and the survey
// mapped both its faces: each cell keeps the displaced points that stay in
// it, so its mean lies behind the face the robot sees, and the map-in-front
// rule takes the cell for a near face (a known limit, docs/validity.md).
// The tests below are about the blurred-cell count itself: the rule off.
TileMismatchSettings blurred_wall_settings() {
  TileMismatchSettings s = without_violations();
  s.blob_needs_map_in_front = false;
  return s;
}

TEST(TileMismatchMonitor, ABlurredStretchOfABusyTileIsCountedInCells) {
  // Only the far end of tile (1,0) blurred (x >= 36 m: floor and the east
  // wall): most of the tile's points land on its intact floor near the
  // sensor, so the blob share stays under its suspect level (as on
  // sim800c2's noise tiles while the robot approached them), but they fall
  // in dozens of different blob cells.
  for (const bool count_cells : {true, false}) {
    SCOPED_TRACE(count_cells ? "blob cells counted" : "blob share alone");
    TileMismatchSettings s = blurred_wall_settings();
    s.ok_report_interval_s = 0.0;  // every window reported, ok or not
    if (!count_cells) {
      s.suspect_blob_cells = 1000000;
      s.broken_blob_cells = 2000000;
    }
    Scene scene(survey_with_noisy_tile(0.6, 36.0), s);
    std::vector<double> condemned_at;
    const auto reports = run_windows(
        scene, 3, [](int) { return testing::two_tile_world(); }, &condemned_at);
    std::size_t windows = 0;
    std::vector<bool> condemns;
    for (const auto& r : reports) {
      if (r.key != TileKey{1, 0}) continue;
      ++windows;
      const auto detail = nlohmann::json::parse(r.detail_json);
      condemns.push_back(detail.at("condemns").get<bool>());
      const auto points = detail.at("points").get<double>();
      EXPECT_LT(detail.at("blob_points").get<double>(), s.suspect_blob_ratio * points);
      EXPECT_GE(detail.at("blob_cells").get<std::uint32_t>(), TileMismatchSettings{}.broken_blob_cells);
    }
    EXPECT_EQ(windows, 3u);
    if (count_cells) {
      // Condemned as the first window closes (its strength is capped at
      // condemn_evidence).
      ASSERT_EQ(condemned_at.size(), 1u);
      EXPECT_LE(condemned_at[0], 0.55 + 1e-9);
      EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
      // Its report says so (the fusion weighs that window as the evidence
      // the test summed), and only that one.
      EXPECT_EQ(condemns, (std::vector<bool>{true, false, false}));
    } else {
      EXPECT_TRUE(condemned_at.empty());
      EXPECT_EQ(condemns, (std::vector<bool>{false, false, false}));
    }
    EXPECT_EQ(scene.monitor->judgement(TileKey{0, 0}), TileJudgement::kOk);
  }
}

// two_tile_world with its east wall replaced by a building whose facade
// lies 0.4 m inside its 1 m cells; the survey sampled the facade, and the
// building's back lies in other cells.
std::vector<testing::WorldBox> facade_world() {
  std::vector<testing::WorldBox> world = testing::two_tile_world();
  world[3] = {{36.4, 1.0, 0.0}, {39.9, 18.0, 4.0}};
  return world;
}

TEST(TileMismatchMonitor, AFacadeBlurredInsideItsCellsIsBlurredWithAFrontMargin) {
  // Noise of zero mean centres the blur on the facade, but each cell keeps
  // only the slice of it that falls inside, so the cell's mean lies a few
  // centimetres behind the face the robot sees, by chance of where the
  // cell's edge falls. Without a margin the map-in-front rule takes those
  // cells for near faces; with half the cell's thinnest spread
  // (blob_front_margin_sigmas) they count as blurred.
  std::uint64_t blurred_at[2] = {0, 0}, near_at[2] = {0, 0};
  for (const int with_margin : {0, 1}) {
    SCOPED_TRACE(with_margin);
    TileMismatchSettings s = without_violations();
    s.blob_front_margin_sigmas = with_margin ? 0.5 : 0.0;
    s.ok_report_interval_s = 0.0;
    std::vector<Eigen::Vector3d> survey = testing::sample_world(facade_world(), 40.0, 3);
    std::mt19937 rng(7);
    std::normal_distribution<double> noise(0.0, kFacadeBlurM);
    for (Eigen::Vector3d& p : survey) {
      if (p.x() >= 36.0) p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    }
    Scene scene(survey, s);
    std::vector<double> condemned_at;
    const auto reports = run_windows(
        scene, 3, [](int) { return facade_world(); }, &condemned_at);
    for (const auto& r : reports) {
      if (r.key != TileKey{1, 0}) continue;
      const auto detail = nlohmann::json::parse(r.detail_json);
      blurred_at[with_margin] += detail.at("blob_cells").get<std::uint64_t>();
      near_at[with_margin] += detail.at("near_face_cells").get<std::uint64_t>();
    }
    std::printf("margin %d: blurred cells %llu, near faces %llu, condemned %zu\n", with_margin,
                static_cast<unsigned long long>(blurred_at[with_margin]),
                static_cast<unsigned long long>(near_at[with_margin]), condemned_at.size());
    if (with_margin) {
      EXPECT_GT(blurred_at[1], 2 * near_at[1]);
      EXPECT_EQ(condemned_at.size(), 1u);
      EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
    } else {
      EXPECT_GT(near_at[0], blurred_at[0]);
      EXPECT_TRUE(condemned_at.empty());
    }
    EXPECT_EQ(scene.monitor->judgement(TileKey{0, 0}), TileJudgement::kOk);
  }
}

// Tree crowns and a hedge in tile (1,0) of two_tile_world.
std::vector<testing::FoliageBox> garden() {
  return {{{24.0, 10.0, 2.5}, {27.0, 13.0, 5.0}, 2.0},
          {{30.0, 7.0, 2.0}, {33.0, 10.0, 4.5}, 1.5},
          {{22.0, 15.0, 0.0}, {36.0, 16.2, 1.6}, 4.0}};
}

// The survey of two_tile_world with the garden's foliage as volumes.
std::vector<Eigen::Vector3d> survey_with_garden() {
  std::vector<Eigen::Vector3d> map = testing::sample_world(testing::two_tile_world(), 40.0, 3);
  const auto leaves = testing::sample_foliage(garden(), 300.0, 5);
  map.insert(map.end(), leaves.begin(), leaves.end());
  return map;
}

// 3 s of scans at 10 Hz of two_tile_world with `foliage`, each beam's
// depth into the foliage drawn afresh per scan. Returns whether any tile
// became broken; every report of tile (1,0) goes to `on_report`.
template <typename OnReport>
bool run_foliage_scans(Scene& scene, const std::vector<testing::FoliageBox>& foliage, unsigned seed,
                       OnReport on_report) {
  bool condemned = false;
  for (int k = 0; k < 31; ++k) {
    const auto sweep = testing::simulate_sweep_with_foliage(testing::two_tile_world(), foliage, kSensor,
                                                            seed + static_cast<unsigned>(k));
    auto update = scene.observe(sweep, kSensor, 0.05 + 0.1 * k);
    EXPECT_TRUE(update.ok());
    if (!update.ok()) break;
    condemned = condemned || !update->became_broken.empty();
    for (const auto& r : update->reports) {
      if (r.key == TileKey{1, 0}) on_report(nlohmann::json::parse(r.detail_json));
    }
  }
  return condemned;
}

TEST(TileMismatchMonitor, FoliageIsPermeableNotBlurred) {
  // Foliage is a blob in the survey (returns from every depth) and in
  // every scan: each beam returns from a new random depth inside it. The
  // map is intact, so nothing may be condemned. With the scan's thickness
  // test off (every blob cell counted, as before it existed) the same
  // scans condemn the garden's tile: the test bites.
  for (const bool thickness_test : {true, false}) {
    SCOPED_TRACE(thickness_test ? "scan thickness judged" : "every blob cell counted");
    TileMismatchSettings s;
    s.ok_report_interval_s = 0.0;
    if (!thickness_test) {
      s.blob_max_scan_thickness = 1e3;
      s.blob_needs_map_in_front = false;
    }
    Scene scene(survey_with_garden(), s);
    std::uint64_t permeable = 0, blurred = 0, blob_points = 0;
    const bool condemned = run_foliage_scans(scene, garden(), 50, [&](const nlohmann::json& detail) {
      permeable += detail.at("permeable_cells").get<std::uint64_t>();
      blurred += detail.at("blob_cells").get<std::uint64_t>();
      blob_points += detail.at("blob_points").get<std::uint64_t>();
    });
    std::printf("blob points %llu, blurred cells %llu, permeable cells %llu\n",
                static_cast<unsigned long long>(blob_points), static_cast<unsigned long long>(blurred),
                static_cast<unsigned long long>(permeable));
    ASSERT_GT(blob_points, 500u);  // the foliage is seen, and it is blobs
    if (thickness_test) {
      EXPECT_FALSE(condemned);
      EXPECT_GT(permeable, 4 * blurred);
      EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kOk);
    } else {
      EXPECT_TRUE(condemned);
    }
  }
}

TEST(TileMismatchMonitor, ABlurredWallBehindFoliageIsStillBlurred) {
  // The garden intact, but the east wall's map points displaced by 0.6 m:
  // the robot sees the wall thin where the map is a blob, next to foliage
  // that is a blob in both. The wall's tile is condemned.
  std::vector<Eigen::Vector3d> map = survey_with_garden();
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 0.6);
  for (Eigen::Vector3d& p : map) {
    if (p.x() >= 38.5) p += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
  }
  Scene scene(std::move(map), blurred_wall_settings());
  bool condemned = false;
  for (int k = 0; k < 31 && !condemned; ++k) {
    const auto sweep = testing::simulate_sweep_with_foliage(testing::two_tile_world(), garden(), kSensor, 50 + k);
    auto update = scene.observe(sweep, kSensor, 0.05 + 0.1 * k);
    ASSERT_TRUE(update.ok());
    condemned = !update->became_broken.empty();
  }
  EXPECT_TRUE(condemned);
  EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
}

TEST(TileMismatchMonitor, BoxesThatEachFillACellAreSeenByTheirNearFaceNotBlurred) {
  // An intact map of a row of 0.8 m boxes (planters on a wall, lamp
  // housings), each inside one 1 m cell: a hollow box is an isotropic blob
  // there, and the robot sees its near face, a thin surface. The cell's
  // mean, the box's centre, lies behind that face, so the map puts nothing
  // in front of it: nothing is blurred and the tile stays ok. Counting every
  // thin blob cell (the rule off) the same scans condemn the intact tile.
  std::vector<WorldBox> world = testing::two_tile_world();
  for (int k = 0; k < 12; ++k) {
    const double y = 4.0 + k;
    world.push_back({{29.1, y + 0.1, 1.1}, {29.9, y + 0.9, 1.9}});
  }
  // The front margin (blob_front_margin_sigmas) keeps them out too: a near
  // face lies at least one of its cell's standard deviations in front of
  // the mean.
  for (const double margin : {0.0, 0.5}) {
    for (const bool rule : {true, false}) {
      if (margin > 0.0 && !rule) continue;
      SCOPED_TRACE(rule ? "map in front needed" : "every thin blob cell counted");
      SCOPED_TRACE(margin);
      TileMismatchSettings s;
      s.blob_needs_map_in_front = rule;
      s.blob_front_margin_sigmas = margin;
      s.ok_report_interval_s = 0.0;  // every window reported, ok or not
      Scene scene(testing::sample_world(world, 40.0, 3), s);
      std::uint64_t blurred = 0, near_faces = 0;
      std::vector<TileKey> became_broken;
      for (const auto& r : scene.run(world, kSensor, 12.0, &became_broken)) {
        if (r.key != TileKey{1, 0}) continue;
        const auto detail = nlohmann::json::parse(r.detail_json);
        blurred += detail.at("blob_cells").get<std::uint64_t>();
        near_faces += detail.at("near_face_cells").get<std::uint64_t>();
      }
      std::printf("blurred cells %llu, near faces %llu\n", static_cast<unsigned long long>(blurred),
                  static_cast<unsigned long long>(near_faces));
      if (rule) {
        EXPECT_EQ(blurred, 0u);
        EXPECT_GT(near_faces, 0u);
        EXPECT_TRUE(became_broken.empty());
        EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kOk);
      } else {
        EXPECT_EQ(near_faces, 0u);
        EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
      }
    }
  }
}

TEST(TileMismatchMonitor, AHedgeThatGrewIsVegetationChangeNotStructure) {
  // The garden's hedge grew 0.5 m toward the sensor and 0.6 m taller since
  // the survey (a season or two): hundreds of new static points a window,
  // each next to the hedge's permeable voxels. Reported as vegetation change, never
  // condemned; counted as new structure (vegetation off) the same growth
  // condemns the tile.
  std::vector<testing::FoliageBox> grown = garden();
  grown[2].lo.y() -= 0.5;
  grown[2].hi.z() += 0.6;
  for (const bool vegetation : {true, false}) {
    SCOPED_TRACE(vegetation ? "vegetation judged" : "vegetation off");
    TileMismatchSettings s;
    if (!vegetation) s.vegetation_radius_voxels = 0;
    Scene scene(survey_with_garden(), s);
    bool vegetation_change = false;
    std::uint64_t vegetation_points = 0;
    const bool condemned = run_foliage_scans(scene, grown, 70, [&](const nlohmann::json& detail) {
      vegetation_change = vegetation_change || detail.at("vegetation_change").get<bool>();
      vegetation_points += detail.at("vegetation_points").get<std::uint64_t>();
    });
    if (vegetation) {
      EXPECT_FALSE(condemned);
      EXPECT_TRUE(vegetation_change) << vegetation_points;
    } else {
      EXPECT_TRUE(condemned);
      EXPECT_EQ(vegetation_points, 0u);
    }
  }
}

}  // namespace
}  // namespace fleetmap
