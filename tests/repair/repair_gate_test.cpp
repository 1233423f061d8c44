// The replay gate and the commit path, end to end on a synthetic street:
// a tile rebuilt from well-aligned sweeps passes validation and is
// published; one rebuilt from misaligned sweeps fails (seam step, held-out
// fit) and stays proposed; a commit on a stale head is refused, and retried
// on the new head when allowed.
#include "repair/repair_gate.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>

#include "mapserver/tile_grid.hpp"
#include "mapserver/tile_source.hpp"
#include "repair/repair_commit.hpp"
#include "repair/repair_validation.hpp"
#include "storage/open_store.hpp"
#include "storage/tile_codec.hpp"
#include "tests/repair/repair_test_scene.hpp"
#include "tests/repair/repair_test_tiles.hpp"

namespace fleetmap {
namespace {

using repair_test::SceneBox;

constexpr double kTile = 20.0;

std::vector<SceneBox> scene() { return repair_test::street_in_row0(); }

TileCloud tile_from(const std::vector<Eigen::Vector3d>& pts_map, TileKey key, const Eigen::Isometry3d& distortion) {
  return repair_test::tile_from(pts_map, key, distortion, kTile);
}

struct Fixture {
  TileGrid grid = TileGrid::create(kTile).value();
  repair_test::MemoryTileSource source{kTile};
  std::vector<Eigen::Vector3d> surface;
  const TileKey broken{1, 0};
  Fixture() {
    surface = repair_test::sample_surfaces(scene(), 0.1, {0.0, 0.0}, {60.0, 20.0});
    for (int ix : {0, 1, 2}) source.put(tile_from(surface, {ix, 0}, Eigen::Isometry3d::Identity()));
  }
  // A rebuild whose sweeps were all off by `error` (graph poses and tile alike).
  Result<RepairValidation> validate(const Eigen::Isometry3d& error, std::map<TileKey, TileCloud>& rebuilt) {
    rebuilt.clear();
    rebuilt[broken] = tile_from(surface, broken, error);
    std::vector<HeldOutSweep> heldout;
    for (double x : {24.0, 28.0, 32.0, 36.0}) {
      const Eigen::Isometry3d T = repair_test::pose_xyz_yaw(x, 10.0, 1.5, 0.1);
      HeldOutSweep h;
      h.T_map_lidar = error * T;
      for (const Eigen::Vector3d& p : repair_test::cast_sweep(scene(), T, 0.5))
        h.points_lidar.push_back(p.cast<float>());
      heldout.push_back(std::move(h));
    }
    return validate_repair(rebuilt, heldout, source, grid, {broken});
  }
};

TEST(RepairGate, PublishesAGoodRebuildAndRejectsAMisalignedOne) {
  Fixture f;
  std::map<TileKey, TileCloud> rebuilt;
  auto good = f.validate(Eigen::Isometry3d::Identity(), rebuilt);
  ASSERT_TRUE(good.ok()) << good.status().to_string();
  const TileValidation& gv = good->tiles.at(f.broken);
  const GateDecision g = judge_repair(good->heldout, gv);
  EXPECT_TRUE(g.publish) << (g.reasons.empty() ? "" : g.reasons.front());
  EXPECT_LT(good->heldout.median_residual_m, 0.03);
  EXPECT_LT(gv.seam_step_m, 0.01);
  EXPECT_EQ(gv.seams.size(), 2u);  // (0,0) and (2,0)

  // Sweeps misaligned by 25 cm and 1 degree (a LOAM stretch without anchors).
  Eigen::Isometry3d error = repair_test::pose_xyz_yaw(0.25, -0.2, 0.05, 0.0175);
  error = Eigen::Translation3d(30.0, 10.0, 0.0) * error * Eigen::Translation3d(-30.0, -10.0, 0.0);
  auto bad = f.validate(error, rebuilt);
  ASSERT_TRUE(bad.ok()) << bad.status().to_string();
  const TileValidation& bv = bad->tiles.at(f.broken);
  const GateDecision b = judge_repair(bad->heldout, bv);
  EXPECT_FALSE(b.publish);
  EXPECT_GT(bv.seam_step_m, 0.05);
  EXPECT_FALSE(b.reasons.empty());
}

// Surfaces that end at a tile edge (a block whose end face lies on the edge)
// must not count as a step between two identical maps: each point is compared
// only with a surface across the edge that faces the same way.
TEST(RepairSeam, IdenticalMapsShowNoStepWhereASurfaceEndsAtTheEdge) {
  // Ground and one block that ends on the edge x = 40 between tiles 1 and 2:
  // nothing vertical continues across, so every wall point near the edge has
  // only the block's end face (in tile 2) within reach.
  const std::vector<SceneBox> s = {{{-5.0, -2.0, -1.0}, {65.0, 22.0, 0.0}}, {{32.0, 11.0, 0.0}, {40.0, 13.0, 2.0}}};
  const auto surface = repair_test::sample_surfaces(s, 0.1, {0.0, 0.0}, {60.0, 20.0});
  const TileGrid grid = TileGrid::create(kTile).value();
  const TileCloud left = tile_from(surface, {1, 0}, Eigen::Isometry3d::Identity());
  const TileCloud right = tile_from(surface, {2, 0}, Eigen::Isometry3d::Identity());
  const SeamFigures same = measure_seam(left, right, grid, RepairValidationSettings{});
  EXPECT_GT(same.points, 100u);
  EXPECT_LT(same.median_abs_m, 0.01);

  // The same seam with the rebuilt side 0.15 m too high is a step.
  Eigen::Isometry3d up = Eigen::Isometry3d::Identity();
  up.translation().z() = 0.15;
  const SeamFigures raised = measure_seam(tile_from(surface, {1, 0}, up), right, grid, RepairValidationSettings{});
  EXPECT_GT(raised.points, 100u);
  EXPECT_NEAR(raised.median_abs_m, 0.15, 0.03);
}

// Facades along the edge lie on one side of it: the faces of a recess
// (tile 1's block ends 0.2 m before the edge x = 40, tile 2's starts on
// it) are two surfaces, not a step between identical maps. A rebuild that
// is off along the edge still shows on the wall that crosses it.
TEST(RepairSeam, FacadesAlongTheEdgeAreNotASeam) {
  const std::vector<SceneBox> s = {{{-5.0, -2.0, -1.0}, {65.0, 22.0, 0.0}},
                                   {{38.0, 5.0, 0.0}, {39.8, 15.0, 4.0}},
                                   {{40.0, 5.0, 0.0}, {42.0, 15.0, 4.0}},
                                   {{30.0, 18.0, 0.0}, {50.0, 18.5, 3.0}}};
  const auto surface = repair_test::sample_surfaces(s, 0.1, {0.0, 0.0}, {60.0, 20.0});
  const TileGrid grid = TileGrid::create(kTile).value();
  const TileCloud right = tile_from(surface, {2, 0}, Eigen::Isometry3d::Identity());
  const SeamFigures same =
      measure_seam(tile_from(surface, {1, 0}, Eigen::Isometry3d::Identity()), right, grid, RepairValidationSettings{});
  EXPECT_GT(same.wall_points, 100u);
  EXPECT_LT(same.median_abs_walls_m, 0.01);
  EXPECT_LT(same.median_abs_m, 0.01);
  // Judged against the face across the recess, the same maps step by 0.2 m.
  RepairValidationSettings facing;
  facing.seam_max_edge_facing_cos = 1.0;
  EXPECT_GT(
      measure_seam(tile_from(surface, {1, 0}, Eigen::Isometry3d::Identity()), right, grid, facing).median_abs_walls_m,
      0.1);

  Eigen::Isometry3d across = Eigen::Isometry3d::Identity();
  across.translation().y() = 0.1;
  const SeamFigures shifted = measure_seam(tile_from(surface, {1, 0}, across), right, grid, RepairValidationSettings{});
  EXPECT_NEAR(shifted.median_abs_walls_m, 0.1, 0.02);
}

// One ring of a lidar on a wall's face is a line of points, not a surface:
// its neighbourhood is thin in two directions, so PCA gives it a "normal"
// that may point up, and the ground across the edge then reads as a step of
// the ring's height (docs/validity.md, "Seams": one ring on a hedge beside
// the edge held back a rebuild that lay on the truth scene). Such a line is
// not measured; the same maps with ground on both sides still show no step,
// and a raised one still does.
TEST(RepairSeam, OneRingOnAWallIsNotAPlane) {
  const std::vector<SceneBox> s = {{{-5.0, -2.0, -1.0}, {65.0, 22.0, 0.0}}};
  const auto surface = repair_test::sample_surfaces(s, 0.1, {0.0, 0.0}, {60.0, 20.0});
  const TileGrid grid = TileGrid::create(kTile).value();
  const TileCloud right = tile_from(surface, {2, 0}, Eigen::Isometry3d::Identity());
  // The rebuilt tile saw the wall at x = 39.8 with one ring, 0.38 m up (its
  // returns 7 cm apart along the wall, a centimetre or two of depth noise),
  // and none of the ground near the edge.
  TileCloud ring;
  ring.key = {1, 0};
  for (int i = 0; i < 140; ++i) {
    const float x = 19.8f + (i % 3 == 0 ? 0.02f : (i % 3 == 1 ? -0.02f : 0.0f));
    ring.points.push_back({x, 5.0f + 0.07f * static_cast<float>(i), 0.38f, 0.0f});
  }
  const SeamFigures line = measure_seam(ring, right, grid, RepairValidationSettings{});
  EXPECT_EQ(line.points, 0u) << "ground " << line.ground_points << " at " << line.median_abs_ground_m << " m";

  // Ground near the edge on both sides is still measured, and a step in it found.
  const TileCloud left = tile_from(surface, {1, 0}, Eigen::Isometry3d::Identity());
  const SeamFigures same = measure_seam(left, right, grid, RepairValidationSettings{});
  EXPECT_GT(same.ground_points, 1000u);
  EXPECT_LT(same.median_abs_m, 0.01);
  Eigen::Isometry3d up = Eigen::Isometry3d::Identity();
  up.translation().z() = 0.1;
  EXPECT_NEAR(measure_seam(tile_from(surface, {1, 0}, up), right, grid, RepairValidationSettings{}).median_abs_m, 0.1,
              0.02);
}

TEST(RepairGate, RefusesATileWithoutEvidence) {
  HeldOutFigures h;
  TileValidation v;
  v.points = 5000;
  const GateDecision d = judge_repair(h, v);
  EXPECT_FALSE(d.publish);
  EXPECT_GE(d.reasons.size(), 2u);
}

// Held-out sweeps that all converged on the rebuilt map.
HeldOutFigures converged_heldout() {
  HeldOutFigures h;
  h.sweeps = 40;
  h.converged = 40;
  h.median_residual_m = 0.01;
  return h;
}

// A rebuilt tile whose own points fit the held-out sweeps; nothing else measured.
TileValidation self_consistent_tile() {
  TileValidation v;
  v.points = 5000;
  v.rebuilt_fit.points = 4000;
  v.rebuilt_fit.inliers = 3900;
  return v;
}

// A rebuild whose seams and surroundings could not be compared (no valid
// neighbour points) is left for an operator, however well it fits itself.
TEST(RepairGate, LeavesATileWithUncheckedSeamsForAnOperator) {
  const HeldOutFigures h = converged_heldout();
  TileValidation v = self_consistent_tile();
  const GateDecision d = judge_repair(h, v);
  EXPECT_FALSE(d.publish);
  ASSERT_EQ(d.reasons.size(), 2u);
  EXPECT_NE(d.reasons[0].find("fit not compared"), std::string::npos) << d.reasons[0];
  EXPECT_NE(d.reasons[1].find("seam not checked"), std::string::npos) << d.reasons[1];
}

// A tile inside a repaired area (every edge meets another rebuilt tile or
// empty ground) is judged by the area's seams with the valid map.
TEST(RepairGate, JudgesAnInteriorTileByTheSeamsOfItsArea) {
  const HeldOutFigures h = converged_heldout();
  TileValidation v = self_consistent_tile();
  v.neighbour_fit.points = 8000;
  v.neighbour_fit.inliers = 7800;
  v.region_seam_points = 3000;
  v.region_seam_step_m = 0.01;
  EXPECT_TRUE(judge_repair(h, v).publish);
  v.region_seam_step_m = 0.3;
  const GateDecision d = judge_repair(h, v);
  EXPECT_FALSE(d.publish);
  ASSERT_EQ(d.reasons.size(), 1u);
  EXPECT_NE(d.reasons[0].find("area rebuilt with the tile"), std::string::npos) << d.reasons[0];
  v.region_seam_points = 5;
  EXPECT_FALSE(judge_repair(h, v).publish);
  // Its own seams, once measurable, decide.
  v.seam_points = 500;
  v.seam_step_m = 0.02;
  EXPECT_TRUE(judge_repair(h, v).publish);
}

// Completeness (issue 16): a rebuilt tile missing a stretch of facade the
// held-out sweeps saw leaves their returns there without map near, and the
// gate does not publish it, although its points fit and its seams agree;
// a car that is somewhere else in every held-out sweep is not a gap.
TEST(RepairValidation, HeldOutReturnsWithoutMapNearAreAGap) {
  Fixture f;
  std::map<TileKey, TileCloud> rebuilt;
  auto intact = f.validate(Eigen::Isometry3d::Identity(), rebuilt);
  ASSERT_TRUE(intact.ok()) << intact.status().to_string();
  const TileCompleteness& whole = intact->tiles.at(f.broken).completeness;
  EXPECT_GT(whole.points, 500u);
  EXPECT_LT(whole.fraction(), 0.01);
  EXPECT_GE(whole.views, 4u);

  // The same tile without the facade at y = 18 (its street face).
  TileCloud gapped = rebuilt.at(f.broken);
  gapped.points.erase(std::remove_if(gapped.points.begin(), gapped.points.end(),
                                     [](const TilePoint& p) { return p.y_m > 17.5f && p.y_m < 18.5f && p.z_m > 0.3f; }),
                      gapped.points.end());
  ASSERT_LT(gapped.points.size(), rebuilt.at(f.broken).points.size());
  std::map<TileKey, TileCloud> gapped_map{{f.broken, gapped}};
  std::vector<HeldOutSweep> heldout;
  for (double x : {24.0, 28.0, 32.0, 36.0}) {
    const Eigen::Isometry3d T = repair_test::pose_xyz_yaw(x, 10.0, 1.5, 0.1);
    HeldOutSweep h;
    h.T_map_lidar = T;
    for (const Eigen::Vector3d& p : repair_test::cast_sweep(scene(), T, 0.5)) h.points_lidar.push_back(p.cast<float>());
    heldout.push_back(std::move(h));
  }
  auto v = validate_repair(gapped_map, heldout, f.source, f.grid, {f.broken});
  ASSERT_TRUE(v.ok()) << v.status().to_string();
  const TileValidation& tv = v->tiles.at(f.broken);
  EXPECT_GT(tv.completeness.fraction(), 0.05);
  EXPECT_GT(tv.completeness.worst_view_fraction, tv.completeness.fraction());
  const GateDecision d = judge_repair(v->heldout, tv);
  EXPECT_FALSE(d.publish);
  bool named = false;
  for (const std::string& r : d.reasons) named = named || r.find("no map near") != std::string::npos;
  EXPECT_TRUE(named) << "the gate did not name the gap: unsupported " << tv.completeness.fraction() << ", worst view "
                     << tv.completeness.worst_view_fraction;

  // A car in the street, 4 m further in each held-out sweep: returns the
  // fusion rightly carved, never a gap.
  heldout.clear();
  int k = 0;
  for (double x : {24.0, 28.0, 32.0, 36.0}) {
    const Eigen::Isometry3d T = repair_test::pose_xyz_yaw(x, 10.0, 1.5, 0.1);
    std::vector<SceneBox> with_car = scene();
    const double cx = 22.0 + 4.0 * k++;
    with_car.push_back({{cx, 5.0, 0.0}, {cx + 3.0, 7.0, 1.5}});
    HeldOutSweep h;
    h.T_map_lidar = T;
    for (const Eigen::Vector3d& p : repair_test::cast_sweep(with_car, T, 0.5))
      h.points_lidar.push_back(p.cast<float>());
    heldout.push_back(std::move(h));
  }
  auto with_car = validate_repair(rebuilt, heldout, f.source, f.grid, {f.broken});
  ASSERT_TRUE(with_car.ok()) << with_car.status().to_string();
  EXPECT_LT(with_car->tiles.at(f.broken).completeness.fraction(), 0.01);
}

// The completeness rules of the gate alone.
TEST(RepairGate, RefusesATileThatLeavesHeldOutReturnsUnexplained) {
  const HeldOutFigures h = converged_heldout();
  TileValidation v = self_consistent_tile();
  v.neighbour_fit.points = 8000;
  v.neighbour_fit.inliers = 7800;
  v.seam_points = 500;
  v.seam_step_m = 0.01;
  v.completeness.points = 4000;
  v.completeness.unsupported = 40;
  v.completeness.views = 30;
  v.completeness.worst_view_fraction = 0.5;  // one view alone is reported, not judged
  EXPECT_TRUE(judge_repair(h, v).publish);
  GateDecision d;
  v.completeness.unsupported = 800;
  d = judge_repair(h, v);
  EXPECT_FALSE(d.publish);
  ASSERT_EQ(d.reasons.size(), 1u);
  EXPECT_NE(d.reasons[0].find("no map near"), std::string::npos) << d.reasons[0];
}

class TempDb {
 public:
  TempDb() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "fleetmap_repair_XXXXXX").string();
    dir_ = mkdtemp(tmpl.data());
  }
  ~TempDb() { std::filesystem::remove_all(dir_); }
  std::string path() const { return dir_ + "/map.db"; }

