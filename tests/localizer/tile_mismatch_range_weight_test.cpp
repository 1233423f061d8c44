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
  EXPECT_FALSE(w.enabled());                               // off by default
  EXPECT_DOUBLE_EQ(w.weight_at_range2(45.0 * 45.0), 1.0);  // off
  w.reference_range_m = 20.0;
  w.max_weight = 4.0;
  EXPECT_DOUBLE_EQ(w.weight_at_range2(10.0 * 10.0), 1.0);  // nearer than the reference: 1
  EXPECT_DOUBLE_EQ(w.weight_at_range2(20.0 * 20.0), 1.0);
  EXPECT_NEAR(w.weight_at_range2(30.0 * 30.0), 2.25, 1e-12);
  EXPECT_DOUBLE_EQ(w.weight_at_range2(45.0 * 45.0), 4.0);  // capped
}

TEST(NewStructureRangeWeight, BadSettingsAreRejected) {
  for (const auto& bad : {NewStructureRangeWeight{-1.0, 4.0, 4}, NewStructureRangeWeight{20.0, 0.5, 4},
                          NewStructureRangeWeight{20.0, 4.0, 0}, NewStructureRangeWeight{NAN, 4.0, 4}}) {
    TileMismatchSettings s;
    s.new_structure_range_weight = bad;
    EXPECT_EQ(s.validate().code(), StatusCode::kInvalidArgument) << bad.reference_range_m << " " << bad.max_weight;
  }
  TileMismatchSettings s;
  s.new_structure_range_weight = {20.0, 4.0, 4};
  EXPECT_TRUE(s.validate().ok());
}

// Five posts on an arc 12 m around the sensor, each as narrow as one
// azimuth step and hit by one ring: a surface seen from afar through a few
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

std::vector<WorldBox> far_posts() {
  std::vector<WorldBox> posts;
  for (int k = 0; k < 5; ++k) {
    const double a = (-40.0 + 11.2 * k) * M_PI / 180.0;
    const double x = kSensor.translation().x() + 12.0 * std::cos(a), y = kSensor.translation().y() + 12.0 * std::sin(a);
    posts.push_back({{x - 0.08, y - 0.08, 1.62}, {x + 0.08, y + 0.08, 1.8}});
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
