// Confirm or rebuild (issue 16, "the loop closes"): on a synthetic street, a
// flagged tile whose head is right is confirmed even though its rebuild is
// poor (the false flag: the gate keeps the rebuild proposed, the head is
// kept), and a head that is really broken (shifted, missing a facade, or
// holding a wall the world no longer has) is never confirmed while its
// exact rebuild passes the gate.
#include "repair/head_confirmation.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <string>

#include "mapserver/tile_grid.hpp"
#include "repair/repair_gate.hpp"
#include "repair/repair_validation.hpp"
#include "tests/repair/repair_test_scene.hpp"
#include "tests/repair/repair_test_tiles.hpp"

namespace fleetmap {
namespace {

using repair_test::SceneBox;

constexpr double kTile = 20.0;

std::string joined(const std::vector<std::string>& reasons) {
  std::string out;
  for (const std::string& r : reasons) out += r + "; ";
  return out;
}

bool names(const std::vector<std::string>& reasons, const std::string& what) {
  return std::any_of(reasons.begin(), reasons.end(),
                     [&](const std::string& r) { return r.find(what) != std::string::npos; });
}

// The street of the gate's tests: tiles (0,0), (1,0), (2,0); (1,0) flagged.
// Held-out sweeps of the world as it is, at their true poses.
struct Street {
  TileGrid grid = TileGrid::create(kTile).value();
  repair_test::MemoryTileSource source{kTile};
  std::vector<SceneBox> world = repair_test::street_in_row0();
  std::vector<Eigen::Vector3d> surface;
  const TileKey flagged{1, 0};
  std::vector<HeldOutSweep> heldout;
  Street() {
    surface = repair_test::sample_surfaces(world, 0.1, {0.0, 0.0}, {60.0, 20.0});
    for (int ix : {0, 2}) source.put(tile({ix, 0}, Eigen::Isometry3d::Identity()));
    for (double x : {24.0, 28.0, 32.0, 36.0}) {
      const Eigen::Isometry3d T = repair_test::pose_xyz_yaw(x, 10.0, 1.5, 0.1);
      HeldOutSweep h;
      h.T_map_lidar = T;
      for (const Eigen::Vector3d& p : repair_test::cast_sweep(world, T, 0.5)) h.points_lidar.push_back(p.cast<float>());
      heldout.push_back(std::move(h));
    }
  }
  TileCloud tile(TileKey k, const Eigen::Isometry3d& distortion) const {
    return repair_test::tile_from(surface, k, distortion, kTile);
  }
  TileCloud exact() const { return tile(flagged, Eigen::Isometry3d::Identity()); }
  // Judges `rebuild` with the gate and `head` with the confirmation rules.
  struct Outcome {
    GateDecision gate;
    HeadFigures head;
    HeadConfirmation confirmation;
  };
  Outcome judge(const TileCloud& head, const TileCloud& rebuild, const HeadConfirmationSettings& settings = {}) {
    source.put(head);  // what the map serves (excluded from the valid map: it is flagged)
    const std::map<TileKey, TileCloud> rebuilt{{flagged, rebuild}};
    auto v = validate_repair(rebuilt, heldout, source, grid, {flagged});
    EXPECT_TRUE(v.ok()) << v.status().to_string();
    Outcome o;
    o.gate = judge_repair(v->heldout, v->tiles.at(flagged));
    auto h = measure_head(rebuilt, flagged, head, heldout, source, grid, {flagged}, {}, settings);
    EXPECT_TRUE(h.ok()) << h.status().to_string();
    o.head = *h;
    o.confirmation = judge_head(o.head, v->tiles.at(flagged), RepairGateSettings{}, settings);
    return o;
  }
};

// A rebuild from sweeps that were off by 25 cm and a degree: the gate keeps
// it, and the head the detector flagged explains the recording better.
Eigen::Isometry3d misalignment() {
  Eigen::Isometry3d e = repair_test::pose_xyz_yaw(0.25, -0.2, 0.05, 0.0175);
  return Eigen::Translation3d(30.0, 10.0, 0.0) * e * Eigen::Translation3d(-30.0, -10.0, 0.0);
}

TEST(HeadConfirmation, ARightHeadIsConfirmedWhenItsRebuildIsWorse) {
  Street s;
  const Street::Outcome o = s.judge(s.exact(), s.tile(s.flagged, misalignment()));
  EXPECT_FALSE(o.gate.publish);
  EXPECT_TRUE(o.confirmation.confirm) << joined(o.confirmation.reasons);
  EXPECT_GT(o.head.rays, 1000u);
  EXPECT_LT(o.head.violating_fraction(), 0.02);
  EXPECT_GT(o.head.observed_fraction(), 0.5);
  EXPECT_GE(o.head.validation.completeness.views, 4u);
  EXPECT_LT(o.head.validation.seam_step_m, 0.01);
}

TEST(HeadConfirmation, AShiftedHeadIsNeverConfirmedAndItsExactRebuildPublishes) {
  Street s;
  const Street::Outcome o = s.judge(s.tile(s.flagged, misalignment()), s.exact());
  EXPECT_TRUE(o.gate.publish) << joined(o.gate.reasons);
  EXPECT_FALSE(o.confirmation.confirm);
  EXPECT_TRUE(names(o.confirmation.reasons, "head: seam step")) << joined(o.confirmation.reasons);
  EXPECT_TRUE(names(o.confirmation.reasons, "< the rebuild's")) << joined(o.confirmation.reasons);
}

TEST(HeadConfirmation, AHeadMissingAFacadeTheSweepsSawIsNotConfirmed) {
  Street s;
  TileCloud gapped = s.exact();
  gapped.points.erase(std::remove_if(gapped.points.begin(), gapped.points.end(),
                                     [](const TilePoint& p) { return p.y_m > 17.5f && p.y_m < 18.5f && p.z_m > 0.3f; }),
                      gapped.points.end());
  const Street::Outcome o = s.judge(gapped, s.exact());
  EXPECT_TRUE(o.gate.publish) << joined(o.gate.reasons);
  EXPECT_FALSE(o.confirmation.confirm);
  EXPECT_TRUE(names(o.confirmation.reasons, "no map near > the rebuild's")) << joined(o.confirmation.reasons);
}

// A wall across the street that was demolished: the sweeps' points all fit
// the head (ground and facades are where they were), only their rays show
// that the head holds something the world has not.
TEST(HeadConfirmation, AHeadTheRaysSeeThroughIsNotConfirmed) {
  Street s;
  std::vector<SceneBox> with_wall = s.world;
  with_wall.push_back({{33.0, 2.0, 0.0}, {33.4, 18.0, 4.0}});
  const TileCloud stale = repair_test::tile_from(repair_test::sample_surfaces(with_wall, 0.1, {0.0, 0.0}, {60.0, 20.0}),
                                                 s.flagged, Eigen::Isometry3d::Identity(), kTile);
  const Street::Outcome o = s.judge(stale, s.exact());
  EXPECT_TRUE(o.gate.publish) << joined(o.gate.reasons);
  EXPECT_FALSE(o.confirmation.confirm);
  EXPECT_GT(o.head.violating_fraction(), 0.1);
  EXPECT_TRUE(names(o.confirmation.reasons, "see through the head")) << joined(o.confirmation.reasons);
  // The free-space rule alone refuses it: switched off, the same head would pass.
  HeadConfirmationSettings lax;
  lax.max_violating_ray_fraction = 1.0;
  lax.max_fit_deficit = 0.01;  // both fit all but a few points: a tie goes to the rebuild
  const Street::Outcome lax_outcome = s.judge(stale, s.exact(), lax);
  EXPECT_TRUE(lax_outcome.confirmation.confirm) << joined(lax_outcome.confirmation.reasons);
}

TEST(HeadConfirmation, TooLittleOfTheHeadSeenIsNotEnough) {
  Street s;
  s.heldout.resize(2);  // two views
  const Street::Outcome o = s.judge(s.exact(), s.tile(s.flagged, misalignment()));
  EXPECT_FALSE(o.confirmation.confirm);
  EXPECT_TRUE(names(o.confirmation.reasons, "held-out views")) << joined(o.confirmation.reasons);
  // Sweeps that reach only the tile's first 2 m (a far corner seen past an
  // obstacle): the fit there says nothing about the rest of the head.
  Street t;
  for (HeldOutSweep& h : t.heldout) {
    std::vector<Eigen::Vector3f> kept;
    for (const Eigen::Vector3f& p : h.points_lidar) {
      const Eigen::Vector3d m = h.T_map_lidar * p.cast<double>();
      if (m.x() < 22.0 || m.x() >= 40.0) kept.push_back(p);
    }
    h.points_lidar = kept;
  }
  const Street::Outcome corner = t.judge(t.exact(), t.tile(t.flagged, misalignment()));
  EXPECT_FALSE(corner.confirmation.confirm);
  EXPECT_LT(corner.head.observed_fraction(), 0.2);
  EXPECT_TRUE(names(corner.confirmation.reasons, "columns"))
      << corner.head.observed_columns << " of " << corner.head.columns << ": " << joined(corner.confirmation.reasons);
}

// A head seen from outside it (a tile beside the route): of each sweep's
// ray budget, only the rays that can cross the tile are cast, so a far tile
// gets the budget rather than its share of the sweep.
TEST(HeadConfirmation, TheRayBudgetGoesToTheTile) {
  Street s;
  s.heldout.clear();
  for (double x : {6.0, 10.0, 14.0}) {
    const Eigen::Isometry3d T = repair_test::pose_xyz_yaw(x, 10.0, 1.5, 0.1);
    HeldOutSweep h;
    h.T_map_lidar = T;
    for (const Eigen::Vector3d& p : repair_test::cast_sweep(s.world, T, 0.5)) h.points_lidar.push_back(p.cast<float>());
    s.heldout.push_back(std::move(h));
  }
  HeadConfirmationSettings budget;
  budget.free_space = HeadConfirmationSettings::detector_rays(300);
  const Street::Outcome o = s.judge(s.exact(), s.exact(), budget);
  // Rays over the tile's ground cross none of its occupied voxels and are not
  // counted; with the budget spread over the whole sweep about 60 were.
  EXPECT_GT(o.head.rays, 300u) << o.head.rays << " rays of a budget of 900";
}

TEST(HeadConfirmation, RefusesBadInput) {
  Street s;
  const std::map<TileKey, TileCloud> rebuilt{{s.flagged, s.exact()}};
  TileCloud empty;
  empty.key = s.flagged;
  EXPECT_EQ(measure_head(rebuilt, s.flagged, empty, s.heldout, s.source, s.grid, {s.flagged}, {}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(measure_head(rebuilt, {5, 5}, s.exact(), s.heldout, s.source, s.grid, {s.flagged}, {}).status().code(),
            StatusCode::kInvalidArgument);
  HeadConfirmationSettings bad;
  bad.coverage_column_m = 0.0;
  EXPECT_EQ(bad.validate().code(), StatusCode::kInvalidArgument);
  HeadConfirmationSettings off;
  off.enabled = false;
  EXPECT_FALSE(judge_head(HeadFigures{}, TileValidation{}, RepairGateSettings{}, off).confirm);
}

}  // namespace
}  // namespace fleetmap
