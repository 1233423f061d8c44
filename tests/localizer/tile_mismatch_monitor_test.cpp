#include "localizer/tile_mismatch_monitor.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>

#include "localizer/map_target_manager.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "tests/localizer/memory_tile_source.hpp"
#include "tests/localizer/mismatch_monitor_fixture.hpp"
#include "tests/localizer/mismatch_test_scenes.hpp"
#include "tests/localizer/ndt_test_scenes.hpp"
#include "tests/mapserver/io_test_util.hpp"

namespace fleetmap {
namespace {

std::map<TileKey, MismatchReport> last_report_per_tile(const std::vector<MismatchReport>& reports) {
  std::map<TileKey, MismatchReport> last;
  for (const auto& r : reports) last[r.key] = r;
  return last;
}

std::string judgement_of(const MismatchReport& r) { return nlohmann::json::parse(r.detail_json).at("judgement"); }

// Thresholds for this small scene: a tile here is mostly floor, so a
// changed wall is a smaller share of its points and rays than in a street.
// The intact test uses the same sensitive settings.
TileMismatchSettings scene_settings() {
  TileMismatchSettings s;
  s.suspect_unexplained = 0.04;
  s.broken_unexplained = 0.08;
  s.suspect_violation = 0.04;
  s.broken_violation = 0.08;
  return s;
}

TEST(TileMismatchMonitor, RefusesBadSettingsAndInput) {
  TileMismatchSettings s;
  s.broken_unexplained = 0.05;  // below the suspect threshold
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s = TileMismatchSettings{};
  s.robot_id.clear();
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s = TileMismatchSettings{};
  s.suspect_blob_ratio = 0.5;  // above the broken share
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s = TileMismatchSettings{};
  s.blob_isotropy = 0.0;
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s = TileMismatchSettings{};
  s.broken_static_unsupported_ratio = 1.5;
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s = TileMismatchSettings{};
  s.shift_test_step_m = 0.05;  // 60 steps each way: more than the test's 31
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s = TileMismatchSettings{};
  s.ray_violation_rate_intact = 0.3;  // above the broken rate: the test would reward clean rays
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  s = TileMismatchSettings{};
  s.point_correlation = -0.1;
  EXPECT_EQ(TileMismatchMonitor::create(s, kTile).status().code(), StatusCode::kInvalidArgument);
  auto monitor = TileMismatchMonitor::create({}, kTile);
  ASSERT_TRUE(monitor.ok());
  EXPECT_EQ((*monitor)->observe(MismatchScan{}, {}).status().code(), StatusCode::kInvalidArgument);
}

TEST(TileMismatchMonitor, IntactTilesAreJudgedOk) {
  const auto world = testing::two_tile_world();
  Scene scene(world, scene_settings());
  const auto reports = scene.run(world, kSensor, 3.0);
  const auto last = last_report_per_tile(reports);
  ASSERT_TRUE(last.count(TileKey{0, 0}));
  ASSERT_TRUE(last.count(TileKey{1, 0}));
  for (const auto& [key, r] : last) {
    EXPECT_EQ(judgement_of(r), "ok") << key << " " << r.detail_json;
    EXPECT_LT(r.unexplained_ratio, 0.05) << key;
    EXPECT_LT(r.free_space_violation_ratio, 0.05) << key;
    EXPECT_GT(r.inlier_ratio, 0.8) << key;
    EXPECT_EQ(r.tile_version, 1);
    EXPECT_EQ(r.robot_id, "robot");
  }
  EXPECT_TRUE(scene.monitor->broken_tiles().empty());
  EXPECT_EQ(scene.monitor->totals().broken_events, 0u);
}

TEST(TileMismatchMonitor, WallMissingFromTheMapLeavesPointsUnexplained) {
  // The world gained a hoarding in tile (1,0) that the map lacks.
  auto world = testing::two_tile_world();
  world.push_back({{24.0, 2.0, 0.0}, {36.0, 2.3, 3.0}});
  world.push_back({{22.0, 16.0, 0.0}, {36.0, 16.3, 3.0}});
  Scene scene(testing::two_tile_world(), scene_settings());
  std::vector<TileKey> became_broken;
  const auto reports = scene.run(world, kSensor, 3.0, &became_broken);
  const auto last = last_report_per_tile(reports);
  ASSERT_TRUE(last.count(TileKey{1, 0}));
  const MismatchReport& bad = last.at(TileKey{1, 0});
  EXPECT_EQ(judgement_of(bad), "broken") << bad.detail_json;
  EXPECT_GT(bad.unexplained_ratio, scene.monitor->settings().broken_unexplained);
  EXPECT_EQ(judgement_of(last.at(TileKey{0, 0})), "ok") << last.at(TileKey{0, 0}).detail_json;
  EXPECT_EQ(became_broken, (std::vector<TileKey>{TileKey{1, 0}}));
  EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  // The contract with the validity fusion: window end and first sighting in dataset time.
  const auto detail = nlohmann::json::parse(bad.detail_json);
  EXPECT_NEAR(detail.at("first_seen_s").get<double>(), 0.05, 1e-9);
  EXPECT_GT(detail.at("stamp_s").get<double>(), 2.5);
  // Condemned by the sequential test within about a second of first sight.
  double first_broken = 1e9;
  for (const auto& r : reports) {
    if (r.key == TileKey{1, 0} && judgement_of(r) == "broken") {
      first_broken = std::min(first_broken, nlohmann::json::parse(r.detail_json).at("stamp_s").get<double>());
    }
  }
  EXPECT_LE(first_broken, 1.0);
}

TEST(TileMismatchMonitor, MapWallTheWorldNoLongerHasViolatesFreeSpace) {
  auto map_world = testing::two_tile_world();
  map_world.push_back({{30.0, 4.0, 0.0}, {30.3, 16.0, 3.5}});  // demolished since the survey
  Scene scene(map_world, scene_settings());
  const auto reports = scene.run(testing::two_tile_world(), kSensor, 3.0);
  const auto last = last_report_per_tile(reports);
  const MismatchReport& bad = last.at(TileKey{1, 0});
  EXPECT_EQ(judgement_of(bad), "broken") << bad.detail_json;
  EXPECT_GT(bad.free_space_violation_ratio, scene.monitor->settings().broken_violation);
  EXPECT_EQ(judgement_of(last.at(TileKey{0, 0})), "ok") << last.at(TileKey{0, 0}).detail_json;
}

TEST(TileMismatchMonitor, NewStaticStructureNearMappedSurfacesIsCountedNotDiluted) {
  // A hoarding 1 m in front of the mapped north wall: every point of it is
  // within a cell of the wall's NDT distributions (so not "unexplained"),
  // but no map point lies within a fine voxel of it, and it stays put scan
  // after scan: new static structure, judged by its point count with the
  // default thresholds.
  auto world = testing::two_tile_world();
  world.push_back({{22.0, 17.7, 0.0}, {36.0, 18.0, 2.5}});
  Scene scene(testing::two_tile_world());
  const auto reports = scene.run(world, kSensor, 3.0);
  const auto last = last_report_per_tile(reports);
  ASSERT_TRUE(last.count(TileKey{1, 0}));
  const MismatchReport& bad = last.at(TileKey{1, 0});
  const auto detail = nlohmann::json::parse(bad.detail_json);
  EXPECT_LT(bad.unexplained_ratio, scene.monitor->settings().broken_unexplained) << bad.detail_json;
  EXPECT_GE(detail.at("static_unsupported").get<std::uint64_t>(), scene.monitor->settings().broken_new_structure_points)
      << bad.detail_json;
  EXPECT_EQ(judgement_of(bad), "broken") << bad.detail_json;
  EXPECT_EQ(judgement_of(last.at(TileKey{0, 0})), "ok") << last.at(TileKey{0, 0}).detail_json;
}

// A new surface seen from afar is crossed by the rings at scattered
// points: a few points each in many separate places, too few in all for
// the point count to condemn it soon. Fourteen posts 1 m apart stand for
// it, and are condemned within 1.5 s; about as many new points in one
// compact object (a parked thing the survey lacks) are one place, and the
// point count alone has not condemned it by then.
TEST(TileMismatchMonitor, NewStructureScatteredOverManyPlacesIsCondemned) {
  auto judge = [](const std::vector<WorldBox>& extra, std::uint64_t* static_points, std::uint32_t* clusters) {
    auto world = testing::two_tile_world();
    world.insert(world.end(), extra.begin(), extra.end());
    Scene scene(testing::two_tile_world());
    const auto reports = scene.run(world, kSensor, 1.5);
    const auto last = last_report_per_tile(reports);
    EXPECT_TRUE(last.count(TileKey{1, 0}));
    const auto detail = nlohmann::json::parse(last.at(TileKey{1, 0}).detail_json);
    *static_points = detail.at("static_unsupported").get<std::uint64_t>();
    *clusters = detail.at("static_clusters").get<std::uint32_t>();
    return scene.monitor->judgement(TileKey{1, 0});
  };
  // Posts on an arc 12 m around the sensor, 1.2 m apart, each as narrow as
  // one azimuth step and hit by one ring (+1°, at 1.71 m there): one point
  // a scan each, as a far surface gives.
  std::vector<WorldBox> posts;
  for (int k = 0; k < 18; ++k) {
    const double a = (-48.0 + 5.6 * k) * M_PI / 180.0;
    const double x = kSensor.translation().x() + 12.0 * std::cos(a), y = kSensor.translation().y() + 12.0 * std::sin(a);
    posts.push_back({{x - 0.08, y - 0.08, 1.62}, {x + 0.08, y + 0.08, 1.8}});
  }
  std::uint64_t scattered_points = 0, compact_points = 0;
  std::uint32_t scattered_clusters = 0, compact_clusters = 0;
  const TileJudgement scattered = judge(posts, &scattered_points, &scattered_clusters);
  // One 3 m board at the same range and height.
  const TileJudgement compact = judge({{{29.8, 6.5, 1.62}, {30.0, 9.5, 1.8}}}, &compact_points, &compact_clusters);
  const TileMismatchSettings s;
  EXPECT_LT(scattered_points, s.broken_new_structure_points);
  EXPECT_GE(scattered_clusters, s.broken_new_structure_clusters);
  EXPECT_EQ(scattered, TileJudgement::kBroken);
  EXPECT_GT(compact_points, scattered_points / 2);
  EXPECT_LT(compact_points, s.broken_new_structure_points);
  EXPECT_LT(compact_clusters, s.suspect_new_structure_clusters);
  EXPECT_NE(compact, TileJudgement::kBroken);
}

TEST(TileMismatchMonitor, MovingObjectsAreNotNewStructure) {
  // A 1 m box (a car seen end-on) moving 1 m per scan through tile (1,0):
  // its points have no map support, but no fine voxel is hit by
  // min_static_scans scans. (A long object seen from the side overlaps
  // itself for several scans: the count threshold leaves room for that.)
  Scene scene(testing::two_tile_world());
  std::vector<MismatchReport> reports;
  for (int k = 0; k < 30; ++k) {
    auto world = testing::two_tile_world();
    const double x = 22.0 + static_cast<double>(k % 15);
    world.push_back({{x, 6.0, 0.0}, {x + 1.0, 8.0, 1.6}});
    const std::vector<Eigen::Vector3f> sweep = testing::simulate_sweep(world, kSensor);
    auto update = scene.observe(sweep, kSensor, 0.05 + 0.1 * k);
    ASSERT_TRUE(update.ok());
    reports.insert(reports.end(), update->reports.begin(), update->reports.end());
  }
  std::uint64_t unsupported = 0;
  for (const auto& r : reports) {
    if (r.key != TileKey{1, 0}) continue;
    const auto detail = nlohmann::json::parse(r.detail_json);
    unsupported += detail.at("unsupported").get<std::uint64_t>();
    EXPECT_LT(detail.at("static_unsupported").get<std::uint64_t>(),
              scene.monitor->settings().suspect_new_structure_points)
        << r.detail_json;
  }
  EXPECT_GT(unsupported, 100u) << "the moving box was not seen";
  EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kOk);
}

TEST(TileMismatchMonitor, AMovingObjectAwayFromMappedSurfacesIsNotUnexplained) {
  // A box 2-3 m up in the middle of tile (1,0), clear of every mapped cell:
  // its points are unexplained (no NDT cell, no map point near). Moving 1 m
  // per scan (a passing car) none of them is static, and the tile stays ok
  // even with the sensitive thresholds; standing still (new structure the
  // map lacks) the same points condemn it.
  for (const bool moving : {true, false}) {
    Scene scene(testing::two_tile_world(), scene_settings());
    std::uint64_t unexplained = 0, static_unexplained = 0;
    for (int k = 0; k < 30; ++k) {
      auto world = testing::two_tile_world();
      const double x = moving ? 22.0 + static_cast<double>(k % 12) : 28.0;
      world.push_back({{x, 9.0, 2.0}, {x + 1.5, 11.0, 3.0}});
      const std::vector<Eigen::Vector3f> sweep = testing::simulate_sweep(world, kSensor);
      auto update = scene.observe(sweep, kSensor, 0.05 + 0.1 * k);
      ASSERT_TRUE(update.ok());
      for (const auto& r : update->reports) {
        if (r.key != TileKey{1, 0}) continue;
        const auto detail = nlohmann::json::parse(r.detail_json);
        unexplained += detail.at("unexplained").get<std::uint64_t>();
        static_unexplained += detail.at("static_unexplained").get<std::uint64_t>();
      }
    }
    EXPECT_GT(unexplained, 50u) << "the box was not seen";
    if (moving) {
      EXPECT_LT(static_unexplained, unexplained / 10) << static_unexplained << " of " << unexplained;
      EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kOk);
    } else {
      EXPECT_GT(static_unexplained, unexplained / 2) << static_unexplained << " of " << unexplained;
      EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
    }
  }
}

