// Detection scoring (mapserver/validity_detection_scoring.hpp) on synthetic
// truth regions, a synthetic route and scripted reports.
#include "mapserver/validity_detection_scoring.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "tests/mapserver/validity_test_reports.hpp"

namespace fleetmap {
namespace {

using testing::scripted_report;

constexpr std::int64_t kStartMs = 1'546'300'800'000;  // the dataset's stamp 0

// An axis-aligned box as a regions.json entry.
std::string region_json(const char* kind, int id, double x0, double y0, double x1, double y1) {
  char buf[512];
  std::snprintf(buf, sizeof buf, R"({"id": %d, "kind": "%s", "corners_m": [[%f, %f], [%f, %f], [%f, %f], [%f, %f]]})",
                id, kind, x0, y0, x1, y0, x1, y1, x0, y1);
  return buf;
}

// The route: along y = 10 from x = 0 to x = 200 at 10 m/s.
std::vector<PathSample> straight_route() {
  std::vector<PathSample> path;
  for (int i = 0; i <= 200; ++i) path.push_back({i / 10.0, static_cast<double>(i), 10.0});
  return path;
}

TruthTile find(const std::vector<TruthTile>& tiles, TileKey key) {
  for (const auto& t : tiles) {
    if (t.key == key) return t;
  }
  ADD_FAILURE() << "no truth tile " << key;
  return {};
}

TEST(DetectionGeometry, ClippingAndDistancesMatchHandComputedValues) {
  const Box2d tile{0, 0, 20, 20};
  // A square rotated 45 degrees, centred on the tile corner (20, 20), half diagonal 10.
  const std::vector<Eigen::Vector2d> diamond = {{20, 10}, {30, 20}, {20, 30}, {10, 20}};
  EXPECT_NEAR(std::fabs(polygon_area(diamond)), 200.0, 1e-9);
  EXPECT_NEAR(std::fabs(polygon_area(clip_convex_to_box(diamond, tile))), 50.0, 1e-9);  // one quarter
  EXPECT_NEAR(std::fabs(polygon_area(clip_convex_to_box(diamond, {100, 100, 120, 120}))), 0.0, 1e-12);
  const std::vector<Eigen::Vector2d> inside = {{2, 2}, {5, 2}, {5, 6}, {2, 6}};
  EXPECT_NEAR(std::fabs(polygon_area(clip_convex_to_box(inside, tile))), 12.0, 1e-9);
  EXPECT_DOUBLE_EQ(distance_to_polygon({3, 3}, inside), 0.0);
  EXPECT_NEAR(distance_to_polygon({8, 6}, inside), 3.0, 1e-12);
  EXPECT_NEAR(distance_to_polygon({8, 10}, inside), 5.0, 1e-12);
}

TEST(DetectionTruth, OverlapAndSightingDecideWhatIsBroken) {
  const auto grid = TileGrid::create(20.0).value();
  const std::string regions = std::string(R"({"corruptions": [)") + region_json("corrupt_noise", 0, 40, 0, 80, 20) +
                              ", " +                                                // tiles (2,0), (3,0)
                              region_json("corrupt_removed", 1, 98, 18, 103, 23) +  // grazes 4 tiles
                              R"(], "changes": [)" + region_json("change_added", 0, 120, 200, 150, 230) +  // far away
                              ", " + region_json("change_added", 1, 161, 25, 189, 28) +  // thin wall in (8,1)
                              R"(], "moving_actors": {"cars": 0}})";
  auto parsed = parse_truth_regions(regions);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  ASSERT_EQ(parsed->size(), 4u);
  EXPECT_EQ((*parsed)[0].set, "corruptions");
  EXPECT_EQ((*parsed)[3].kind, "change_added");

  auto truth = classify_truth_tiles(*parsed, grid, straight_route(), {});
  ASSERT_TRUE(truth.ok()) << truth.status();
  const TruthTile a = find(*truth, {2, 0});
  EXPECT_EQ(a.truth, TruthClass::kBroken);
  EXPECT_NEAR(a.overlap_m2, 400.0, 1e-6);
  EXPECT_DOUBLE_EQ(a.min_distance_m, 0.0);
  ASSERT_TRUE(a.first_seen_s.has_value());
  EXPECT_NEAR(*a.first_seen_s, 1.0, 1e-9);  // 30 m before the box's edge at x = 40: at x = 10
  EXPECT_EQ(find(*truth, {3, 0}).truth, TruthClass::kBroken);
  // The 5 x 5 m box around (100, 20): 25 m^2 in all, 4 m^2 in tile (4,0) —
  // below 10% of the tile (40 m^2) and below 25% of the box (6.25 m^2).
  const TruthTile graze = find(*truth, {4, 0});
  EXPECT_EQ(graze.truth, TruthClass::kBorderline);
  EXPECT_NEAR(graze.overlap_m2, 4.0, 1e-6);
  EXPECT_EQ(find(*truth, {5, 1}).truth, TruthClass::kBroken);  // 3 x 3 = 9 m^2 >= 6.25
  // Far from the route: unseen.
  EXPECT_EQ(find(*truth, {6, 10}).truth, TruthClass::kUnseen);
  // The thin wall (28 x 3 m = 84 m^2): 57 m^2 in tile (8,1), 27 m^2 in (9,1)
  // (>= 25% of the wall, 21 m^2), so both are broken.
  EXPECT_EQ(find(*truth, {8, 1}).truth, TruthClass::kBroken);
  EXPECT_EQ(find(*truth, {9, 1}).truth, TruthClass::kBroken);

  EXPECT_FALSE(parse_truth_regions("[1, 2]").ok());
  EXPECT_FALSE(parse_truth_regions(R"({"corruptions": [{"corners_m": [[0, 0], [1, 0]]}]})").ok());
  DetectionTruthSettings bad;
  bad.min_tile_fraction = 0.0;
  EXPECT_EQ(classify_truth_tiles(*parsed, grid, straight_route(), bad).status().code(), StatusCode::kInvalidArgument);
}

// A 0-3 m high wall across x = x_m from y0_m to y1_m, sampled every 0.1 m, as voxel keys.
void add_wall_voxels(double x_m, double y0_m, double y1_m, double res, std::vector<std::uint64_t>& keys) {
  for (double y = y0_m; y < y1_m; y += 0.1) {
    for (double z = 0.0; z < 3.0; z += 0.1) keys.push_back(pack_voxel({x_m, y, z}, res));
  }
}

TEST(DetectionTruth, AnOverlapWhereMapAndWorldAgreeIsUnchanged) {
  // A removed-points box over tiles (2,0) and (3,0); the world has a wall
  // in (2,0) that the map lost, and in (3,0) there was never anything to
  // remove: both clouds are empty there, so nothing could be detected.
  const auto grid = TileGrid::create(20.0).value();
  auto parsed = parse_truth_regions(std::string(R"({"corruptions": [)") +
                                    region_json("corrupt_removed", 0, 40, 0, 80, 20) + "]}");
  ASSERT_TRUE(parsed.ok());
  const double res = 0.4;
  std::vector<std::uint64_t> map_keys, scene_keys;
  for (double x = 0.0; x < 100.0; x += 0.2) {  // the ground outside the box, in both clouds
    if (x >= 40.0 && x < 80.0) continue;
    map_keys.push_back(pack_voxel({x, 5.0, 0.0}, res));
    scene_keys.push_back(pack_voxel({x, 5.0, 0.0}, res));
  }
  add_wall_voxels(50.0, 2.0, 18.0, res, scene_keys);  // the lost wall
  const std::vector<Eigen::Vector3d> changed = changed_voxel_centres(map_keys, scene_keys, res);
  EXPECT_EQ(changed.size(), 40u * 8u);                           // 16 m x 3 m of wall in 0.4 m voxels
  for (const auto& c : changed) EXPECT_NEAR(c.x(), 50.2, 1e-9);  // voxel centres
  auto truth = classify_truth_tiles(*parsed, grid, straight_route(), {}, &changed);
  ASSERT_TRUE(truth.ok());
  const TruthTile wall = find(*truth, {2, 0});
  EXPECT_EQ(wall.truth, TruthClass::kBroken);
  EXPECT_EQ(wall.changed_voxels, std::optional<std::uint64_t>(320u));
  const TruthTile empty = find(*truth, {3, 0});
  EXPECT_EQ(empty.truth, TruthClass::kUnchanged);
  EXPECT_EQ(empty.changed_voxels, std::optional<std::uint64_t>(0u));
  // Without the clouds, area alone decides (the old rule).
  EXPECT_EQ(find(classify_truth_tiles(*parsed, grid, straight_route(), {}).value(), {3, 0}).truth, TruthClass::kBroken);
}

bool listed(const std::vector<TruthTile>& tiles, TileKey key) {
  return std::any_of(tiles.begin(), tiles.end(), [&](const TruthTile& t) { return t.key == key; });
}

TEST(DetectionTruth, DisplacedPointsOutsideTheBoxMakeTheirTileBorderline) {
  // industrial-corrupt-s177 in small: a noise box starts 0.16 m east of
  // tile (1,0) (x = 40.16), and its displaced points landed in a 1.5 m band
  // west of x = 40, in that tile's map: points the world does not have.
  const auto grid = TileGrid::create(20.0).value();
  auto parsed = parse_truth_regions(std::string(R"({"corruptions": [)") +
                                    region_json("corrupt_noise", 0, 40.16, 0, 80, 20) + "]}");
  ASSERT_TRUE(parsed.ok());
  const double res = 0.4;
  std::vector<std::uint64_t> map_keys, scene_keys;
  for (double x = 0.0; x < 100.0; x += 0.2) {  // the ground, in both clouds
    map_keys.push_back(pack_voxel({x, 5.0, 0.0}, res));
    scene_keys.push_back(pack_voxel({x, 5.0, 0.0}, res));
  }
  for (double x = 38.5; x < 40.0; x += 0.4) add_wall_voxels(x, 2.0, 18.0, res, map_keys);  // the spill
  add_wall_voxels(50.0, 2.0, 18.0, res, map_keys);                                         // displaced inside the box
  const std::vector<Eigen::Vector3d> changed = changed_voxel_centres(map_keys, scene_keys, res);

  auto truth = classify_truth_tiles(*parsed, grid, straight_route(), {}, &changed);
  ASSERT_TRUE(truth.ok()) << truth.status();
  EXPECT_EQ(find(*truth, {2, 0}).truth, TruthClass::kBroken);
  const TruthTile spill = find(*truth, {1, 0});
  EXPECT_EQ(spill.truth, TruthClass::kBorderline);
  EXPECT_DOUBLE_EQ(spill.overlap_m2, 0.0);  // the box itself misses it
  // 4 columns of 40 x 8 voxels, less the ground voxel each shares with the world.
  EXPECT_EQ(spill.changed_voxels, std::optional<std::uint64_t>(4u * (40u * 8u - 1u)));
  ASSERT_EQ(spill.regions.size(), 1u);
  EXPECT_EQ(spill.regions[0], "corruptions/0 corrupt_noise spill");
  EXPECT_FALSE(listed(*truth, {0, 0}));  // 20 m from the box: nothing spilled there
  // A flag on it is neither a hit nor a false alarm.
  TilePrediction hit, edge;
  hit.key = {2, 0};
  hit.flagged = true;
  hit.first_flag_s = 5.0;
  edge.key = {1, 0};
  edge.flagged = true;
  edge.first_flag_s = 5.0;
  const DetectionScore scored = score_detection(*truth, {hit, edge});
  EXPECT_EQ(scored.false_flags, 0u);
  ASSERT_EQ(scored.borderline_flagged.size(), 1u);
  EXPECT_EQ(scored.borderline_flagged[0].key, (TileKey{1, 0}));

  // The old rule (margin 0) calls the tile intact, and its flag false.
  DetectionTruthSettings off;
  off.spill_margin_m = 0.0;
  auto old_truth = classify_truth_tiles(*parsed, grid, straight_route(), off, &changed);
  ASSERT_TRUE(old_truth.ok());
  EXPECT_FALSE(listed(*old_truth, {1, 0}));
  EXPECT_EQ(score_detection(*old_truth, {hit, edge}).false_flags, 1u);

  // Changes farther from the box than the margin, or too few, are not its spill.
  DetectionTruthSettings near;
  near.spill_margin_m = 0.5;  // the band's 0.4 m voxels between 39.6 and 40.0 only
  const TruthTile thin = find(classify_truth_tiles(*parsed, grid, straight_route(), near, &changed).value(), {1, 0});
  EXPECT_EQ(thin.changed_voxels, std::optional<std::uint64_t>(40u * 8u - 1u));
  near.min_changed_voxels = 40u * 8u;
  EXPECT_FALSE(listed(classify_truth_tiles(*parsed, grid, straight_route(), near, &changed).value(), {1, 0}));
  // Without the clouds there is no spill to see.
  EXPECT_FALSE(listed(classify_truth_tiles(*parsed, grid, straight_route(), {}).value(), {1, 0}));

  // A tile another box breaks keeps that box's truth alone: a spill into
  // it (here at y = 20.5, north of the noise box) adds nothing to it.
  auto two =
      parse_truth_regions(std::string(R"({"corruptions": [)") + region_json("corrupt_noise", 0, 40.16, 0, 80, 20) +
                          R"(], "changes": [)" + region_json("change_added", 1, 45, 25, 55, 35) + "]}");
  ASSERT_TRUE(two.ok());
  std::vector<std::uint64_t> scene_with_wall = scene_keys, map_with_spill = map_keys;
  add_wall_voxels(50.0, 26.0, 34.0, res, scene_with_wall);  // the new wall, in (2,1)
  for (double x = 42.0; x < 58.0; x += 0.1) {
    for (double z = 0.0; z < 3.0; z += 0.1) map_with_spill.push_back(pack_voxel({x, 20.5, z}, res));
  }
  const auto changed_two = changed_voxel_centres(map_with_spill, scene_with_wall, res);
  const TruthTile walled = find(classify_truth_tiles(*two, grid, straight_route(), {}, &changed_two).value(), {2, 1});
  EXPECT_EQ(walled.truth, TruthClass::kBroken);
  EXPECT_EQ(walled.regions, std::vector<std::string>{"changes/1 change_added"});
  EXPECT_EQ(walled.changed_voxels, std::optional<std::uint64_t>(20u * 8u));  // the wall's 8 m x 3 m alone
  EXPECT_EQ(walled.overlaps.size(), 1u);

  DetectionTruthSettings bad;
  bad.spill_margin_m = -1.0;
  EXPECT_EQ(classify_truth_tiles(*parsed, grid, straight_route(), bad, &changed).status().code(),
            StatusCode::kInvalidArgument);
  bad.spill_margin_m = std::nan("");
  EXPECT_FALSE(bad.validate().ok());
}

TEST(DetectionTruth, SightingsComeFromReturnsInTheTileAndInItsDamage) {
  const auto grid = TileGrid::create(20.0).value();
  // The box covers only the east half of tile (2,0).
  auto parsed = parse_truth_regions(std::string(R"({"corruptions": [)") +
                                    region_json("corrupt_removed", 0, 50, 0, 60, 20) + "]}");
  auto truth = classify_truth_tiles(parsed.value(), grid, straight_route(), {});
  ASSERT_TRUE(truth.ok());
  DetectionTruthSettings s;
  auto returns_at = [](double x, int n) {
    return std::vector<Eigen::Vector3d>(static_cast<std::size_t>(n), Eigen::Vector3d(x, 10.0, 1.0));
  };
  const Eigen::Vector3d sensor(30.0, 10.0, 1.0);
  // 9 returns: not yet a sighting; 12 in the west half: the tile, not its damage.
  record_sightings(*truth, grid, 1.0, sensor, returns_at(45.0, 9), s);
  EXPECT_FALSE(truth->front().seen_tile_s.has_value());
  record_sightings(*truth, grid, 2.0, sensor, returns_at(45.0, 12), s);
  EXPECT_EQ(truth->front().seen_tile_s, std::optional<double>(2.0));
  EXPECT_FALSE(truth->front().seen_damage_s.has_value());
  // Returns in the damaged half, but beyond sight_range_m of the sensor: nothing.
  record_sightings(*truth, grid, 3.0, Eigen::Vector3d(-20.0, 10.0, 1.0), returns_at(55.0, 20), s);
  EXPECT_FALSE(truth->front().seen_damage_s.has_value());
  record_sightings(*truth, grid, 4.0, sensor, returns_at(55.0, 20), s);
  EXPECT_EQ(truth->front().seen_damage_s, std::optional<double>(4.0));
  EXPECT_EQ(truth->front().seen_tile_s, std::optional<double>(2.0));  // the first sighting stays
}

TEST(DetectionTruth, DamageNoScanReturnedFromIsUnsightedAndNotScored) {
  // Two broken tiles beside the route: (2,0)'s damage is sighted, (3,0)'s
  // lies inside a closed solid no ray reaches (the returns stop at its
  // faces in (2,0)). The second is taken out of recall and precision.
  const auto grid = TileGrid::create(20.0).value();
  auto parsed =
      parse_truth_regions(std::string(R"({"corruptions": [)") + region_json("corrupt_noise", 0, 40, 0, 80, 20) + "]}");
  auto truth = classify_truth_tiles(parsed.value(), grid, straight_route(), {});
  ASSERT_TRUE(truth.ok());
  ASSERT_EQ(find(*truth, {2, 0}).truth, TruthClass::kBroken);
  ASSERT_EQ(find(*truth, {3, 0}).truth, TruthClass::kBroken);
  const std::vector<Eigen::Vector3d> returns(20, Eigen::Vector3d(55.0, 10.0, 1.0));
  record_sightings(*truth, grid, 4.0, Eigen::Vector3d(30.0, 10.0, 1.0), returns, DetectionTruthSettings{});
  EXPECT_EQ(mark_unsighted_damage(*truth), 1u);
  EXPECT_EQ(find(*truth, {2, 0}).truth, TruthClass::kBroken);
  EXPECT_EQ(find(*truth, {3, 0}).truth, TruthClass::kUnsighted);
  EXPECT_STREQ(to_string(TruthClass::kUnsighted), "unsighted");
  EXPECT_EQ(mark_unsighted_damage(*truth), 0u);  // already marked

  TilePrediction missed;
  missed.key = {3, 0};
  TilePrediction hit;
  hit.key = {2, 0};
  hit.flagged = true;
  hit.first_flag_s = 5.0;
  const DetectionScore s = score_detection(*truth, {hit, missed});
  EXPECT_EQ(s.true_tiles, 1u);
  ASSERT_TRUE(s.recall.has_value());
  EXPECT_DOUBLE_EQ(*s.recall, 1.0);
  EXPECT_TRUE(s.missed.empty());
  // A flag on the unsighted tile is neither a hit nor a false alarm.
  missed.flagged = true;
  const DetectionScore f = score_detection(*truth, {hit, missed});
  EXPECT_EQ(f.false_flags, 0u);
  ASSERT_EQ(f.borderline_flagged.size(), 1u);
  EXPECT_EQ(f.borderline_flagged[0].key, (TileKey{3, 0}));
}

TEST(DetectionTruth, TheChangeIsSeenWhenEnoughReturnsLandOnTheChangedVoxels) {
  // A removed-points box over the whole of tile (2,0); the map lost a wall
  // at x = 50 (2 m long, 0-3 m high) that the world still has. Returns
  // elsewhere in the box sight the tile and its damage but not the change.
  const auto grid = TileGrid::create(20.0).value();
  auto parsed = parse_truth_regions(std::string(R"({"corruptions": [)") +
                                    region_json("corrupt_removed", 0, 40, 0, 60, 20) + "]}");
  ASSERT_TRUE(parsed.ok());
  const double res = 0.4;
  std::vector<std::uint64_t> map_keys, scene_keys;
  add_wall_voxels(50.0, 9.0, 11.0, res, scene_keys);
  const std::vector<Eigen::Vector3d> changed = changed_voxel_centres(map_keys, scene_keys, res);
  auto truth = classify_truth_tiles(*parsed, grid, straight_route(), {}, &changed);
  ASSERT_TRUE(truth.ok());
  ASSERT_EQ(truth->size(), 1u);
  EXPECT_EQ(truth->front().changed_keys.size(), changed.size());
  DetectionTruthSettings s;
  const Eigen::Vector3d sensor(30.0, 10.0, 1.0);
  // 30 returns on the floor at x = 45: tile and damage seen, the change not.
  record_sightings(*truth, grid, 1.0, sensor, std::vector<Eigen::Vector3d>(30, Eigen::Vector3d(45.0, 10.0, 0.0)), s);
  EXPECT_EQ(truth->front().seen_damage_s, std::optional<double>(1.0));
  EXPECT_FALSE(truth->front().seen_change_s.has_value());
  // Fewer than min_change_returns on the wall (a glimpse from afar): still not.
  std::vector<Eigen::Vector3d> on_wall(s.min_change_returns - 1, Eigen::Vector3d(50.1, 10.0, 1.0));
  record_sightings(*truth, grid, 2.0, sensor, on_wall, s);
  EXPECT_FALSE(truth->front().seen_change_s.has_value());
  // Enough, within a voxel of the wall (range noise): seen.
  on_wall.push_back(Eigen::Vector3d(49.75, 10.0, 1.0));
  record_sightings(*truth, grid, 3.0, sensor, on_wall, s);
  EXPECT_EQ(truth->front().seen_change_s, std::optional<double>(3.0));
  EXPECT_EQ(truth->front().seen_tile_s, std::optional<double>(1.0));

  // The score measures the flag from each sighting.
  TilePrediction p;
  p.key = {2, 0};
  p.flagged = true;
  p.first_flag_s = 4.5;
  const DetectionScore score = score_detection(*truth, {p});
  ASSERT_EQ(score.true_outcomes.size(), 1u);
  EXPECT_NEAR(score.true_outcomes[0].latency_tile_s.value(), 3.5, 1e-9);
  EXPECT_NEAR(score.true_outcomes[0].latency_change_s.value(), 1.5, 1e-9);
  EXPECT_EQ(score.latency_change.count, 1u);
}

MismatchReport stamped(const std::string& uid, TileKey key, double stamp_s, double first_seen_s, bool bad) {
  MismatchReport r = scripted_report(uid, "robot-a", kStartMs + static_cast<std::int64_t>(stamp_s * 1000), bad, key);
  r.detail_json =
      "{\"stamp_s\": " + std::to_string(stamp_s) + ", \"first_seen_s\": " + std::to_string(first_seen_s) + "}";
  return r;
}

TEST(DetectionPrediction, LatencyIsFromFirstSightToTheFlag) {
  const TileHeadRef head{1, 0};
  // Seen at 3.0 s; bad evidence at 3.5, 4.0 (flag), 4.5 s.
  std::vector<MismatchReport> reports = {stamped("c", {2, 0}, 4.5, 3.2, true), stamped("a", {2, 0}, 3.5, 3.0, true),
                                         stamped("b", {2, 0}, 4.0, 3.0, true)};
  const TilePrediction p = predict_tile({2, 0}, reports, head, {}, kStartMs);
  EXPECT_TRUE(p.flagged);
  ASSERT_TRUE(p.first_flag_s.has_value());
  EXPECT_NEAR(*p.first_flag_s, 4.0, 1e-9);
  ASSERT_TRUE(p.first_seen_report_s.has_value());
  EXPECT_NEAR(*p.first_seen_report_s, 3.0, 1e-9);

  // Without detail_json stamps the report clock and the dataset start are used.
  for (auto& r : reports) r.detail_json.clear();
  const TilePrediction q = predict_tile({2, 0}, reports, head, {}, kStartMs);
  ASSERT_TRUE(q.first_flag_s.has_value());
  EXPECT_NEAR(*q.first_flag_s, 4.0, 1e-9);
  EXPECT_FALSE(q.first_seen_report_s.has_value());

  // Good evidence only: never flagged.
  const TilePrediction g = predict_tile(
      {3, 0}, {stamped("g1", {3, 0}, 5, 4, false), stamped("g2", {3, 0}, 6, 4, false)}, head, {}, kStartMs);
  EXPECT_FALSE(g.flagged);
  EXPECT_FALSE(g.first_flag_s.has_value());
}

// The flag of the moment: fleetmap repair --flagged acts on it, so a flag
// later withdrawn is scored as well as the final state.
TEST(DetectionPrediction, EverySwitchOfTheFlagIsKept) {
  const TileHeadRef head{1, 0};
  // Bad at 3.5 and 4.0 s (flagged), then good windows until it clears, then bad again.
  std::vector<MismatchReport> reports = {stamped("a", {2, 0}, 3.5, 3.0, true), stamped("b", {2, 0}, 4.0, 3.0, true)};
  for (int i = 0; i < 12; ++i) reports.push_back(stamped("g" + std::to_string(i), {2, 0}, 5.0 + i, 3.0, false));
  for (int i = 0; i < 12; ++i) reports.push_back(stamped("r" + std::to_string(i), {2, 0}, 20.0 + i, 3.0, true));
  const TilePrediction p = predict_tile({2, 0}, reports, head, {}, kStartMs);

  // The oracle: the fusion of every prefix of the reports (in observed order), flag by flag.
  std::vector<double> on, off;
  bool was = false;
  for (std::size_t n = 1; n <= reports.size(); ++n) {
    const std::vector<MismatchReport> prefix(reports.begin(), reports.begin() + static_cast<std::ptrdiff_t>(n));
    const bool now = fuse_tile_reports(prefix, head, {}).flagged;
    const double t = static_cast<double>(reports[n - 1].observed_unix_ms - kStartMs) / 1000.0;
    if (now && !was) on.push_back(t);
    if (!now && was) off.push_back(t);
    was = now;
  }
  ASSERT_EQ(on.size(), 2u);  // the script does what it says
  ASSERT_EQ(off.size(), 1u);
  ASSERT_EQ(p.flag_on_s.size(), on.size());
  ASSERT_EQ(p.flag_off_s.size(), off.size());
  for (std::size_t i = 0; i < on.size(); ++i) EXPECT_NEAR(p.flag_on_s[i], on[i], 1e-3);
  EXPECT_NEAR(p.flag_off_s[0], off[0], 1e-3);
  EXPECT_NEAR(*p.first_flag_s, 4.0, 1e-9);
  EXPECT_TRUE(p.flagged);
  EXPECT_NEAR(flagged_seconds(p, 40.0), (off[0] - on[0]) + (40.0 - on[1]), 1e-3);
  EXPECT_NEAR(flagged_seconds(p, std::nullopt), off[0] - on[0], 1e-3);
}

TEST(DetectionScore, TransientFalseFlagsAndWithdrawnFirstFlagsAreCounted) {
  TruthTile broken;
  broken.key = {1, 0};
  broken.truth = TruthClass::kBroken;
  broken.first_seen_s = 1.0;
  broken.seen_damage_s = 2.0;
  broken.overlap_m2 = 100;
  TruthTile lost = broken;  // flagged once, withdrawn, never again: missed
  lost.key = {2, 0};
  TruthTile border = broken;
  border.key = {3, 0};
  border.truth = TruthClass::kBorderline;
  auto predicted = [](TileKey k, std::vector<double> on, std::vector<double> off) {
    TilePrediction p;
    p.key = k;
    p.flagged = on.size() > off.size();
    if (!on.empty()) p.first_flag_s = on.front();
    p.flag_on_s = std::move(on);
    p.flag_off_s = std::move(off);
    return p;
  };
  const std::vector<TilePrediction> predictions = {
      predicted({1, 0}, {3.0, 12.0}, {5.0}),          // first flag withdrawn at 5 s, the one that stays rose at 12 s
      predicted({2, 0}, {4.0}, {6.0}),                // withdrawn: missed at the end
      predicted({3, 0}, {4.0}, {30.0}),               // borderline: not scored either way
      predicted({7, 7}, {54.4}, {63.4}),              // intact, flagged 9 s (industrial-intact-s128 (-3,-3) under v8)
      predicted({8, 8}, {10.0, 20.0}, {11.0, 22.0}),  // intact, twice: 3 s
      predicted({9, 9}, {90.0}, {}),                  // intact, flagged at the end: a false flag, 10 s to the end
      predicted({6, 6}, {}, {})};                     // never flagged
  const DetectionScore s = score_detection({broken, lost, border}, predictions, 100.0);
  // The end state, as before.
  EXPECT_EQ(s.detected, 1u);
  EXPECT_EQ(s.false_flags, 1u);
  EXPECT_EQ(s.missed, (std::vector<TileKey>{{2, 0}}));
  // The flags of the moment.
  EXPECT_EQ(s.transient_false_flags, 2u);
  ASSERT_TRUE(s.transient_false_max_s.has_value());
  EXPECT_NEAR(*s.transient_false_max_s, 9.0, 1e-9);
  ASSERT_EQ(s.ever_false.size(), 3u);
  EXPECT_EQ(s.ever_false[0].key, (TileKey{7, 7}));
  EXPECT_FALSE(s.ever_false[0].flagged_at_end);
  EXPECT_NEAR(s.ever_false[0].flagged_s, 9.0, 1e-9);
  EXPECT_NEAR(s.ever_false[0].first_flag_s, 54.4, 1e-9);
  EXPECT_EQ(s.ever_false[1].flags, 2u);
  EXPECT_NEAR(s.ever_false[1].flagged_s, 3.0, 1e-9);
  EXPECT_TRUE(s.ever_false[2].flagged_at_end);
  EXPECT_NEAR(s.ever_false[2].flagged_s, 10.0, 1e-9);
  EXPECT_EQ(s.withdrawn_first_flags, 2u);
  ASSERT_EQ(s.true_outcomes.size(), 2u);
  EXPECT_TRUE(s.true_outcomes[0].first_flag_withdrawn);
  EXPECT_TRUE(s.true_outcomes[1].first_flag_withdrawn);
  EXPECT_FALSE(s.true_outcomes[1].detected);
  // Latency of the first flag (1 s after the damage was seen) and of the flag that stays (10 s).
  EXPECT_NEAR(*s.true_outcomes[0].latency_damage_s, 1.0, 1e-9);
  EXPECT_NEAR(*s.true_outcomes[0].stay_flag_s, 12.0, 1e-9);
  EXPECT_NEAR(*s.true_outcomes[0].latency_damage_stays_s, 10.0, 1e-9);
  EXPECT_EQ(s.latency_damage_stays.count, 1u);
  EXPECT_NEAR(*s.latency_damage_stays.median_s, 10.0, 1e-9);
}

TEST(DetectionScore, RecallPrecisionAndTheTileLists) {
  auto truth_tile = [](TileKey k, TruthClass c, double seen) {
    TruthTile t;
    t.key = k;
    t.truth = c;
    t.first_seen_s = seen;
    t.overlap_m2 = 100;
    return t;
  };
  const std::vector<TruthTile> truth = {
      truth_tile({1, 0}, TruthClass::kBroken, 1.0), truth_tile({2, 0}, TruthClass::kBroken, 2.0),
      truth_tile({3, 0}, TruthClass::kBroken, 3.0), truth_tile({4, 0}, TruthClass::kBorderline, 4.0)};
  auto predicted = [](TileKey k, bool flagged, std::optional<double> flag_s, std::optional<double> seen_s) {
    TilePrediction p;
    p.key = k;
    p.flagged = flagged;
    p.first_flag_s = flag_s;
    p.first_seen_report_s = seen_s;
    return p;
  };
  const std::vector<TilePrediction> predictions = {
      predicted({1, 0}, true, 2.5, 1.5),            // hit: 1.0 s after the robot saw it (1.5 s after truth)
      predicted({2, 0}, true, 5.0, std::nullopt),   // hit: latency from the truth's first sighting, 3.0 s
      predicted({3, 0}, false, std::nullopt, 2.0),  // missed
      predicted({4, 0}, true, 4.5, 4.0),            // borderline: not scored
      predicted({9, 9}, true, 9.0, 8.0),            // false flag
      predicted({8, 8}, false, std::nullopt, 8.0)};
  const DetectionScore s = score_detection(truth, predictions);
  EXPECT_EQ(s.true_tiles, 3u);
  EXPECT_EQ(s.detected, 2u);
  EXPECT_EQ(s.false_flags, 1u);
  ASSERT_TRUE(s.recall && s.precision);
  EXPECT_NEAR(*s.recall, 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(*s.precision, 2.0 / 3.0, 1e-12);
  EXPECT_EQ(s.missed, (std::vector<TileKey>{{3, 0}}));
  EXPECT_EQ(s.false_tiles, (std::vector<TileKey>{{9, 9}}));
  ASSERT_EQ(s.borderline_flagged.size(), 1u);
  EXPECT_EQ(s.borderline_flagged[0].key, (TileKey{4, 0}));
  ASSERT_EQ(s.true_outcomes.size(), 3u);
  EXPECT_NEAR(*s.true_outcomes[0].latency_s, 1.0, 1e-12);
  EXPECT_NEAR(*s.true_outcomes[0].latency_truth_s, 1.5, 1e-12);
  EXPECT_NEAR(*s.true_outcomes[1].latency_s, 3.0, 1e-12);
  EXPECT_NEAR(*s.latency_median_s, 2.0, 1e-12);
  EXPECT_NEAR(*s.latency_max_s, 3.0, 1e-12);
  EXPECT_EQ(s.latency_reported.count, 2u);
  EXPECT_NEAR(*s.latency_reported.p90_s, 3.0, 1e-12);
  // No scan sightings in these truth tiles: no tile/damage latencies.
  EXPECT_EQ(s.latency_tile.count, 0u);
  EXPECT_FALSE(s.true_outcomes[0].latency_damage_s.has_value());
  std::vector<TruthTile> sighted = truth;
  sighted[0].seen_tile_s = 0.5;
  sighted[0].seen_damage_s = 2.0;
  const DetectionScore d = score_detection(sighted, predictions);
  EXPECT_NEAR(*d.true_outcomes[0].latency_tile_s, 2.0, 1e-12);
  EXPECT_NEAR(*d.true_outcomes[0].latency_damage_s, 0.5, 1e-12);
  EXPECT_EQ(d.latency_damage.count, 1u);
  // Nearest-rank p90 of ten latencies is the ninth.
  const LatencyStats l = latency_stats({10, 1, 9, 2, 8, 3, 7, 4, 6, 5});
  EXPECT_DOUBLE_EQ(*l.p90_s, 9.0);
  EXPECT_DOUBLE_EQ(*l.median_s, 5.5);
  EXPECT_DOUBLE_EQ(*l.max_s, 10.0);

  // Nothing to find and nothing flagged: both undefined, not 0 or 1.
  const DetectionScore empty = score_detection({}, {});
  EXPECT_FALSE(empty.recall.has_value());
  EXPECT_FALSE(empty.precision.has_value());
}

}  // namespace
}  // namespace fleetmap
