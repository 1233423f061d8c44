// The free-space checker's view of the survey: which places a survey
// viewpoint within range had a line of sight to, and the survey lidar's
// beam model (SurveyViewpoints).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "localizer/free_space_checker.hpp"
#include "localizer/segment_tiles.hpp"
#include "tests/localizer/free_space_checker_fixture.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"

namespace fleetmap {
namespace {

// The survey's own view: a place is known to the map only where a survey
// viewpoint within its range had a line of sight to it.
std::vector<std::uint8_t> hidden_of(const FreeSpaceChecker& checker, const SurveyViewpoints& viewpoints,
                                    const std::vector<Eigen::Vector3d>& points) {
  std::vector<std::uint8_t> hidden;
  checker.hidden_from_survey(&viewpoints, 4, points, std::vector<std::uint8_t>(points.size(), 1), hidden);
  return hidden;
}

SurveyViewpoints survey_along_y4(double range_m) {
  std::vector<SurveyViewpoint> path;
  for (double x = 2.0; x <= 38.0; x += 1.0) path.push_back({{x, 4.0, 1.9}, range_m});
  auto viewpoints = SurveyViewpoints::create(std::move(path));
  EXPECT_TRUE(viewpoints.ok());
  return std::move(viewpoints).value();
}

TEST(FreeSpaceChecker, PlacesBehindAWallWereHiddenFromTheSurvey) {
  // A long wall across both tiles at y = 10; the survey drove along y = 4.
  auto world = testing::two_tile_world();
  world.push_back({{2.0, 10.0, 0.0}, {38.0, 10.3, 3.0}});
  auto checker = make_checker();
  add_world(*checker, world);
  const std::vector<Eigen::Vector3d> points{
      {20.0, 15.0, 0.5},   // behind the wall: every line of sight crosses it
      {20.0, 7.0, 0.05},   // on the floor in front: lines graze the floor, which hides nothing
      {12.0, 8.5, 1.5},    // in the open in front of the wall
      {20.0, 15.0, 5.0}};  // behind the wall but above it: seen over the top
  const auto hidden = hidden_of(*checker, survey_along_y4(60.0), points);
  EXPECT_EQ(hidden, (std::vector<std::uint8_t>{1, 0, 0, 0}));
  // Without the wall the place behind it is in view.
  auto open = make_checker();
  add_world(*open, testing::two_tile_world());
  EXPECT_EQ(hidden_of(*open, survey_along_y4(60.0), points)[0], 0);
  // A place farther from every viewpoint than its range was never surveyed.
  EXPECT_EQ(hidden_of(*open, survey_along_y4(5.0), {{20.0, 15.0, 0.5}})[0], 1);
  // No viewpoints: nothing is judged hidden (the caller has no survey view).
  EXPECT_EQ(hidden_of(*open, SurveyViewpoints{}, points), (std::vector<std::uint8_t>(points.size(), 0)));
}

TEST(FreeSpaceChecker, ATileVersionIsJudgedFromItsOwnViewpoints) {
  // A wall across both tiles at y = 10; the survey drove along y = 4, so the
  // strip behind the wall was hidden from it. Tile (1,0) was later rebuilt
  // from a recording that drove behind the wall (y = 16): its version
  // carries those viewpoints, tile (0,0) carries none.
  auto world = testing::two_tile_world();
  world.push_back({{2.0, 10.0, 0.0}, {38.0, 10.3, 3.0}});
  auto checker = make_checker();
  // Dense enough that every line through the wall passes near its points.
  auto tiles = testing::cut_tiles(testing::sample_world(world, 200.0, 7), kTile);
  for (double x = 22.0; x <= 38.0; x += 1.0) {
    tiles[TileKey{1, 0}].viewpoints.push_back({static_cast<float>(x - kTile), 16.0f, 1.9f, 60.0f});
  }
  for (const auto& [key, cloud] : tiles) ASSERT_TRUE(checker->add_tile(cloud).ok());
  EXPECT_EQ(checker->tiles_with_viewpoints(), 1u);
  const std::vector<Eigen::Vector3d> behind_the_wall{{10.0, 15.0, 0.5}, {30.0, 15.0, 0.5}};
  // Tile (0,0) falls back to the survey's list; tile (1,0) uses its own.
  EXPECT_EQ(hidden_of(*checker, survey_along_y4(60.0), behind_the_wall), (std::vector<std::uint8_t>{1, 0}));
  // Without a map-wide list, a tile with no viewpoints says nothing.
  std::vector<std::uint8_t> hidden;
  checker->hidden_from_survey(nullptr, 4, behind_the_wall, std::vector<std::uint8_t>(2, 1), hidden);
  EXPECT_EQ(hidden, (std::vector<std::uint8_t>{0, 0}));
  // ...and its own viewpoints still judge: from behind the wall only, the
  // open space in front of it (y = 7) was hidden from the recording.
  checker->hidden_from_survey(nullptr, 4, {{30.0, 7.0, 1.5}}, std::vector<std::uint8_t>(1, 1), hidden);
  EXPECT_EQ(hidden, (std::vector<std::uint8_t>{1}));
  checker->remove_tile(TileKey{1, 0});
  EXPECT_EQ(checker->tiles_with_viewpoints(), 0u);
}

TEST(FreeSpaceChecker, ASurveysSightThroughARebuiltTileIsNotKnownToBeClear) {
  // two_tile_world's north wall (y = 19) hid the strip behind it (row 1)
  // from the survey along y = 4. Tile (1,0) was then rebuilt from a
  // recording that never saw its part of the wall: the rebuilt version
  // lacks it, and the survey's lines to a place behind it look clear (the
  // demo's pass 2, docs/results.md session 19 (a), session 21).
  auto tiles = testing::cut_tiles(testing::sample_world(testing::two_tile_world(), 200.0, 7), kTile);
  TileCloud rebuilt = tiles[TileKey{1, 0}];
  rebuilt.points.erase(
      std::remove_if(rebuilt.points.begin(), rebuilt.points.end(), [](const TilePoint& p) { return p.y_m > 18.5f; }),
      rebuilt.points.end());
  const std::size_t surveyed_points = tiles[TileKey{1, 0}].points.size();
  ASSERT_LT(rebuilt.points.size(), surveyed_points);
  const std::vector<Eigen::Vector3d> places{{30.0, 25.0, 0.5},   // behind the wall, past the rebuilt tile
                                            {10.0, 12.0, 1.5}};  // in the open in front, in the survey's tile
  auto judge = [&](FreeSpaceChecker::TileContent content, const FreeSpaceSettings& settings) {
    auto checker = make_checker(settings);
    EXPECT_TRUE(checker->add_tile(tiles[TileKey{0, 0}]).ok());
    EXPECT_TRUE(checker->add_tile(rebuilt, content).ok());
    return hidden_of(*checker, survey_along_y4(60.0), places);
  };
  // The survey's own map: the place behind the wall was hidden.
  auto survey = make_checker();
  for (const auto& [key, cloud] : tiles) ASSERT_TRUE(survey->add_tile(cloud).ok());
  EXPECT_EQ(hidden_of(*survey, survey_along_y4(60.0), places), (std::vector<std::uint8_t>{1, 0}));
  // After the repair: the lines through the rebuilt tile are unknown, so
  // the place stays hidden as it was; the one in front is still seen.
  EXPECT_EQ(judge(FreeSpaceChecker::TileContent::kLater, {}), (std::vector<std::uint8_t>{1, 0}));
  // Walking them through the rebuilt points (before session 21, or the same
  // points taken for the survey's): the survey "saw" past a wall it could not.
  FreeSpaceSettings walk_through;
  walk_through.survey_sights_through_later_tiles = true;
  EXPECT_EQ(judge(FreeSpaceChecker::TileContent::kLater, walk_through), (std::vector<std::uint8_t>{0, 0}));
  EXPECT_EQ(judge(FreeSpaceChecker::TileContent::kSurvey, {}), (std::vector<std::uint8_t>{0, 0}));
  // Tiles loaded ahead keep what they are.
  auto ahead = make_checker();
  ASSERT_TRUE(ahead->add_tile(tiles[TileKey{0, 0}]).ok());
  ASSERT_TRUE(ahead->prepare_tile(rebuilt, FreeSpaceChecker::TileContent::kLater).ok());
  ASSERT_TRUE(ahead->add_tile(rebuilt).ok());
  EXPECT_EQ(hidden_of(*ahead, survey_along_y4(60.0), places), (std::vector<std::uint8_t>{1, 0}));
}

TEST(SegmentTiles, TheTilesASegmentCrossesAreWalkedInOrder) {
  const std::vector<TileKey> keys{{1, 0}};
  // Diagonal from tile (0,0) to (1,1): through (1,0) when it passes right of the corner, through (0,1) when left.
  EXPECT_TRUE(segment_crosses_any_tile({2.0, 4.0}, {30.0, 25.0}, 20.0, keys));
  EXPECT_FALSE(segment_crosses_any_tile({2.0, 4.0}, {25.0, 35.0}, 20.0, keys));
  EXPECT_FALSE(segment_crosses_any_tile({2.0, 4.0}, {18.0, 12.0}, 20.0, keys));   // within (0,0)
  EXPECT_TRUE(segment_crosses_any_tile({25.0, 5.0}, {26.0, 6.0}, 20.0, keys));    // within (1,0)
  EXPECT_TRUE(segment_crosses_any_tile({-5.0, 10.0}, {45.0, 10.0}, 20.0, keys));  // through it
  EXPECT_FALSE(segment_crosses_any_tile({-5.0, 10.0}, {-45.0, 10.0}, 20.0, keys));
  EXPECT_TRUE(segment_crosses_any_tile({30.0, -30.0}, {30.0, 30.0}, 20.0, keys));  // vertical
  EXPECT_FALSE(segment_crosses_any_tile({2.0, 4.0}, {30.0, 25.0}, 20.0, {}));
}

TEST(FreeSpaceChecker, GroundUnderAHedgeWasHiddenFromTheSurvey) {
  // A hedge 1.2 m thick and 1.8 m tall along y = 8..9.2: the ground just
  // behind it was out of the survey's sight, the ground in front was not.
  const auto world = testing::two_tile_world();
  const std::vector<testing::FoliageBox> hedge{{{2.0, 8.0, 0.0}, {38.0, 9.2, 1.8}, 3.0}};
  std::vector<Eigen::Vector3d> map = testing::sample_world(world, 40.0, 7);
  const auto leaves = testing::sample_foliage(hedge, 1000.0, 8);
  map.insert(map.end(), leaves.begin(), leaves.end());
  auto checker = make_checker();
  for (const auto& [key, cloud] : testing::cut_tiles(map, kTile)) ASSERT_TRUE(checker->add_tile(cloud).ok());
  const auto hidden = hidden_of(*checker, survey_along_y4(60.0), {{20.0, 9.8, 0.05}, {20.0, 6.5, 0.05}});
  EXPECT_EQ(hidden, (std::vector<std::uint8_t>{1, 0}));
}

TEST(FreeSpaceChecker, TheFarSideOfALawnBetweenTheSurveysBeamsWasNotSampled) {
  // A level 32-beam survey lidar (-25..+15 deg) at 1.9 m drives along
  // y = 0. A lawn 0.3 m high spans y = 20..33; the map has its top only to
  // y = 30, where the -3.06 deg beam lands on it. Its top at y = 33 has a
  // clear straight line from the path, 0.15 m above the lawn's rim, but
  // the only beam passing within 0.2 m of it is that -3.06 deg one, which
  // the lawn stops at y = 30: the survey never sampled it.
  // The map holds the lawn's top only (no rim face to stop a line): only a
  // grazing crossing of that top can block the beam.
  std::vector<Eigen::Vector3d> lawn;
  for (double x = 0.05; x < 40.0; x += 0.1) {
    for (double y = 20.05; y < 30.0; y += 0.1) lawn.push_back({x, y, 0.3});
  }
  auto checker = make_checker();
  for (const auto& [key, cloud] : testing::cut_tiles(lawn, kTile)) ASSERT_TRUE(checker->add_tile(cloud).ok());
  std::vector<SurveyViewpoint> path;
  for (double x = -20.0; x <= 60.0; x += 1.0) path.push_back({{x, 0.0, 1.9}, 40.0, -25.0, 15.0, 32});
  const auto with_beams = SurveyViewpoints::create(path).value();
  const Eigen::Vector3d far_side{20.0, 33.0, 0.3}, near_side{20.0, 12.0, 0.3};
  EXPECT_EQ(hidden_of(*checker, with_beams, {far_side, near_side}), (std::vector<std::uint8_t>{1, 0}));
  // Without the beam model the straight line decides: seen.
  for (SurveyViewpoint& v : path) v.beams = 0;
  EXPECT_EQ(hidden_of(*checker, SurveyViewpoints::create(path).value(), {far_side})[0], 0);
  // ...and so it does with the rule off.
  FreeSpaceSettings off;
  off.survey_beam_pattern = false;
  auto plain = make_checker(off);
  for (const auto& [key, cloud] : testing::cut_tiles(lawn, kTile)) ASSERT_TRUE(plain->add_tile(cloud).ok());
  EXPECT_EQ(hidden_of(*plain, with_beams, {far_side})[0], 0);
}

TEST(FreeSpaceChecker, RaysThroughTheFringeOfACrownThatLostItsLeavesAreFoliage) {
  // The map: a crown (x 24..28, y 8..12, z 2..5) and, just south of it, a
  // layer of twigs too sparse for the volume test (solid voxels beside
  // permeable ones). Now the crown is bare: the robot's rays to the north
  // wall pass where the twigs were. That is foliage thinning, not a wall
  // that went: foliage_rays, not violating_rays.
  const std::vector<testing::FoliageBox> crown{{{24.0, 8.0, 2.0}, {28.0, 12.0, 5.0}, 3.0}};
  std::vector<Eigen::Vector3d> map = testing::sample_world(testing::two_tile_world(), 40.0, 7);
  const auto leaves = testing::sample_foliage(crown, 1000.0, 8);
  map.insert(map.end(), leaves.begin(), leaves.end());
  for (double x = 24.0; x <= 28.0; x += 0.2) {
    for (double z = 2.0; z <= 5.0; z += 0.2) map.push_back({x, 7.8, z});
  }
  FreeSpaceSettings s;
  s.max_rays = 100000;  // every ray
  const Eigen::Isometry3d T = testing::pose_xyz_yaw(26.0, 2.0, 1.5, 1.5707963267948966);
  const auto hits = sweep_hits(testing::two_tile_world(), T);
  auto rays_of = [&](const FreeSpaceSettings& settings) {
    auto checker = make_checker(settings);
    for (const auto& [key, cloud] : testing::cut_tiles(map, kTile)) EXPECT_TRUE(checker->add_tile(cloud).ok());
    auto counts = checker->check(T.translation(), hits);
    EXPECT_TRUE(counts.ok());
    const TileRayCounts* c = find(*counts, TileKey{1, 0});
    return c ? *c : TileRayCounts{};
  };
  const TileRayCounts fringe = rays_of(s);
  EXPECT_GT(fringe.foliage_rays, 10u);
  // Only rays at the layer's own edges, where fewer neighbours are
  // foliage, still violate.
  EXPECT_LT(4 * fringe.violating_rays, fringe.foliage_rays);
  s.foliage_fringe = false;
  const TileRayCounts plain = rays_of(s);
  EXPECT_GT(plain.violating_rays, 10u);
  EXPECT_EQ(plain.foliage_rays, 0u);
}

TEST(SurveyViewpoints, RefusesBadFilesAndPicksViewpointsInRange) {
  EXPECT_EQ(SurveyViewpoints::load_csv("/nonexistent/viewpoints.csv").status().code(), StatusCode::kNotFound);
  const std::string path = ::testing::TempDir() + "/viewpoints.csv";
  auto write = [&](const std::string& text) {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::fputs(text.c_str(), f);
    std::fclose(f);
  };
  for (const char* bad : {"x,y,z\n1,2,3\n", "x_m,y_m,z_m,max_range_m\n1,2,3\n", "x_m,y_m,z_m,max_range_m\n1,2,3,40,5\n",
                          "x_m,y_m,z_m,max_range_m\nnan,2,3,40\n", "x_m,y_m,z_m,max_range_m\n1,2,3,-1\n",
                          "x_m,y_m,z_m,max_range_m\n1,2,3,1e9\n"}) {
    write(bad);
    EXPECT_EQ(SurveyViewpoints::load_csv(path).status().code(), StatusCode::kInvalidArgument) << bad;
  }
  std::vector<SurveyViewpoint> path_points;
  for (int i = 0; i < 100; ++i) path_points.push_back({{static_cast<double>(i), 0.0, 2.0}, 10.0});
  ASSERT_TRUE(SurveyViewpoints::write_csv(path, path_points).ok());
  auto loaded = SurveyViewpoints::load_csv(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status().to_string();
  EXPECT_EQ(loaded->size(), 100u);
  std::vector<SurveySight> near;
  loaded->reaching({50.0, 0.0, 2.0}, 4, near);
  ASSERT_EQ(near.size(), 4u);
  // Spread over the 21 in range (x 40..60), not the four nearest.
  for (const SurveySight& v : near) EXPECT_LE(std::abs(v.from_m.x() - 50.0), 10.0);
  EXPECT_LT(near.front().from_m.x(), 45.0);
  EXPECT_GT(near.back().from_m.x(), 55.0);
  loaded->reaching({500.0, 0.0, 2.0}, 4, near);
  EXPECT_TRUE(near.empty());
  // The four-column form (no field of view) still loads.
  write("x_m,y_m,z_m,max_range_m\n1,2,3,40\n");
  ASSERT_TRUE(SurveyViewpoints::load_csv(path).ok());
  write("x_m,y_m,z_m,max_range_m,min_elevation_deg,max_elevation_deg\n1,2,3,40,15,-25\n");
  EXPECT_EQ(SurveyViewpoints::load_csv(path).status().code(), StatusCode::kInvalidArgument);
  // The beam column: a whole number, 0 (unknown) or 2 and more.
  const std::string with_beams = "x_m,y_m,z_m,max_range_m,min_elevation_deg,max_elevation_deg,beams\n";
  write(with_beams + "1,2,3,40,-25,15,32\n");
  ASSERT_TRUE(SurveyViewpoints::load_csv(path).ok());
  for (const char* bad : {"1,2,3,40,-25,15,1\n", "1,2,3,40,-25,15,2.5\n", "1,2,3,40,-25,15,-4\n",
                          "1,2,3,40,-25,15,1e12\n", "1,2,3,40,-25,15\n"}) {
    write(with_beams + bad);
    EXPECT_EQ(SurveyViewpoints::load_csv(path).status().code(), StatusCode::kInvalidArgument) << bad;
  }
}

TEST(SurveyViewpoints, APlaceAboveTheSurveyLidarsFieldOfViewWasNotSeen) {
  // A survey lidar with beams from -25 to +15 deg at 1.9 m, driving along
  // y = 0, keeping returns to 40 m. A facade 10 m away: its 4 m level is
  // at 12 deg from the nearest viewpoints, in view; its 20 m level is at
  // 27 deg or more from every viewpoint within 40 m, above 18 deg (15 + the
  // tilt margin): the survey never saw it, however clear the line.
  std::vector<SurveyViewpoint> path;
  for (int i = -60; i <= 60; ++i) path.push_back({{static_cast<double>(i), 0.0, 1.9}, 40.0, -25.0, 15.0});
  auto survey = SurveyViewpoints::create(path).value();
  std::vector<SurveySight> from;
  SurveyReach fov;
  fov.field_of_view = true;
  survey.reaching({0.0, 10.0, 4.0}, 4, from, fov);
  EXPECT_EQ(from.size(), 4u);
  survey.reaching({0.0, 10.0, 20.0}, 4, from, fov);
  EXPECT_TRUE(from.empty());
  survey.reaching({0.0, 10.0, 20.0}, 4, from);
  EXPECT_EQ(from.size(), 4u);
  // Without a field of view (a file of four columns) it would count as seen.
  for (SurveyViewpoint& v : path) v.min_elevation_deg = -90.0, v.max_elevation_deg = 90.0;
  SurveyViewpoints::create(path).value().reaching({0.0, 10.0, 20.0}, 4, from, fov);
  EXPECT_EQ(from.size(), 4u);
}

TEST(SurveyViewpoints, AFarPlaceBetweenTwoBeamsOfALevelSurveyWasNotSampled) {
  // A level 32-beam survey lidar (-25..+15 deg, 1.29 deg apart) at 1.9 m
  // drives along y = 0 and keeps returns to 40 m. Beams -3.06 and -1.77
  // deg pass 35 m out at 0.03 m and 0.82 m: the top of a 0.3 m kerb or
  // lawn there lies between them, and from every viewpoint in range (35-40
  // m away) the beams pass at least 0.27 m from it: no survey beam came
  // within half a voxel (0.2 m) of it. A place on a beam (0.03 m) was
  // sampled, and so would the kerb be without the beams.
  std::vector<SurveyViewpoint> path;
  for (int i = -60; i <= 60; ++i) path.push_back({{static_cast<double>(i), 0.0, 1.9}, 40.0, -25.0, 15.0, 32});
  const auto survey = SurveyViewpoints::create(path).value();
  std::vector<SurveySight> from;
  survey.reaching({0.0, 35.0, 0.3}, 4, from);
  EXPECT_TRUE(from.empty());
  survey.reaching({0.0, 35.0, 0.03}, 4, from);
  ASSERT_FALSE(from.empty());
  // The sight ends where the beam passed, not at the place.
  for (const SurveySight& s : from) {
    EXPECT_TRUE(s.along_beam);
    EXPECT_NEAR(s.to_m.z(), 0.03, 0.2);
  }
  // Near the path the beams are dense: 10 m out every height is sampled.
  survey.reaching({0.0, 10.0, 0.3}, 4, from);
  EXPECT_EQ(from.size(), 4u);
  SurveyReach no_beams;
  no_beams.beam_pattern = false;
  survey.reaching({0.0, 35.0, 0.3}, 4, from, no_beams);
  EXPECT_EQ(from.size(), 4u);
  for (SurveyViewpoint& v : path) v.beams = 0;
  SurveyViewpoints::create(path).value().reaching({0.0, 35.0, 0.3}, 4, from);
  EXPECT_EQ(from.size(), 4u);
}

TEST(SurveyViewpoints, ABeamThatSkimsOverATopDidNotSampleIt) {
  // One sweep of a level 32-beam survey lidar at 1.9 m. Its beam at -1.77
  // deg passes 40 m out at z 0.66 m. A lawn's (or a car roof's) top at
  // 0.56 m there lies 0.1 m under the beam, within the vertical reach: but
  // the beam skims over it and comes down to 0.56 m 3.2 m farther on, so
  // the survey put no point on that top. A place 0.1 m above the beam is
  // met by it below its top (what stands there stands on the ground): that
  // place was sampled.
  const std::vector<SurveyViewpoint> one{{{0.0, 0.0, 1.9}, 60.0, -25.0, 15.0, 32}};
  const auto survey = SurveyViewpoints::create(one).value();
  std::vector<SurveySight> from;
  survey.reaching({0.0, 40.0, 0.56}, 4, from);
  EXPECT_TRUE(from.empty());
  survey.reaching({0.0, 40.0, 0.76}, 4, from);
  EXPECT_EQ(from.size(), 1u);
  // A top the beam comes down onto within 0.2 m was sampled: 4 mm under
  // the beam it lands 0.13 m past the place.
  survey.reaching({0.0, 40.0, 0.657}, 4, from);
  EXPECT_EQ(from.size(), 1u);
  // Without the rule the vertical reach alone decides.
  SurveyReach vertical_only;
  vertical_only.tops_need_a_descending_beam = false;
  survey.reaching({0.0, 40.0, 0.56}, 4, from, vertical_only);
  EXPECT_EQ(from.size(), 1u);
}

TEST(SurveyViewpoints, OnlyEvenlySpacedBeamsMakeABeamModel) {
  EXPECT_EQ(evenly_spaced_beams(
                {-15.0, -13.0, -11.0, -9.0, -7.0, -5.0, -3.0, -1.0, 1.0, 3.0, 5.0, 7.0, 9.0, 11.0, 13.0, 15.0}),
            16);
  EXPECT_EQ(evenly_spaced_beams({-25.0, -15.0, -7.0, -1.0, 3.0}), 0);  // denser near the horizon
  EXPECT_EQ(evenly_spaced_beams({2.0}), 0);
  EXPECT_EQ(evenly_spaced_beams({}), 0);
}

}  // namespace
}  // namespace fleetmap