// The static_unsupported count of tile (1,0)'s first window in `world`.
std::uint64_t static_unsupported_in(const std::vector<WorldBox>& world) {
  Scene scene(testing::two_tile_world());
  for (const auto& r : run_windows(scene, 1, [&](int) { return world; })) {
    if (r.key == TileKey{1, 0}) return nlohmann::json::parse(r.detail_json).at("static_unsupported");
  }
  return 0;
}

TEST(TileMismatchMonitor, OverwhelmingEvidenceCondemnsInTheFirstWindow) {
  // Both hoardings of tile (1,0) missing from the map: far more unexplained
  // points than the broken threshold asks, so one window is enough (the
  // sequential test's step is the window's strength, up to condemn_evidence).
  auto world = testing::two_tile_world();
  world.push_back({{24.0, 2.0, 0.0}, {36.0, 2.3, 3.0}});
  world.push_back({{22.0, 16.0, 0.0}, {36.0, 16.3, 3.0}});
  Scene scene(testing::two_tile_world(), scene_settings());
  std::vector<double> condemned_at;
  const auto reports = run_windows(
      scene, 2, [&](int) { return world; }, &condemned_at);
  ASSERT_FALSE(reports.empty());
  const auto detail = nlohmann::json::parse(last_report_per_tile(reports).at(TileKey{1, 0}).detail_json);
  EXPECT_GE(detail.at("strength").get<double>(), scene.monitor->settings().condemn_evidence) << detail;
  // The first window closes with the first scan of the second (t = 0.55).
  ASSERT_EQ(condemned_at.size(), 1u);
  EXPECT_NEAR(condemned_at[0], 0.55, 1e-9);
  EXPECT_EQ(scene.monitor->judgement(TileKey{0, 0}), TileJudgement::kOk);
}

