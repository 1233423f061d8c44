// New static structure weighted by range (TileMismatchSettings::
// new_structure_range_weight): far returns stand for more surface, when the
// new structure is scattered over several places.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <vector>

#include "localizer/new_structure_range_weight.hpp"
#include "localizer/tile_mismatch_monitor.hpp"
#include "tests/localizer/mismatch_monitor_fixture.hpp"

namespace fleetmap {
namespace {

TEST(NewStructureRangeWeight, GrowsAsTheSquareOfRangeBetweenOneAndTheCap) {
  NewStructureRangeWeight w;
  EXPECT_TRUE(w.enabled());  // on by default (20 m)
  w.reference_range_m = 0.0;
  EXPECT_DOUBLE_EQ(w.weight_at_range2(45.0 * 45.0), 1.0);  // off
  w.reference_range_m = 20.0;
  w.max_weight = 4.0;
  EXPECT_DOUBLE_EQ(w.weight_at_range2(10.0 * 10.0), 1.0);  // nearer than the reference: 1
  EXPECT_DOUBLE_EQ(w.weight_at_range2(20.0 * 20.0), 1.0);
  EXPECT_NEAR(w.weight_at_range2(30.0 * 30.0), 2.25, 1e-12);
  EXPECT_DOUBLE_EQ(w.weight_at_range2(45.0 * 45.0), 4.0);  // capped
  // Per return: a rising or level ray is weighted, a descending one not.
  const double deg = M_PI / 180.0;
  EXPECT_DOUBLE_EQ(w.weight_at_range2(45.0 * 45.0, 1.0 * deg), 4.0);
  EXPECT_DOUBLE_EQ(w.weight_at_range2(45.0 * 45.0, -1.3 * deg), 1.0);  // the demo's kerb-high top
  w.min_elevation_deg = -90.0;
  EXPECT_DOUBLE_EQ(w.weight_at_range2(45.0 * 45.0, -1.3 * deg), 4.0);  // any ray
}

// The weight stands for a surface only in several places and where the
// survey saw most of the window's unmapped returns.
TEST(NewStructureRangeWeight, AppliesOnlyWhereTheSurveySawMostOfTheUnmappedReturns) {
  const NewStructureRangeWeight w{20.0, 4.0, 4, 0.0, 0.5};
  EXPECT_TRUE(w.applies(4, 40, 10));
  EXPECT_TRUE(w.applies(4, 0, 0));     // nothing unmapped at all: nothing holds it back
  EXPECT_FALSE(w.applies(3, 40, 10));  // compact: one to three places
  EXPECT_FALSE(w.applies(4, 36, 70));  // mostly hidden from the survey (urban-corrupt-s103 (4,-4))
  EXPECT_TRUE(w.applies(4, 40, 40));   // half hidden: still weighted
  NewStructureRangeWeight off = w;
  off.reference_range_m = 0.0;
  EXPECT_FALSE(off.applies(4, 40, 10));
}

TEST(NewStructureRangeWeight, BadSettingsAreRejected) {
  for (const auto& bad :
       {NewStructureRangeWeight{-1.0, 4.0, 4}, NewStructureRangeWeight{20.0, 0.5, 4},
        NewStructureRangeWeight{20.0, 4.0, 0}, NewStructureRangeWeight{NAN, 4.0, 4},
        NewStructureRangeWeight{20.0, 4.0, 4, -91.0, 0.5}, NewStructureRangeWeight{20.0, 4.0, 4, 91.0, 0.5},
        NewStructureRangeWeight{20.0, 4.0, 4, NAN, 0.5}, NewStructureRangeWeight{20.0, 4.0, 4, 0.0, 1.5},
        NewStructureRangeWeight{20.0, 4.0, 4, 0.0, -0.1}}) {
    TileMismatchSettings s;
    s.new_structure_range_weight = bad;
    EXPECT_EQ(s.validate().code(), StatusCode::kInvalidArgument) << bad.reference_range_m << " " << bad.max_weight;
  }
  TileMismatchSettings s;
  s.new_structure_range_weight = {20.0, 4.0, 4};
  EXPECT_TRUE(s.validate().ok());
}

// Five posts on an arc 12 m around the sensor (at 1.5 m), each as narrow as
// one azimuth step and hit by one ring (+1 deg, rising): a surface seen from afar through a few
// rings, five places, about 25 new static points a window (under the
// count's suspect 50, the clusters' suspect 6). With a reference range of
// 5 m (12 m is then "far": weight 4) they are condemned; with the weight
// off, or as one compact board (one place), they are not.
struct Judged {
  TileJudgement judgement;
  std::uint64_t static_points = 0;
  std::uint32_t clusters = 0;
  double weighted = 0.0;
};
Judged judge(const std::vector<WorldBox>& extra, double reference_range_m) {
  auto world = testing::two_tile_world();
  world.insert(world.end(), extra.begin(), extra.end());
  TileMismatchSettings s;
  s.ok_report_interval_s = 0.0;
  s.new_structure_range_weight.reference_range_m = reference_range_m;
  Scene scene(testing::two_tile_world(), s);
  const auto reports = scene.run(world, kSensor, 2.5);
  Judged j{scene.monitor->judgement(TileKey{1, 0})};
  for (const auto& r : reports) {
    if (r.key != TileKey{1, 0}) continue;
    const auto detail = nlohmann::json::parse(r.detail_json);
    j.static_points = std::max(j.static_points, detail.at("static_unsupported").get<std::uint64_t>());
    j.clusters = std::max(j.clusters, detail.at("static_clusters").get<std::uint32_t>());
    j.weighted = std::max(j.weighted, detail.at("static_unsupported_weighted").get<double>());
  }
  return j;
}

// Bottom and top of the posts: the +1 deg ring meets them at 1.71 m
// (rising: a face), the -1 deg ring at 1.29 m (descending).
std::vector<WorldBox> far_posts(double bottom_m = 1.62, double top_m = 1.8) {
  std::vector<WorldBox> posts;
  for (int k = 0; k < 5; ++k) {
    const double a = (-40.0 + 11.2 * k) * M_PI / 180.0;
    const double x = kSensor.translation().x() + 12.0 * std::cos(a), y = kSensor.translation().y() + 12.0 * std::sin(a);
    posts.push_back({{x - 0.08, y - 0.08, bottom_m}, {x + 0.08, y + 0.08, top_m}});
  }
  return posts;
}

TEST(TileMismatchMonitor, FarScatteredNewStructureWeightedByRangeIsCondemned) {
  const TileMismatchSettings defaults;
  const Judged weighted = judge(far_posts(), 5.0);
  EXPECT_LT(weighted.static_points, defaults.suspect_new_structure_points);
  EXPECT_GE(weighted.clusters, defaults.new_structure_range_weight.min_clusters);
  EXPECT_LT(weighted.clusters, defaults.suspect_new_structure_clusters);
  EXPECT_GE(weighted.weighted, static_cast<double>(defaults.broken_new_structure_points));
  EXPECT_EQ(weighted.judgement, TileJudgement::kBroken);
  // The same scene with the weight off (the shipped detector): not condemned.
  const Judged plain = judge(far_posts(), 0.0);
  EXPECT_EQ(plain.static_points, weighted.static_points);
  EXPECT_DOUBLE_EQ(plain.weighted, static_cast<double>(plain.static_points));
  EXPECT_NE(plain.judgement, TileJudgement::kBroken);
}

TEST(TileMismatchMonitor, FarNewStructureOnlyDescendingRaysMeetIsNotWeightedByRange) {
  // The same five posts lowered so that only the -1 deg ring meets them
  // (1.2-1.38 m): returns of descending rays, as a ring grazing a kerb-high
  // top 45 m away (the demo's second pass). Condemned before the rule
  // (weighted as the rising ring's); not now.
  const TileMismatchSettings defaults;
  const Judged low = judge(far_posts(1.2, 1.38), 5.0);
  EXPECT_GT(low.static_points, 0u);
  EXPECT_LT(low.static_points, defaults.suspect_new_structure_points);
  EXPECT_GE(low.clusters, defaults.new_structure_range_weight.min_clusters);
  EXPECT_DOUBLE_EQ(low.weighted, static_cast<double>(low.static_points));
  EXPECT_NE(low.judgement, TileJudgement::kBroken);
}

TEST(TileMismatchMonitor, FarCompactNewObjectIsNotWeightedByRange) {
  // One 1 m board at the same range and height: one or two places, as a
  // parked thing the survey lacks; its count stays as it is.
  const TileMismatchSettings defaults;
  const Judged compact = judge({{{29.8, 8.0, 1.62}, {30.0, 9.0, 1.8}}}, 5.0);
  EXPECT_GT(compact.static_points, 0u);
  EXPECT_LT(compact.clusters, defaults.new_structure_range_weight.min_clusters);
  EXPECT_LT(compact.static_points, defaults.suspect_new_structure_points);
  EXPECT_NE(compact.judgement, TileJudgement::kBroken);
}

}  // namespace
}  // namespace fleetmap