 private:
  std::string dir_;
};

TEST(RepairCommit, ProposesPublishesAndHandlesConflicts) {
  TempDb db;
  auto opened = open_store(db.path());
  ASSERT_TRUE(opened.ok()) << opened.status().to_string();
  TileStore& store = **opened;
  MapInfo info;
  info.name = "t";
  auto map = store.create_map(info);
  ASSERT_TRUE(map.ok());
  const TileKey key{1, 0};
  TileCloud survey;
  survey.key = key;
  survey.points = {{1, 1, 1, 0}, {2, 2, 2, 0}};
  CommitRequest c;
  c.key = key;
  c.blob = encode_tile(survey).value();
  c.point_count = 2;
  c.author = "survey";
  ASSERT_TRUE(store.commit(map->id, c).ok());  // v1, published

  RepairCommitRequest r;
  r.key = key;
  r.cloud.points = {{3, 3, 3, 0}, {4, 4, 4, 0}, {5, 5, 5, 0}};
  r.based_on_version = 1;
  r.author = "operator-anna";
  r.evidence_json = R"({"seam_step_m": 0.01})";
  r.publish = true;
  auto good = commit_repair(store, map->id, r);
  ASSERT_TRUE(good.ok()) << good.status().to_string();
  ASSERT_TRUE(good->published.has_value());
  EXPECT_EQ(store.head(map->id, key)->version, 2);
  EXPECT_EQ(store.head(map->id, key)->source, VersionSource::kRepair);
  EXPECT_NE(good->proposed.evidence_json.find("seam_step_m"), std::string::npos);

  // A failed gate: proposed, the head stays.
  r.based_on_version = 2;
  r.publish = false;
  auto held = commit_repair(store, map->id, r);
  ASSERT_TRUE(held.ok());
  EXPECT_FALSE(held->published.has_value());
  EXPECT_EQ(held->proposed.state, VersionState::kProposed);
  EXPECT_EQ(store.head(map->id, key)->version, 2);

  // Stale base (the head moved to v2 since the repair read v1): refused...
  r.based_on_version = 1;
  r.publish = true;
  r.max_retries = 0;
  auto refused = commit_repair(store, map->id, r);
  EXPECT_EQ(refused.status().code(), StatusCode::kAborted);
  // ...or retried on the new head.
  r.max_retries = 1;
  auto retried = commit_repair(store, map->id, r);
  ASSERT_TRUE(retried.ok()) << retried.status().to_string();
  EXPECT_EQ(retried->conflict_retries, 1);
  ASSERT_TRUE(retried->replaced_version.has_value());
  EXPECT_EQ(*retried->replaced_version, 2);
  EXPECT_TRUE(retried->published.has_value());
  EXPECT_NE(retried->proposed.evidence_json.find("\"conflict_retries\":1"), std::string::npos);

  r.evidence_json = "[1,2]";
  EXPECT_EQ(commit_repair(store, map->id, r).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