TEST(TileMismatchMonitor, APersistentWeakChangeIsCondemnedAPassingOneIsNot) {
  // The hoarding in front of the north wall, with thresholds set around its
  // own count so each window is suspect at about half a broken window: no
  // single window is broken, yet standing there window after window it adds
  // up (a hoarding first seen from afar); seen every other window (an
  // intact window between: a parked truck glimpsed, then gone) it never does.
  auto hoarded = testing::two_tile_world();
  hoarded.push_back({{22.0, 17.7, 0.0}, {36.0, 18.0, 2.5}});
  const std::uint64_t with = static_unsupported_in(hoarded);
  const std::uint64_t without = static_unsupported_in(testing::two_tile_world());
  ASSERT_GT(with, without + 40) << with << " vs " << without;
  TileMismatchSettings s;
  s.suspect_new_structure_points = (with + without) / 2;
  s.broken_new_structure_points = s.suspect_new_structure_points + (with - without);
  // The sequential rule on one symptom: the rings cross the board in
  // separate traces, which the cluster count alone would condemn.
  s.suspect_new_structure_clusters = 1000;
  s.broken_new_structure_clusters = 2000;
  {
    Scene scene(testing::two_tile_world(), s);
    std::vector<double> condemned_at;
    const auto reports = run_windows(
        scene, 8, [&](int) { return hoarded; }, &condemned_at);
    for (const auto& r : reports) {
      if (r.key != TileKey{1, 0}) continue;
      const auto detail = nlohmann::json::parse(r.detail_json);
      EXPECT_NE(detail.at("evidence"), "broken") << detail;
      EXPECT_GT(detail.at("strength").get<double>(), 0.3) << detail;
    }
    // ~0.5 a window: condemned at the 4th window close (t = 2.05), not before the 3rd.
    ASSERT_EQ(condemned_at.size(), 1u);
    EXPECT_GE(condemned_at[0], 1.55 - 1e-9);
    EXPECT_LE(condemned_at[0], 2.55 + 1e-9);
    EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  }
  {
    Scene scene(testing::two_tile_world(), s);
    std::vector<double> condemned_at;
    run_windows(
        scene, 16, [&](int w) { return w % 2 == 0 ? hoarded : testing::two_tile_world(); }, &condemned_at);
    EXPECT_TRUE(condemned_at.empty());
    EXPECT_LT(scene.monitor->evidence_sum(TileKey{1, 0}), s.condemn_evidence);
    EXPECT_NE(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  }
}

// A street 120 m long between two walls, a building across each end at
// 32-38 m from the sensor at the origin, and a survey map that kept only
// what lay within `crop_m` of the origin (a survey's range).
std::vector<WorldBox> long_street() {
  return {{{-59.9, -19.9, -0.2}, {59.9, 19.9, 0.0}},  // floor
          {{-30.0, 12.0, 0.0}, {30.0, 12.3, 4.0}},    // north wall
          {{-30.0, -12.3, 0.0}, {30.0, -12.0, 4.0}},  // south wall
          {{32.0, -8.0, 0.0}, {38.0, 8.0, 8.0}},      // building east
          {{-38.0, -8.0, 0.0}, {-32.0, 8.0, 8.0}}};   // building west
}
std::vector<Eigen::Vector3d> cropped_survey(const std::vector<WorldBox>& world, double crop_m) {
  std::vector<Eigen::Vector3d> map;
  for (const auto& p : testing::sample_world(world, 20.0, 3)) {
    if (p.head<2>().norm() <= crop_m) map.push_back(p);
  }
  return map;
}

TEST(TileMismatchMonitor, AMapCroppedAtItsSurveyRangeIsNotChange) {
  // The buildings lie beyond the 28 m the survey kept: the robot sees
  // them where the map has nothing. That is where the survey stopped, not
  // a change. With the coverage test off they are condemned.
  const Eigen::Isometry3d sensor = testing::pose_xyz_yaw(0.0, 0.0, 1.5, 0.0);
  for (const bool coverage : {true, false}) {
    SCOPED_TRACE(coverage ? "coverage judged" : "coverage off");
    TileMismatchSettings s;
    if (!coverage) s.coverage_bins = 0;
    Scene scene(cropped_survey(long_street(), 28.0), s);
    std::vector<TileKey> became_broken;
    const auto reports = scene.run(long_street(), sensor, 3.0, &became_broken);
    std::uint64_t uncovered = 0;
    for (const auto& r : reports)
      uncovered += nlohmann::json::parse(r.detail_json).at("uncovered").get<std::uint64_t>();
    if (coverage) {
      EXPECT_TRUE(became_broken.empty()) << became_broken.size() << " tiles condemned, first " << became_broken[0];
      EXPECT_GT(uncovered, 100u);
    } else {
      EXPECT_FALSE(became_broken.empty());
    }
  }
}

TEST(TileMismatchMonitor, AHoleInsideTheMapIsJudgedWhereTheMapGoesOnBeyondIt) {
  // The same cropped map with a stretch of the north wall (x 4..16) and
  // the floor in front of it missing: the map goes on beyond the hole in
  // other sectors, and the hole lies well inside the horizon. Condemned.
  std::vector<Eigen::Vector3d> map;
  for (const auto& p : cropped_survey(long_street(), 28.0)) {
    if (!(p.x() > 4.0 && p.x() < 16.0 && p.y() > 6.0)) map.push_back(p);
  }
  Scene scene(std::move(map), TileMismatchSettings{});
  std::vector<TileKey> became_broken;
  scene.run(long_street(), testing::pose_xyz_yaw(0.0, 0.0, 1.5, 0.0), 3.0, &became_broken);
  EXPECT_NE(std::find(became_broken.begin(), became_broken.end(), TileKey{0, 0}), became_broken.end());
}

TEST(TileMismatchMonitor, AHoleIsJudgedOnlyWhereTheSurveyCouldHaveSeenIt) {
  // The hole of the test above, with the survey's viewpoints known. Driven
  // along the street, the survey had the hole's place in view: a hole in
  // the map, condemned. Driven behind the south wall, it never saw that
  // stretch of wall and street: the map's lack of points there is no
  // evidence, and nothing is condemned. The map is sampled at a survey's
  // density (a point every 0.1 m): a line through a sparser surface passes
  // between its points, and the survey counts as having seen through it.
  std::vector<Eigen::Vector3d> map;
  for (const auto& p : testing::sample_world(long_street(), 100.0, 3)) {
    if (p.head<2>().norm() <= 28.0 && !(p.x() > 4.0 && p.x() < 16.0 && p.y() > 6.0)) map.push_back(p);
  }
  for (const double survey_y : {0.0, -16.0}) {
    SCOPED_TRACE(survey_y == 0.0 ? "surveyed along the street" : "surveyed behind the wall");
    std::vector<SurveyViewpoint> path;
    for (double x = -28.0; x <= 28.0; x += 1.0) path.push_back({{x, survey_y, 1.9}, 28.0});
    TileMismatchSettings s;
    auto viewpoints = SurveyViewpoints::create(std::move(path));
    ASSERT_TRUE(viewpoints.ok());
    s.survey_viewpoints = std::make_shared<const SurveyViewpoints>(std::move(viewpoints).value());
    Scene scene(map, s);
    std::vector<TileKey> became_broken;
    const auto reports = scene.run(long_street(), testing::pose_xyz_yaw(0.0, 0.0, 1.5, 0.0), 3.0, &became_broken);
    std::uint64_t hidden = 0;
    for (const auto& r : reports)
      hidden += nlohmann::json::parse(r.detail_json).at("hidden_from_survey").get<std::uint64_t>();
    const bool condemned = std::find(became_broken.begin(), became_broken.end(), TileKey{0, 0}) != became_broken.end();
    if (survey_y == 0.0) {
      EXPECT_TRUE(condemned);
    } else {
      EXPECT_FALSE(condemned);
      EXPECT_GT(hidden, 100u);
    }
  }
}

TEST(TileMismatchMonitor, RemovedMapPointsAreJudgedByTheShareOfNewPoints) {
  // The survey lost every point of x in [21, 40) (sim800c's corrupt_removed:
  // floor, pillar and wall). With the unexplained and new-structure cues
  // switched off, the share of the window's points that are static and
  // unsupported alone condemns tile (1,0) within two windows; the intact
  // tile (0,0) keeps a share near zero.
  std::vector<Eigen::Vector3d> survey = testing::sample_world(testing::two_tile_world(), 40.0, 3);
  survey.erase(std::remove_if(survey.begin(), survey.end(), [](const Eigen::Vector3d& p) { return p.x() >= 21.0; }),
               survey.end());
  TileMismatchSettings s;
  s.suspect_unexplained = s.broken_unexplained = 1.0;
  s.suspect_new_structure_points = s.broken_new_structure_points = 1000000;
  Scene scene(survey, s);
  std::vector<double> condemned_at;
  const auto reports = run_windows(
      scene, 2, [](int) { return testing::two_tile_world(); }, &condemned_at);
  const auto last = last_report_per_tile(reports);
  ASSERT_TRUE(last.count(TileKey{1, 0}) && last.count(TileKey{0, 0}));
  auto share = [](const MismatchReport& r) {
    const auto detail = nlohmann::json::parse(r.detail_json);
    return detail.at("static_unsupported").get<double>() / detail.at("points").get<double>();
  };
  EXPECT_GE(share(last.at(TileKey{1, 0})), s.broken_static_unsupported_ratio) << last.at(TileKey{1, 0}).detail_json;
  EXPECT_LT(share(last.at(TileKey{0, 0})), 0.05) << last.at(TileKey{0, 0}).detail_json;
  // Two broken windows (strength ~2 each) at the latest: when the second closes (t = 1.05).
  ASSERT_EQ(condemned_at.size(), 1u);
  EXPECT_LE(condemned_at[0], 1.05 + 1e-9);
  EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  EXPECT_EQ(scene.monitor->judgement(TileKey{0, 0}), TileJudgement::kOk);
}

TEST(TileMismatchMonitor, AMapThatFitsOnceMovedAlongTheHeadingIsAPoseErrorNotABrokenMap) {
  // The robot is 1.6 m further along its heading than the filter believes,
  // and the filter is confident (sim800c2 at 585 s, a uniform street with
  // every tile in view condemned: NDT agrees with its own prediction, so
  // the pose gate cannot see it). The walls across the heading are then
  // 1.6 m off their cells and the intact map looks broken; moved back
  // along the heading the points fit. With the shift test on, no tile is
  // condemned; with it off, the intact map is.
  const Eigen::Isometry3d truth = kSensor * Eigen::Translation3d(1.6, 0.0, 0.0);
  const std::vector<Eigen::Vector3f> sweep = testing::simulate_sweep(testing::two_tile_world(), truth);
  for (const bool shift_test : {true, false}) {
    TileMismatchSettings s;
    // This scene's tiles are mostly floor, which fits whatever the error
    // along the heading: 19-35 % of the points misfit, where a street
    // tile seen from 1.6 m off has 70-100 %.
    s.shift_test_min_misfit_share = 0.15;
    if (!shift_test) s.shift_test_min_misfits = 1000000;
    Scene scene(testing::two_tile_world(), s);
    for (double t = 0.05; t < 3.0; t += 0.1) ASSERT_TRUE(scene.observe(sweep, kSensor, t).ok());
    scene.monitor->finish();
    if (shift_test) {
      EXPECT_GT(scene.monitor->totals().windows_shift_explained, 0u);
      EXPECT_TRUE(scene.monitor->broken_tiles().empty()) << scene.monitor->broken_tiles().front();
    } else {
      EXPECT_EQ(scene.monitor->totals().windows_shift_explained, 0u);
      EXPECT_FALSE(scene.monitor->broken_tiles().empty());
    }
  }
}

// Settings under which only the per-observation test speaks: the window
// test never has enough points or rays, as for a tile seen from afar.
TileMismatchSettings observation_only() {
  TileMismatchSettings s;
  s.min_points = 1000000;
  s.min_rays = 1000000;
  return s;
}

std::vector<WorldBox> with_demolished_wall() {
  auto map_world = testing::two_tile_world();
  map_world.push_back({{30.0, 4.0, 0.0}, {30.3, 16.0, 3.5}});  // demolished since the survey
  return map_world;
}

// Scans of `world` at 10 Hz for `windows` windows keeping every
// `keep_every`-th point: the handful of returns a tile gives from afar.
// Of tile (1,0) only what lies beyond x = 30.5 m is kept.
std::vector<MismatchReport> run_sparse(Scene& scene, int windows, const std::vector<WorldBox>& world,
                                       std::size_t keep_every, std::vector<double>& condemned_at) {
  const std::vector<Eigen::Vector3f> dense = testing::simulate_sweep(world, kSensor);
  std::vector<MismatchReport> reports;
  for (int k = 0; k < 5 * windows + 1; ++k) {
    std::vector<Eigen::Vector3f> sweep;
    for (std::size_t i = static_cast<std::size_t>(k) % keep_every; i < dense.size(); i += keep_every) {
      // The part of tile (1,0) before the wall is hidden (parked cars in
      // front, say): what is seen of it lies beyond, through the wall's place.
      const Eigen::Vector3d p = kSensor * dense[i].cast<double>();
      if (p.x() >= 20.0 && p.x() < 30.5) continue;
      sweep.push_back(dense[i]);
    }
    const double t = 0.05 + 0.1 * k;
    auto update = scene.observe(sweep, kSensor, t);
    EXPECT_TRUE(update.ok());
    if (!update.ok()) break;
    reports.insert(reports.end(), update->reports.begin(), update->reports.end());
    if (!update->became_broken.empty()) condemned_at.push_back(t);
  }
  return reports;
}

TEST(TileMismatchMonitor, FewViolatingRaysFromAfarAddUpPerObservation) {
  // A demolished wall seen through a few dozen returns a window: fewer
  // violating rays than min_violating_rays, too few rays and points for
  // the window test at all. Each ray still counts, at its weight, and the
  // tile is condemned within a few windows; with the per-observation test
  // off it is never judged.
  const TileMismatchSettings s = observation_only();
  const std::size_t keep_every = 100;  // ~20 points and 4-7 violating rays a window
  {
    Scene scene(with_demolished_wall(), s);
    std::vector<double> condemned_at;
    const auto reports = run_sparse(scene, 12, testing::two_tile_world(), keep_every, condemned_at);
    ASSERT_EQ(condemned_at.size(), 1u);
    EXPECT_LE(condemned_at[0], 2.05 + 1e-9);  // by the 4th window's close
    EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
    EXPECT_NE(scene.monitor->judgement(TileKey{0, 0}), TileJudgement::kBroken);
    const auto detail = nlohmann::json::parse(last_report_per_tile(reports).at(TileKey{1, 0}).detail_json);
    EXPECT_TRUE(detail.at("condemns").get<bool>()) << detail;
    EXPECT_FALSE(detail.at("window_judged").get<bool>()) << detail;
    EXPECT_NE(detail.at("evidence"), "ok") << detail;  // the fusion must not read it as intact
    EXPECT_GT(detail.at("violating_rays").get<std::uint32_t>(), 0u) << detail;
    EXPECT_LT(detail.at("violating_rays").get<std::uint32_t>(), s.min_violating_rays) << detail;
  }
  {
    TileMismatchSettings off = s;
    off.observation_condemn_llr = 0.0;
    off.violated_place_condemn_llr = 0.0;
    Scene scene(with_demolished_wall(), off);
    std::vector<double> condemned_at;
    run_sparse(scene, 12, testing::two_tile_world(), keep_every, condemned_at);
    EXPECT_TRUE(condemned_at.empty());
    EXPECT_NE(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  }
}

TEST(TileMismatchMonitor, StrayViolationsOfAnIntactTileNeverAddUpPerObservation) {
  // An intact tile seen from afar (the same sparse returns as above) whose
  // map holds a thin post the world lost: a stray voxel that a ray or two
  // of a window cross, window after window, as on intact tiles of the
  // tuning worlds. Over a long run the statistic stays below the
  // threshold: the window's clean rays and points outweigh the stray ones.
  auto map_world = testing::two_tile_world();
  map_world.push_back({{35.0, 7.0, 0.0}, {35.3, 9.0, 3.5}});
  const std::size_t keep_every = 100;
  {
    // The stray rate, by the window test's counts of every window.
    TileMismatchSettings measure;
    measure.min_points = 1;
    measure.min_rays = 1;
    measure.ok_report_interval_s = 0.0;
    Scene scene(map_world, measure);
    std::vector<double> unused;
    std::uint64_t rays = 0, violating = 0;
    for (const auto& r : run_sparse(scene, 8, testing::two_tile_world(), keep_every, unused)) {
      if (r.key != TileKey{1, 0}) continue;
      const auto detail = nlohmann::json::parse(r.detail_json);
      rays += detail.at("rays").get<std::uint64_t>();
      violating += detail.at("violating_rays").get<std::uint64_t>();
    }
    ASSERT_GT(violating, 0u) << rays;  // the post is crossed...
    EXPECT_LT(static_cast<double>(violating), 0.1 * static_cast<double>(rays)) << violating << " of " << rays;
  }
  // The joint test alone: the violated-places test counts the post's 45
  // voxels as they are crossed one by one and condemns this 2 m post the
  // world lost (docs/results.md, session 17).
  TileMismatchSettings s = observation_only();
  s.violated_place_condemn_llr = 0.0;
  Scene scene(map_world, s);
  std::vector<double> condemned_at;
  run_sparse(scene, 120, testing::two_tile_world(), keep_every, condemned_at);
  EXPECT_TRUE(condemned_at.empty());
  EXPECT_NE(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  EXPECT_LT(scene.monitor->observation_evidence(TileKey{1, 0}), s.observation_condemn_llr);
}

// Sweeps of the two-tile world in which tile (1,0) is glimpsed: tile (0,0)'s
// points alone, plus one point on a wall the map has, plus one on a sign
// it lacks (a small box). All empty when the sweep misses the sign.
// A glimpsed window of 5 scans sees the sign in its first three.
struct SignGlimpse {
  std::vector<Eigen::Vector3f> tile_zero, wall_only, wall_and_sign;
  const std::vector<Eigen::Vector3f>& sweep(int scan, bool glimpsed) const {
    return !glimpsed ? tile_zero : scan % 5 < 3 ? wall_and_sign : wall_only;
  }
  // No ray of the scan's few ends in tile (1,0), as on the tuning world.
  static TileMismatchSettings settings() {
    TileMismatchSettings s;
    s.free_space.max_rays = 40;
    return s;
  }
};
SignGlimpse sign_glimpse() {
  auto world = testing::two_tile_world();
  world.push_back({{30.0, 8.0, 2.0}, {30.4, 8.4, 3.0}});  // a sign, say: not in the map
  std::optional<Eigen::Vector3f> on_wall, on_sign;
  SignGlimpse g;
  for (const Eigen::Vector3f& q : testing::simulate_sweep(world, kSensor)) {
    const Eigen::Vector3d p = kSensor * q.cast<double>();
    if (p.x() < 20.0) {
      g.tile_zero.push_back(q);
    } else if (p.x() >= 29.9 && p.x() <= 30.5 && p.y() >= 7.9 && p.y() <= 8.5 && p.z() > 2.2) {
      if (!on_sign) on_sign = q;
    } else if (p.z() > 0.5 && p.y() < 19.0 && !on_wall) {
      on_wall = q;  // a wall or pillar the map has
    }
  }
  if (!on_sign || !on_wall) return {};
  g.wall_only = g.tile_zero;
  g.wall_only.push_back(*on_wall);
  g.wall_and_sign = g.wall_only;
  g.wall_and_sign.push_back(*on_sign);
  return g;
}

TEST(TileMismatchMonitor, TwoGlimpsesOfAnIntactTileDoNotCondemnIt) {
  // An intact tile seen twice for one window each, 8 points a window (as a
  // tile at the edge of view is): one point a scan on the walls the map
  // has, and in three of the five scans one on a small sign the map lacks,
  // all three in one fine voxel. Three of eight points static and
  // unexplained is a high share, but of one patch of one object: it must
  // not condemn the tile (it did, adding the window cap twice).
  const SignGlimpse g = sign_glimpse();
  ASSERT_FALSE(g.wall_and_sign.empty());
  const TileMismatchSettings s = SignGlimpse::settings();
  Scene scene(testing::two_tile_world(), s);
  for (int k = 0; k < 41; ++k) {
    // Windows 1 and 5 (scans 5-9 and 25-29) glimpse tile (1,0).
    const bool glimpsed = (k >= 5 && k < 10) || (k >= 25 && k < 30);
    auto update = scene.observe(g.sweep(k, glimpsed), kSensor, 0.05 + 0.1 * k);
    ASSERT_TRUE(update.ok());
    EXPECT_TRUE(update->became_broken.empty()) << "scan " << k;
  }
  EXPECT_NE(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  EXPECT_LT(scene.monitor->observation_evidence(TileKey{1, 0}), s.observation_window_cap);
}

TEST(TileMismatchMonitor, AStrayPatchSeenWindowAfterWindowIsOnePlace) {
  // The glimpse of the test above, repeated: in six windows out of twelve
  // the robot sees the same sign the map lacks, three of eight points in
  // one fine voxel. Seen again, a place already counted is as likely
  // whether the tile is intact (a stray sign stays) or broken: the six
  // glimpses are one observation. Summed as fresh each window they passed
  // the condemnation threshold on the fifth.
  const SignGlimpse g = sign_glimpse();
  ASSERT_FALSE(g.wall_and_sign.empty());
  Scene scene(testing::two_tile_world(), SignGlimpse::settings());
  double after_first_glimpse = 0.0;
  for (int k = 0; k < 60; ++k) {
    const int window = k / 5;
    const bool glimpsed = window % 2 == 1;  // windows 1, 3, ..., 11
    auto update = scene.observe(g.sweep(k, glimpsed), kSensor, 0.05 + 0.1 * k);
    ASSERT_TRUE(update.ok());
    EXPECT_TRUE(update->became_broken.empty()) << "scan " << k;
    if (window == 2) after_first_glimpse = scene.monitor->observation_evidence(TileKey{1, 0});
  }
  EXPECT_GT(after_first_glimpse, 0.0);  // the first glimpse is evidence
  EXPECT_NE(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  // The five glimpses after it add nothing (their wall points take a little back).
  EXPECT_LE(scene.monitor->observation_evidence(TileKey{1, 0}), after_first_glimpse);
}

TEST(TileMismatchMonitor, WindowsOfADisagreeingPoseAreNotJudged) {
  // The same changed tile, once with the match half a metre from the
  // filter's prediction (a divergence: the placement of every point is in
  // doubt) and once agreeing: only the second judges and condemns it.
  auto world = testing::two_tile_world();
  world.push_back({{24.0, 2.0, 0.0}, {36.0, 2.3, 3.0}});
  const std::vector<Eigen::Vector3f> sweep = testing::simulate_sweep(world, kSensor);
  for (const double disagreement_m : {0.6, 0.05}) {
    Scene scene(testing::two_tile_world(), scene_settings());
    std::size_t reports = 0;
    for (double t = 0.05; t < 2.0; t += 0.1) {
      MismatchScan scan;
      scan.stamp_s = t;
      scan.T_map_sensor = kSensor;
      scan.points_sensor = &sweep;
      scan.target = scene.target.get();
      scan.prediction_disagreement_m = disagreement_m;
      auto update = scene.monitor->observe(scan, scene.lookup());
      ASSERT_TRUE(update.ok());
      reports += update->reports.size();
    }
    if (disagreement_m > scene.monitor->settings().max_pose_disagreement_m) {
      EXPECT_EQ(reports, 0u);
      EXPECT_EQ(scene.monitor->totals().windows_judged, 0u);
      EXPECT_GT(scene.monitor->totals().windows_unposed, 0u);
      EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kOk);
    } else {
      EXPECT_GT(reports, 0u);
      EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
    }
  }
}

TEST(TileMismatchMonitor, BrokenTileComesBackWhenSeenConsistentAgain) {
  auto world = testing::two_tile_world();
  auto changed = world;
  changed.push_back({{24.0, 2.0, 0.0}, {36.0, 2.3, 3.0}});
  changed.push_back({{22.0, 16.0, 0.0}, {36.0, 16.3, 3.0}});
  Scene scene(world, scene_settings());
  scene.run(changed, kSensor, 2.0);
  ASSERT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kBroken);
  // The hoarding was a parked truck: it left. Stamps continue after the first run.
  const std::vector<Eigen::Vector3f> sweep = testing::simulate_sweep(world, kSensor);
  std::vector<TileKey> cleared;
  // clear_after consecutive ok windows (10 s by default) bring it back.
  for (double t = 2.05; t < 2.1 + 0.5 * (scene.monitor->settings().clear_after + 2); t += 0.1) {
    MismatchScan scan;
    scan.stamp_s = t;
    scan.T_map_sensor = kSensor;
    scan.points_sensor = &sweep;
    scan.target = scene.target.get();
    auto update = scene.monitor->observe(scan, scene.lookup());
    ASSERT_TRUE(update.ok());
    cleared.insert(cleared.end(), update->became_ok.begin(), update->became_ok.end());
  }
  EXPECT_EQ(cleared, (std::vector<TileKey>{TileKey{1, 0}}));
  EXPECT_EQ(scene.monitor->judgement(TileKey{1, 0}), TileJudgement::kOk);
}

TEST(TileMismatchMonitor, ReportUidIsStableAcrossRuns) {
  EXPECT_EQ(TileMismatchMonitor::report_uid("car-7", TileKey{-3, 4}, 2, 1234), "car-7/-3,4/v2/w1234");
  auto world = testing::two_tile_world();
  world.push_back({{24.0, 2.0, 0.0}, {36.0, 2.3, 3.0}});
  Scene a(testing::two_tile_world(), scene_settings()), b(testing::two_tile_world(), scene_settings());
  const auto ra = a.run(world, kSensor, 2.0), rb = b.run(world, kSensor, 2.0);
  ASSERT_EQ(ra.size(), rb.size());
  ASSERT_FALSE(ra.empty());
  std::set<std::string> uids;
  for (std::size_t i = 0; i < ra.size(); ++i) {
    EXPECT_EQ(ra[i].report_uid, rb[i].report_uid);
    uids.insert(ra[i].report_uid);
  }
  EXPECT_EQ(uids.size(), ra.size()) << "one report per tile and window";
}

// Excluding a broken tile takes its cells out of the matching target while
// the full target (what the monitor judges against) keeps them; including
// it, or a new version, brings it back. (The pose check on this scene is
// not here yet: see the report.)
TEST(TileMismatchMonitor, BrokenTileIsExcludedFromTheMatchingTargetOnly) {
  const auto world = testing::two_tile_world();
  const auto map_points = testing::sample_world(world, 40.0, 3);
  testing::MemoryTileSource source(map_points, kTile);
  NdtVoxelSettings voxel;
  MapWindowSettings window;
  auto manager = MapTargetManager::create(source, voxel, window, Eigen::Vector3d(20.0, 10.0, 0.0));
  ASSERT_TRUE(manager.ok());
  auto& m = **manager;
  m.request(Eigen::Vector3d(18.0, 10.0, 0.0));
  m.wait_idle();
  ASSERT_EQ(m.status().resident_tiles, 2u);
  const std::size_t full_cells = m.full_target()->size();
  EXPECT_EQ(m.target()->size(), full_cells);
  EXPECT_EQ(m.tile_state(TileKey{1, 0}).presence, TileWindowState::Presence::kResident);
  EXPECT_EQ(m.tile_state(TileKey{1, 0}).version, 1);

  m.exclude_tile(TileKey{1, 0});
  EXPECT_TRUE(m.tile_state(TileKey{1, 0}).excluded);
  const std::size_t tile_cells = m.tile_state(TileKey{1, 0}).cells;
  ASSERT_GT(tile_cells, 0u);
  EXPECT_EQ(m.target()->size(), full_cells - tile_cells);
  EXPECT_EQ(m.full_target()->size(), full_cells);
  EXPECT_EQ(m.target()->origin_m(), m.full_target()->origin_m());
  // No cell of the excluded tile is left in the matching target.
  for (const VoxelKey& k : m.target()->keys()) EXPECT_LT(k.ix, 20) << k;

  m.include_tile(TileKey{1, 0});
  EXPECT_FALSE(m.tile_state(TileKey{1, 0}).excluded);
  EXPECT_EQ(m.target()->size(), full_cells);
  EXPECT_EQ(m.tile_state(TileKey{2, 0}).presence, TileWindowState::Presence::kAbsent);
  EXPECT_EQ(m.tile_state(TileKey{50, 50}).presence, TileWindowState::Presence::kUnknown);
}

}  // namespace
}  // namespace fleetmap
