// TileReportFusion (mapserver/validity_fusion.hpp): the rule fed page by page
// gives what the plain accumulator gives over the sorted reports, and holds
// only the head's counted reports, however long the tile's history.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "mapserver/validity_fusion.hpp"
#include "tests/mapserver/validity_test_reports.hpp"

namespace fleetmap {
namespace {

using testing::kDayMs;
using testing::kT0Ms;
using testing::scripted_report;

const TileHeadRef kHeadV2{2, kT0Ms - kDayMs};

// The reference: every report, sorted by judged observed time then id, into
// one accumulator.
TileFusionResult reference_fusion(std::vector<MismatchReport> reports, const TileHeadRef& head,
                                  const ValidityFusionSettings& s) {
  std::stable_sort(reports.begin(), reports.end(), [&s](const MismatchReport& a, const MismatchReport& b) {
    const std::int64_t ta = judged_observed_unix_ms(a, s), tb = judged_observed_unix_ms(b, s);
    if (ta != tb) return ta < tb;
    return a.id < b.id;
  });
  TileValidityAccumulator acc(head, s);
  for (const MismatchReport& r : reports) acc.add(r);
  return acc.result();
}

void expect_same(const TileFusionResult& want, const TileFusionResult& got) {
  EXPECT_DOUBLE_EQ(want.score, got.score);
  EXPECT_EQ(want.flagged, got.flagged);
  EXPECT_EQ(want.reports_total, got.reports_total);
  EXPECT_EQ(want.reports_counted, got.reports_counted);
  EXPECT_EQ(want.reports_other_version, got.reports_other_version);
  EXPECT_EQ(want.reports_low_quality, got.reports_low_quality);
  EXPECT_EQ(want.reports_superseded, got.reports_superseded);
  EXPECT_EQ(want.robots, got.robots);
  EXPECT_EQ(want.points, got.points);
  EXPECT_DOUBLE_EQ(want.weight, got.weight);
  EXPECT_DOUBLE_EQ(want.mean_breakage, got.mean_breakage);
  EXPECT_EQ(want.newest_observed_unix_ms, got.newest_observed_unix_ms);
  EXPECT_EQ(want.last_report_id, got.last_report_id);
  EXPECT_EQ(want.flagged_at_observed_unix_ms, got.flagged_at_observed_unix_ms);
  EXPECT_EQ(want.flagged_by_report_id, got.flagged_by_report_id);
}

// A seeded history of one tile: several robots and versions, good, bad and
// condemning windows, uploads out of observed order, a few clocks ahead.
std::vector<MismatchReport> random_history(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> robot(0, 4), version(0, 3), coin(0, 9);
  std::uniform_int_distribution<std::int64_t> jitter_ms(0, 20 * 60'000);
  std::vector<MismatchReport> out;
  for (std::size_t i = 0; i < n; ++i) {
    const std::int64_t observed = kT0Ms + jitter_ms(rng);
    MismatchReport r = scripted_report("u" + std::to_string(i), "robot-" + std::to_string(robot(rng)), observed,
                                       coin(rng) < 4, {1, 1}, version(rng));
    r.received_unix_ms = observed + (coin(rng) == 0 ? -3'600'000 : 2'000);  // some clocks an hour ahead
    if (coin(rng) == 0) r.detail_json = R"({"evidence":"broken","condemns":true})";
    if (coin(rng) == 1) r.pose_std_m = 1.0;  // low quality
    out.push_back(std::move(r));
  }
  std::shuffle(out.begin(), out.end(), rng);
  return out;
}

TEST(TileReportFusion, MatchesTheAccumulatorOverSortedReports) {
  const ValidityFusionSettings s;
  for (unsigned seed = 1; seed <= 20; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const std::vector<MismatchReport> reports = random_history(300, seed);
    TileReportFusion fusion(kHeadV2, s);
    for (const MismatchReport& r : reports) fusion.add(r);
    const TileFusionResult got = std::move(fusion).finish();
    expect_same(reference_fusion(reports, kHeadV2, s), got);
    expect_same(got, fuse_tile_reports(reports, kHeadV2, s));
  }
}

// A tile that was repaired many times has a long history of reports against
// older versions; the fusion of its head must not hold them.
TEST(TileReportFusion, HoldsOnlyTheHeadsCountedReports) {
  const ValidityFusionSettings s;
  TileReportFusion fusion(kHeadV2, s);
  const std::string big_detail(4 * 1024, ' ');
  for (int i = 0; i < 5'000; ++i) {
    MismatchReport old = scripted_report("old" + std::to_string(i), "robot-" + std::to_string(i), kT0Ms + i, true,
                                         {1, 1}, /*tile_version=*/1);
    old.detail_json = big_detail;
    fusion.add(old);
  }
  EXPECT_EQ(fusion.held_reports(), 0u);
  EXPECT_EQ(fusion.held_robots(), 0u);
  for (int i = 0; i < 50; ++i) {
    fusion.add(scripted_report("new" + std::to_string(i), "robot-" + std::to_string(i % 3), kT0Ms + i, false, {1, 1},
                               /*tile_version=*/2));
  }
  EXPECT_EQ(fusion.held_reports(), 50u);
  EXPECT_EQ(fusion.held_robots(), 3u);  // robot ids kept once each
  EXPECT_LE(TileReportFusion::kBytesPerHeldReport, 64u);
  const TileFusionResult r = std::move(fusion).finish();
  EXPECT_EQ(r.reports_total, 5'050u);
  EXPECT_EQ(r.reports_other_version, 5'000u);
  EXPECT_EQ(r.reports_counted, 50u);
  EXPECT_EQ(r.robots, 3u);
}

}  // namespace
}  // namespace fleetmap
