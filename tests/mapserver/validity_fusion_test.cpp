// The validity rule (mapserver/validity_fusion.hpp) on scripted report
// sequences: what flags a tile, what does not, and what clears it.
#include "mapserver/validity_fusion.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

#include "tests/mapserver/validity_test_reports.hpp"

namespace fleetmap {
namespace {

using testing::kDayMs;
using testing::kT0Ms;
using testing::scripted_report;

const TileHeadRef kHeadV1{1, kT0Ms - kDayMs};

TileFusionResult fuse(const std::vector<MismatchReport>& reports, TileHeadRef head = kHeadV1,
                      const ValidityFusionSettings& settings = {}) {
  return fuse_tile_reports(reports, head, settings);
}

TEST(ValidityFusion, DefaultSettingsAreValidAndBadOnesAreRefused) {
  EXPECT_TRUE(ValidityFusionSettings{}.validate().ok());
  auto bad = [](auto mutate) {
    ValidityFusionSettings s;
    mutate(s);
    return s.validate().code();
  };
  EXPECT_EQ(bad([](ValidityFusionSettings& s) { s.flag_below = 0.8; }), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad([](ValidityFusionSettings& s) { s.unflag_above = 1.0; }), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad([](ValidityFusionSettings& s) { s.half_life_s = 0.0; }), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad([](ValidityFusionSettings& s) { s.inlier.broken = s.inlier.healthy; }), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad([](ValidityFusionSettings& s) { s.free_space.strength = 1.5; }), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad([](ValidityFusionSettings& s) { s.min_reports = 0; }), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad([](ValidityFusionSettings& s) { s.prior_weight = -1.0; }), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad([](ValidityFusionSettings& s) { s.pose_std_ref_m = std::nan(""); }), StatusCode::kInvalidArgument);
}

TEST(ValidityFusion, BreakageAndQualityFollowTheDocumentedRamps) {
  const ValidityFusionSettings s;
  const auto good = assess_report(scripted_report("g", "r1", kT0Ms, false), kHeadV1, s);
  const auto bad = assess_report(scripted_report("b", "r1", kT0Ms, true), kHeadV1, s);
  EXPECT_DOUBLE_EQ(good.breakage, 0.0);
  // 1 - (1 - 0.8)(1 - 0.9)(1 - 0.9): three cues past their "broken" end.
  EXPECT_NEAR(bad.breakage, 0.998, 1e-9);
  // 1 / (1 + (0.05 / 0.25)^2) * 1000 / (1000 + 50)
  EXPECT_NEAR(bad.quality, (1.0 / 1.04) * (1000.0 / 1050.0), 1e-12);
  EXPECT_TRUE(bad.counts_for_version);

  // Halfway along the inlier ramp alone: 0.8 * 0.5.
  MismatchReport half = scripted_report("h", "r1", kT0Ms, false);
  half.inlier_ratio = 0.525;
  EXPECT_NEAR(assess_report(half, kHeadV1, s).breakage, 0.4, 1e-9);
  // A window the mismatch detector calls "suspect" (unexplained 0.18) is weak
  // evidence, however many there are: the score never drops below 0.5.
  MismatchReport suspect = scripted_report("s", "r1", kT0Ms, false);
  suspect.unexplained_ratio = 0.185;
  EXPECT_NEAR(assess_report(suspect, kHeadV1, s).breakage, 0.45, 1e-9);
  std::vector<MismatchReport> suspects;
  for (int i = 0; i < 50; ++i) {
    suspects.push_back(suspect);
    suspects.back().observed_unix_ms += i * 500;
  }
  const auto many = fuse_tile_reports(suspects, kHeadV1, s);
  EXPECT_FALSE(many.flagged);
  EXPECT_GT(many.score, 0.5);
  // Pose disagreement alone says at most its strength.
  MismatchReport drift = scripted_report("d", "r1", kT0Ms, false);
  drift.pose_disagreement_m = 5.0;
  EXPECT_NEAR(assess_report(drift, kHeadV1, s).breakage, 0.5, 1e-9);
}

TEST(ValidityFusion, OneBadPassDoesNotFlag) {
  const auto r = fuse({scripted_report("b1", "robot-a", kT0Ms, true)});
  EXPECT_FALSE(r.flagged);
  EXPECT_GT(r.score, 0.5);  // the prior alone keeps one report above the flag threshold
  EXPECT_LT(r.score, 0.6);
  EXPECT_EQ(r.reports_counted, 1u);

  // Not even a perfect-quality report (weight 1 = the prior) can do it alone.
  MismatchReport huge = scripted_report("b2", "robot-a", kT0Ms, true);
  huge.points_in_tile = 100'000'000;
  huge.pose_std_m = 0.0;
  huge.inlier_ratio = 0.0;
  huge.unexplained_ratio = 1.0;
  huge.free_space_violation_ratio = 1.0;
  ValidityFusionSettings strong;
  strong.inlier.strength = strong.unexplained.strength = strong.free_space.strength = 1.0;
  const auto alone = fuse({huge}, kHeadV1, strong);
  EXPECT_FALSE(alone.flagged);
  EXPECT_GE(alone.score, 0.5 - 1e-6);
}

TEST(ValidityFusion, ThreeConsistentBadPassesFromTwoRobotsFlag) {
  const std::vector<MismatchReport> reports = {scripted_report("a1", "robot-a", kT0Ms, true),
                                               scripted_report("b1", "robot-b", kT0Ms + 60'000, true),
                                               scripted_report("a2", "robot-a", kT0Ms + 3'600'000, true)};
  const auto r = fuse(reports);
  EXPECT_TRUE(r.flagged);
  EXPECT_LT(r.score, 0.35);
  EXPECT_EQ(r.robots, 2u);
  EXPECT_EQ(r.reports_counted, 3u);
  EXPECT_EQ(r.points, 3000u);
  EXPECT_NEAR(r.mean_breakage, 0.998, 1e-6);
  // The second report already crossed; that is when the flag went up.
  ASSERT_TRUE(r.flagged_at_observed_unix_ms.has_value());
  EXPECT_EQ(*r.flagged_at_observed_unix_ms, kT0Ms + 60'000);
  EXPECT_EQ(r.flagged_by_report_id, reports[1].id);
}

TEST(ValidityFusion, SparseBrokenWindowsFlagAtTheThird) {
  // The mismatch detector's smallest judged window: 40 points, broken evidence.
  TileValidityAccumulator acc(kHeadV1, {});
  for (int i = 0; i < 3; ++i) {
    MismatchReport r = scripted_report("w" + std::to_string(i), "robot-a", kT0Ms + i * 500, false);
    r.points_in_tile = 40;
    r.unexplained_ratio = 0.30;  // past the detector's "broken" 0.25
    acc.add(r);
    EXPECT_EQ(acc.result().flagged, i == 2) << "window " << i << ", score " << acc.result().score;
  }
  EXPECT_EQ(acc.result().flagged_at_observed_unix_ms, kT0Ms + 1000);
}

TEST(ValidityFusion, FreshGoodEvidenceUnflagsWithHysteresis) {
  std::vector<MismatchReport> reports = {scripted_report("a1", "robot-a", kT0Ms, true),
                                         scripted_report("b1", "robot-b", kT0Ms + 1000, true),
                                         scripted_report("a2", "robot-a", kT0Ms + 2000, true)};
  TileValidityAccumulator acc(kHeadV1, {});
  for (const auto& r : reports) acc.add(r);
  ASSERT_TRUE(acc.result().flagged);

  // Good passes an hour later. While the score sits inside the band
  // (0.5, 0.7] the tile stays flagged; it clears only above 0.7.
  bool saw_band_while_flagged = false;
  int good = 0;
  while (acc.result().flagged && good < 20) {
    acc.add(scripted_report("g" + std::to_string(good), good % 2 ? "robot-a" : "robot-c",
                            kT0Ms + 3'600'000 + good * 1000, false));
    ++good;
    const double s = acc.result().score;
    if (acc.result().flagged && s > 0.5 && s <= 0.7) saw_band_while_flagged = true;
  }
  EXPECT_TRUE(saw_band_while_flagged);
  EXPECT_FALSE(acc.result().flagged);
  EXPECT_GT(acc.result().score, 0.7);
  EXPECT_GE(good, 2);  // one good pass does not undo three bad ones
  EXPECT_FALSE(acc.result().flagged_at_observed_unix_ms.has_value());

  // The same band reached from below is not flagged: the flag needs < 0.5.
  TileValidityAccumulator fresh(kHeadV1, {});
  fresh.add(scripted_report("x1", "robot-a", kT0Ms, true));
  fresh.add(scripted_report("x2", "robot-a", kT0Ms + 1000, false));
  EXPECT_GT(fresh.result().score, 0.5);
  EXPECT_LE(fresh.result().score, 0.7);
  EXPECT_FALSE(fresh.result().flagged);
}

TEST(ValidityFusion, OldEvidenceDecays) {
  // Three bad passes ten days ago (five half-lives), then one good pass today.
  const std::vector<MismatchReport> old_bad = {scripted_report("a1", "robot-a", kT0Ms, true),
                                               scripted_report("b1", "robot-b", kT0Ms + 1000, true),
                                               scripted_report("a2", "robot-a", kT0Ms + 2000, true)};
  std::vector<MismatchReport> later = old_bad;
  later.push_back(scripted_report("g1", "robot-c", kT0Ms + 10 * kDayMs, false));
  const auto decayed = fuse(later);
  EXPECT_FALSE(decayed.flagged);
  EXPECT_GT(decayed.score, 0.9);
  const double q = (1.0 / 1.04) * (1000.0 / 1050.0);
  EXPECT_NEAR(decayed.weight, q * (1.0 + 3.0 / 32.0), 1e-3);

  // The same good pass on the same day as the bad ones does not clear it.
  std::vector<MismatchReport> same_day = old_bad;
  same_day.push_back(scripted_report("g1", "robot-c", kT0Ms + 3000, false));
  const auto fresh = fuse(same_day);
  EXPECT_TRUE(fresh.flagged);
  EXPECT_LT(fresh.score, 0.5);

  // Ages are relative to the tile's newest report, not the wall clock: the
  // same sequence shifted by a year scores the same.
  std::vector<MismatchReport> shifted = later;
  for (auto& r : shifted) r.observed_unix_ms += 365 * kDayMs;
  EXPECT_DOUBLE_EQ(fuse(shifted).score, decayed.score);
}

TEST(ValidityFusion, LowQualityReportsBarelyMoveTheScore) {
  std::vector<MismatchReport> lost;
  for (int i = 0; i < 5; ++i) {
    MismatchReport r = scripted_report("l" + std::to_string(i), "robot-lost", kT0Ms + i * 1000, true);
    r.pose_std_m = 2.0;  // a robot that does not know where it is
    lost.push_back(r);
  }
  const auto r = fuse(lost);
  EXPECT_FALSE(r.flagged);
  EXPECT_GT(r.score, 0.9);
  EXPECT_EQ(r.reports_low_quality, 5u);

  std::vector<MismatchReport> glimpses;
  for (int i = 0; i < 5; ++i) {
    MismatchReport g = scripted_report("p" + std::to_string(i), "robot-a", kT0Ms + i * 1000, true);
    g.points_in_tile = 2;  // a corner of the tile in view
    glimpses.push_back(g);
  }
  const auto gl = fuse(glimpses);
  EXPECT_FALSE(gl.flagged);
  EXPECT_GT(gl.score, 0.75);
  EXPECT_EQ(gl.points, 0u);  // none counted toward the minimum of evidence
}

TEST(ValidityFusion, MinimumEvidenceGatesTheFlag) {
  ValidityFusionSettings s;
  s.min_reports = 4;
  std::vector<MismatchReport> reports;
  for (int i = 0; i < 3; ++i) reports.push_back(scripted_report("b" + std::to_string(i), "robot-a", kT0Ms + i, true));
  const auto three = fuse(reports, kHeadV1, s);
  EXPECT_LT(three.score, 0.5);
  EXPECT_FALSE(three.flagged);  // score low enough, evidence not yet
  reports.push_back(scripted_report("b3", "robot-b", kT0Ms + 10, true));
  EXPECT_TRUE(fuse(reports, kHeadV1, s).flagged);

  ValidityFusionSettings points;
  points.min_points = 2500;
  EXPECT_FALSE(fuse({reports[0], reports[1]}, kHeadV1, points).flagged);  // 2000 points
  EXPECT_TRUE(fuse({reports[0], reports[1], reports[2]}, kHeadV1, points).flagged);
}

TEST(ValidityFusion, ReportsForASupersededVersionAreIgnored) {
  const TileHeadRef v2{2, kT0Ms + kDayMs};
  std::vector<MismatchReport> reports;
  for (int i = 0; i < 4; ++i) {
    reports.push_back(scripted_report("old" + std::to_string(i), i % 2 ? "robot-a" : "robot-b", kT0Ms + i, true, {1, 1},
                                      /*tile_version=*/1));
  }
  EXPECT_TRUE(fuse(reports, kHeadV1).flagged);
  const auto repaired = fuse(reports, v2);
  EXPECT_FALSE(repaired.flagged);
  EXPECT_DOUBLE_EQ(repaired.score, 1.0);
  EXPECT_EQ(repaired.reports_counted, 0u);
  EXPECT_EQ(repaired.reports_other_version, 4u);

  // Reports against a newer (proposed) version do not judge the head either.
  EXPECT_FALSE(report_is_for_head(scripted_report("p", "r", kT0Ms, true, {1, 1}, 3), v2));

  // Unknown version (0): counted only if received after the head was created.
  MismatchReport before = scripted_report("u1", "robot-a", kT0Ms, true, {1, 1}, 0);
  before.received_unix_ms = v2.created_unix_ms - 1;
  MismatchReport after = before;
  after.received_unix_ms = v2.created_unix_ms;
  EXPECT_FALSE(report_is_for_head(before, v2));
  EXPECT_TRUE(report_is_for_head(after, v2));
  EXPECT_TRUE(report_is_for_head(before, TileHeadRef{0, 0}));  // a tile not in the map
}

TEST(ValidityFusion, TheScoreDoesNotDependOnUploadOrder) {
  std::vector<MismatchReport> reports;
  for (int i = 0; i < 12; ++i) {
    reports.push_back(scripted_report("r" + std::to_string(i), i % 3 ? "robot-a" : "robot-b",
                                      kT0Ms + (i * 7919 % 13) * 3'600'000, i % 4 != 0));
  }
  const auto sorted = fuse(reports);
  std::mt19937 rng(3);
  for (int trial = 0; trial < 5; ++trial) {
    std::shuffle(reports.begin(), reports.end(), rng);
    const auto again = fuse(reports);
    EXPECT_NEAR(again.score, sorted.score, 1e-12);
    EXPECT_EQ(again.flagged, sorted.flagged);
    EXPECT_EQ(again.flagged_by_report_id, sorted.flagged_by_report_id);
    // The accumulator fed out of order ends at the same score too.
    TileValidityAccumulator acc(kHeadV1, {});
    for (const auto& r : reports) acc.add(r);
    EXPECT_NEAR(acc.result().score, sorted.score, 1e-12);
  }
}

TEST(ValidityFusion, TheDetectorsVerdictReplacesTheMapCues) {
  // Ratios that look healthy, but the robot's detector judged the window
  // broken (e.g. new static structure counted in points): the verdict decides.
  auto with_verdict = [](MismatchReport r, const char* evidence) {
    r.detail_json = std::string(R"({"stamp_s": 1.0, "evidence": ")") + evidence + R"("})";
    return r;
  };
  const ValidityFusionSettings s;
  const MismatchReport good = testing::scripted_report("v1", "r", kT0Ms, /*bad=*/false);
  EXPECT_NEAR(assess_report(with_verdict(good, "broken"), kHeadV1, s).breakage, s.verdict_broken, 0.01);
  EXPECT_NEAR(assess_report(with_verdict(good, "suspect"), kHeadV1, s).breakage, s.verdict_suspect, 0.01);
  // An ok verdict clears bad-looking ratios; an unknown word falls back to the ratios.
  const MismatchReport bad = testing::scripted_report("v2", "r", kT0Ms, /*bad=*/true);
  EXPECT_LT(assess_report(with_verdict(bad, "ok"), kHeadV1, s).breakage, 0.01);
  EXPECT_GT(assess_report(with_verdict(bad, "maybe"), kHeadV1, s).breakage, 0.9);
  ValidityFusionSettings ratios_only;
  ratios_only.use_detector_verdict = false;
  EXPECT_LT(assess_report(with_verdict(good, "broken"), kHeadV1, ratios_only).breakage, 0.05);
  // Two broken windows flag; any number of suspect ones alone do not.
  std::vector<MismatchReport> broken, suspect;
  for (int i = 0; i < 2; ++i) {
    broken.push_back(
        with_verdict(testing::scripted_report("b" + std::to_string(i), "r", kT0Ms + 500 * i, false), "broken"));
  }
  for (int i = 0; i < 40; ++i) {
    suspect.push_back(
        with_verdict(testing::scripted_report("s" + std::to_string(i), "r", kT0Ms + 500 * i, false), "suspect"));
  }
  EXPECT_FALSE(fuse({broken[0]}).flagged);
  EXPECT_TRUE(fuse(broken).flagged);
  EXPECT_FALSE(fuse(suspect).flagged);
  EXPECT_GT(fuse(suspect).score, 0.55);
  // After a verdict, a run of suspect windows keeps the tile flagged (it is
  // not shown intact); ok windows clear it.
  std::vector<MismatchReport> then_suspect = broken, then_ok = broken;
  for (int i = 0; i < 40; ++i) {
    const std::int64_t t = kT0Ms + 2000 + 500 * i;
    then_suspect.push_back(with_verdict(testing::scripted_report("ts" + std::to_string(i), "r", t, false), "suspect"));
    then_ok.push_back(with_verdict(testing::scripted_report("to" + std::to_string(i), "r", t, false), "ok"));
  }
  EXPECT_TRUE(fuse(then_suspect).flagged) << fuse(then_suspect).score;
  EXPECT_FALSE(fuse(then_ok).flagged) << fuse(then_ok).score;
}

// A robot's pass: ok windows every 5 s while it approaches, then its
// detector's broken windows every 0.5 s once the damage is in view.
std::vector<MismatchReport> approach_then_broken(const std::string& robot, std::int64_t start_ms, int ok_windows,
                                                 int broken_windows) {
  std::vector<MismatchReport> pass;
  for (int i = 0; i < ok_windows; ++i) {
    pass.push_back(testing::scripted_report(robot + "/ok" + std::to_string(i), robot, start_ms + 5000 * i, false));
  }
  for (int i = 0; i < broken_windows; ++i) {
    pass.push_back(testing::scripted_report(robot + "/b" + std::to_string(i), robot,
                                            start_ms + 5000 * ok_windows + 500 * i, true));
  }
  return pass;
}

TEST(ValidityFusion, ASuspectWindowOfACondemnedTileCountsAsBroken) {
  // v4: the detector's sequential test condemned the tile ("judgement":
  // "broken") on a run of suspect windows; the next suspect window of the
  // same tile adds to that evidence, so the verdict and one more window flag.
  auto report = [](const std::string& uid, std::int64_t t_ms, const char* evidence, const char* judgement) {
    MismatchReport r = testing::scripted_report(uid, "r", t_ms, /*bad=*/false);
    r.detail_json =
        std::string(R"({"stamp_s": 1.0, "evidence": ")") + evidence + R"(", "judgement": ")" + judgement + R"("})";
    return r;
  };
  const ValidityFusionSettings s;
  EXPECT_NEAR(assess_report(report("a", kT0Ms, "suspect", "broken"), kHeadV1, s).breakage, s.verdict_broken, 0.01);
  EXPECT_NEAR(assess_report(report("b", kT0Ms, "suspect", "suspect"), kHeadV1, s).breakage, s.verdict_suspect, 0.01);
  // An ok window stays ok evidence even on a condemned tile (it is how a tile clears).
  EXPECT_LT(assess_report(report("c", kT0Ms, "ok", "broken"), kHeadV1, s).breakage, 0.01);
  const std::vector<MismatchReport> condemned = {report("d", kT0Ms, "broken", "broken"),
                                                 report("e", kT0Ms + 500, "suspect", "broken")};
  EXPECT_TRUE(fuse(condemned).flagged);
  const std::vector<MismatchReport> only_suspect = {report("f", kT0Ms, "broken", "suspect"),
                                                    report("g", kT0Ms + 500, "suspect", "suspect")};
  EXPECT_FALSE(fuse(only_suspect).flagged);
}

TEST(ValidityFusion, TheCondemningWindowCountsAsTheEvidenceItSummed) {
  // v5: the window in which the robot's sequential test condemned the tile
  // ("condemns": true) counts as condemning_report_weight reports, so it
  // flags on its own; the same verdict without the crossing does not.
  auto report = [](const std::string& uid, std::int64_t t_ms, const char* evidence, bool condemns) {
    MismatchReport r = testing::scripted_report(uid, "r", t_ms, /*bad=*/false);
    r.detail_json = std::string(R"({"stamp_s": 1.0, "evidence": ")") + evidence +
                    R"(", "judgement": "broken", "condemns": )" + (condemns ? "true" : "false") + "}";
    return r;
  };
  const ValidityFusionSettings s;
  EXPECT_DOUBLE_EQ(assess_report(report("a", kT0Ms, "suspect", true), kHeadV1, s).reports, s.condemning_report_weight);
  EXPECT_DOUBLE_EQ(assess_report(report("b", kT0Ms, "suspect", false), kHeadV1, s).reports, 1.0);
  // An ok window never condemns, whatever it says.
  EXPECT_DOUBLE_EQ(assess_report(report("c", kT0Ms, "ok", true), kHeadV1, s).reports, 1.0);
  const auto alone = fuse({report("d", kT0Ms, "suspect", true)});
  EXPECT_TRUE(alone.flagged) << alone.score;
  EXPECT_LT(alone.score, s.flag_below);
  EXPECT_FALSE(fuse({report("e", kT0Ms, "suspect", false)}).flagged);
  // With the weight at 1 (the v4 rule) it needs the next window.
  ValidityFusionSettings v4 = s;
  v4.condemning_report_weight = 1.0;
  EXPECT_FALSE(fuse({report("f", kT0Ms, "suspect", true)}, kHeadV1, v4).flagged);
  // A lost robot's verdict still weighs little: it does not flag alone.
  MismatchReport lost = report("g", kT0Ms, "broken", true);
  lost.pose_std_m = 0.5;
  EXPECT_FALSE(fuse({lost}).flagged);
  // Ok windows after it clear the tile as they clear any flag, a few more of them.
  std::vector<MismatchReport> then_ok = {report("h", kT0Ms, "broken", true)};
  for (int i = 0; i < 12; ++i) {
    MismatchReport ok = testing::scripted_report("ok" + std::to_string(i), "r", kT0Ms + 5000 * (i + 1), false);
    ok.detail_json = R"({"stamp_s": 1.0, "evidence": "ok", "judgement": "ok"})";
    then_ok.push_back(ok);
  }
  EXPECT_FALSE(fuse(then_ok).flagged) << fuse(then_ok).score;
  ValidityFusionSettings bad = s;
  bad.condemning_report_weight = 0.5;
  EXPECT_EQ(bad.validate().code(), StatusCode::kInvalidArgument);
}

TEST(ValidityFusion, ACondemningWindowOfFewPointsFlagsAtOnce) {
  // v6: a tile condemned from afar by the robot's per-observation test (45
  // points in the window; the test crossed on its rays and points) flags
  // on that window; its points do not discount it again, nor does
  // min_points hold it. The same window without the crossing, or condemned
  // by the window test alone (whose ratios do not weigh the window's
  // size), is still discounted and held.
  auto report = [](const std::string& uid, bool condemns, bool by_observations) {
    MismatchReport r = testing::scripted_report(uid, "r", kT0Ms, /*bad=*/false);
    r.points_in_tile = 45;
    r.detail_json = std::string(R"({"stamp_s": 1.0, "evidence": "broken", "judgement": "broken", "condemns": )") +
                    (condemns ? "true" : "false") + R"(, "window_judged": true, "observations_condemn": )" +
                    (by_observations ? "true" : "false") + "}";
    return r;
  };
  const ValidityFusionSettings s;
  ASSERT_LT(45u, s.min_points);
  const ReportAssessment condemning = assess_report(report("a", true, true), kHeadV1, s);
  const ReportAssessment plain = assess_report(report("b", false, false), kHeadV1, s);
  const ReportAssessment by_windows = assess_report(report("b2", true, false), kHeadV1, s);
  EXPECT_GT(condemning.quality, 0.95);  // the pose term alone (pose std 0.05 m)
  EXPECT_NEAR(plain.quality, condemning.quality * 45.0 / (45.0 + s.points_ref), 1e-9);
  EXPECT_NEAR(by_windows.quality, plain.quality, 1e-12);
  EXPECT_DOUBLE_EQ(by_windows.reports, s.condemning_report_weight);  // v5 still holds
  const auto alone = fuse({report("c", true, true)});
  EXPECT_TRUE(alone.flagged) << alone.score;
  EXPECT_FALSE(fuse({report("d", false, false), report("e", false, false)}).flagged);
  EXPECT_FALSE(fuse({report("d2", true, false)}).flagged);
  // "observations_condemn" without the crossing ("condemns" false) is no condemnation.
  EXPECT_NEAR(assess_report(report("d3", false, true), kHeadV1, s).quality, plain.quality, 1e-12);
  // Under v6 a crossing on a window too thin for the window test was
  // discounted and held (v7 below, ACrossingOnAThinWindowFlagsAtOnce).
  MismatchReport thin = report("d4", true, true);
  thin.detail_json.replace(thin.detail_json.find(R"("window_judged": true)"), 21, R"("window_judged": false)");
  ValidityFusionSettings v6 = s;
  v6.observations_condemn_on_thin_windows = false;
  EXPECT_NEAR(assess_report(thin, kHeadV1, v6).quality, plain.quality, 1e-12);
  EXPECT_FALSE(fuse({thin}, kHeadV1, v6).flagged);
  // A lost robot's condemnation still weighs little: the pose term stays.
  MismatchReport lost = report("f", true, true);
  lost.pose_std_m = 0.5;
  EXPECT_FALSE(fuse({lost}).flagged);
}

TEST(ValidityFusion, ACrossingOnAThinWindowFlagsAtOnce) {
  // v7: campus-corrupt-s114 (2,-5) of heldout18, removed map points seen
  // from ~40 m. The robot's per-observation test crossed 8 nats on a window
  // of 17 points and no ray, too thin for the window test; thin windows are
  // reported only when the tile's state changes, so the next report was the
  // first judged window, 19 s later. The crossing weighs its data (the
  // test's log-likelihood ratios): it flags on that window.
  auto window = [](const std::string& uid, std::int64_t t_ms, std::uint64_t points, const std::string& evidence,
                   const std::string& judgement, bool condemns, bool judged) {
    MismatchReport r = scripted_report(uid, "r", t_ms, /*bad=*/false);
    r.points_in_tile = points;
    r.detail_json = R"({"stamp_s": 1.0, "evidence": ")" + evidence + R"(", "judgement": ")" + judgement +
                    R"(", "condemns": )" + (condemns ? "true" : "false") + R"(, "observations_condemn": )" +
                    (condemns ? "true" : "false") + R"(, "window_judged": )" + (judged ? "true" : "false") + "}";
    return r;
  };
  const MismatchReport crossing = window("c", kT0Ms, 17, "suspect", "broken", true, /*judged=*/false);
  ValidityFusionSettings s;  // v8: thin crossings weighed at once (v7) and decided by the next judged window
  s.observations_condemn_on_thin_windows = true;  // opt-in
  ASSERT_LT(17u, s.min_points);
  const ReportAssessment a = assess_report(crossing, kHeadV1, s);
  EXPECT_TRUE(a.condemns);
  EXPECT_GT(a.quality, 0.95);  // the pose term alone (pose std 0.05 m), not 17 / 67
  const TileFusionResult at_once = fuse({crossing}, kHeadV1, s);
  EXPECT_TRUE(at_once.flagged) << at_once.score;
  EXPECT_EQ(at_once.flagged_by_report_id, crossing.id);
  // The v6 rule waited for judged windows that were not ok, 19 s later.
  ValidityFusionSettings v6 = s;
  v6.observations_condemn_on_thin_windows = false;
  EXPECT_FALSE(fuse({crossing}, kHeadV1, v6).flagged);
  const MismatchReport judged1 = window("j1", kT0Ms + 19000, 301, "broken", "broken", false, true);
  const MismatchReport judged2 = window("j2", kT0Ms + 19500, 301, "broken", "broken", false, true);
  const TileFusionResult later = fuse({crossing, judged1, judged2}, kHeadV1, v6);
  EXPECT_TRUE(later.flagged);
  EXPECT_NE(later.flagged_by_report_id, crossing.id);
  // A thin window that does not cross, or whose crossing is the window
  // test's, is no such verdict.
  EXPECT_FALSE(assess_report(window("n", kT0Ms, 17, "suspect", "suspect", false, false), kHeadV1, s).condemns);
  // The fusion still absorbs a wrong crossing: the robot's ok windows of
  // the tile (one every 5 s) clear it, as they clear any flag.
  std::vector<MismatchReport> then_ok = {crossing};
  for (int i = 1; i <= 6; ++i)
    then_ok.push_back(window("ok" + std::to_string(i), kT0Ms + 5000 * i, 400, "ok", "broken", false, true));
  EXPECT_FALSE(fuse(then_ok, kHeadV1, s).flagged) << fuse(then_ok, kHeadV1, s).score;
  // A lost robot's thin crossing weighs little: it does not flag alone.
  MismatchReport lost = crossing;
  lost.pose_std_m = 0.5;
  EXPECT_FALSE(fuse({lost}, kHeadV1, s).flagged);
}

TEST(ValidityFusion, AThinCrossingStandsUntilTheRobotsNextJudgedWindow) {
  // v8, industrial-intact-s128 (-3,-3) of heldout19: a pedestrian walking
  // at ~1 m/s 47-54 m away, on the -1 deg ring, stayed in fine voxels for
  // the detector's few scans and left a trail of new places; its
  // per-observation test crossed on a thin window of 11 points. The next
  // reports were the robot's judged ok windows of 43 and 47 points, 9 and
  // 14.5 s later, which v7's unweighted crossing outweighed (flagged to the
  // end of the run).
  auto window = [](const std::string& uid, const std::string& robot, std::int64_t t_ms, std::uint64_t points,
                   const std::string& evidence, bool condemns, bool judged) {
    MismatchReport r = scripted_report(uid, robot, t_ms, /*bad=*/false);
    r.points_in_tile = points;
    r.detail_json = R"({"stamp_s": 1.0, "evidence": ")" + evidence + R"(", "judgement": "broken", "condemns": )" +
                    (condemns ? "true" : "false") + R"(, "observations_condemn": )" + (condemns ? "true" : "false") +
                    R"(, "window_judged": )" + (judged ? "true" : "false") + "}";
    return r;
  };
  const MismatchReport crossing = window("c", "r1", kT0Ms, 11, "suspect", true, /*judged=*/false);
  const MismatchReport ok1 = window("o1", "r1", kT0Ms + 9000, 43, "ok", false, true);
  const MismatchReport ok2 = window("o2", "r1", kT0Ms + 14500, 47, "ok", false, true);
  ValidityFusionSettings v8;
  v8.observations_condemn_on_thin_windows = true;  // opt-in (v7, with step 3c on)
  ValidityFusionSettings v7 = v8;
  v7.thin_crossings_withdrawn_by_ok_windows = false;
  ValidityFusionSettings v6 = v7;
  v6.observations_condemn_on_thin_windows = false;
  // The crossing flags at once, as in v7; v6 never flagged the tile.
  EXPECT_TRUE(fuse({crossing}, kHeadV1, v8).flagged);
  EXPECT_TRUE(fuse({crossing, ok1, ok2}, kHeadV1, v7).flagged);
  EXPECT_FALSE(fuse({crossing, ok1, ok2}, kHeadV1, v6).flagged);
  // The first judged ok window withdraws it: weighed as v6 weighs it, the
  // tile is not flagged, with v6's score.
  const TileFusionResult withdrawn = fuse({crossing, ok1}, kHeadV1, v8);
  EXPECT_FALSE(withdrawn.flagged) << withdrawn.score;
  EXPECT_NEAR(withdrawn.score, fuse({crossing, ok1}, kHeadV1, v6).score, 1e-12);
  EXPECT_EQ(withdrawn.reports_low_quality, fuse({crossing, ok1}, kHeadV1, v6).reports_low_quality);
  // Each step of the scorer's incremental form: on at the crossing, off at the ok window.
  TileValidityAccumulator acc(kHeadV1, v8);
  EXPECT_TRUE(acc.add(crossing));
  EXPECT_TRUE(acc.add(ok1));
  EXPECT_FALSE(acc.result().flagged);
  EXPECT_FALSE(acc.add(ok2));

  // sub-corrupt-s140 (-4,-8): a slow car 42 m off; a judged suspect window
  // 1.5 s later decides nothing, the ok window 7 s later withdraws.
  const MismatchReport c17 = window("c17", "r1", kT0Ms, 17, "suspect", true, false);
  const MismatchReport s48 = window("s48", "r1", kT0Ms + 1500, 48, "suspect", false, true);
  const MismatchReport o115 = window("o115", "r1", kT0Ms + 7000, 115, "ok", false, true);
  EXPECT_TRUE(fuse({c17, s48}, kHeadV1, v8).flagged);
  EXPECT_TRUE(fuse({c17, s48, o115}, kHeadV1, v7).flagged);
  EXPECT_FALSE(fuse({c17, s48, o115}, kHeadV1, v8).flagged) << fuse({c17, s48, o115}, kHeadV1, v8).score;

  // A judged broken window keeps the crossing: later ok windows of the
  // pass weigh against it as against any flag (they do not withdraw it).
  const MismatchReport b45 = window("b45", "r1", kT0Ms + 1000, 45, "broken", false, true);
  EXPECT_TRUE(fuse({crossing, b45, ok1}, kHeadV1, v8).flagged);
  EXPECT_NEAR(fuse({crossing, b45, ok1}, kHeadV1, v8).score, fuse({crossing, b45, ok1}, kHeadV1, v7).score, 1e-12);
  // Only the crossing robot's own window of the pass decides.
  const MismatchReport other = window("x", "r2", kT0Ms + 9000, 43, "ok", false, true);
  EXPECT_TRUE(fuse({crossing, other}, kHeadV1, v8).flagged);
  const MismatchReport late = window("late", "r1", kT0Ms + 61000, 43, "ok", false, true);
  EXPECT_TRUE(fuse({crossing, late}, kHeadV1, v8).flagged);
  // A flag the withdrawn crossing did not raise alone stays: two judged
  // broken windows of another robot flag the tile without it.
  const MismatchReport rb1 = window("rb1", "r2", kT0Ms + 500, 300, "broken", false, true);
  const MismatchReport rb2 = window("rb2", "r2", kT0Ms + 1000, 300, "broken", false, true);
  EXPECT_TRUE(fuse({crossing, rb1, rb2, ok1}, kHeadV1, v8).flagged);
}

TEST(ValidityFusion, ARobotsVerdictSupersedesItsOwnWindowsOfThePass) {
  // Four ok windows of the approach, then two broken ones: the robot's own
  // detector has weighed the approach, so the two flag as they would alone.
  const auto pass = approach_then_broken("r1", kT0Ms, 4, 2);
  const auto fused = fuse(pass);
  EXPECT_TRUE(fused.flagged);
  EXPECT_EQ(fused.reports_superseded, 4u);
  EXPECT_EQ(fused.reports_counted, 2u);
  EXPECT_NEAR(fused.score, fuse({pass[4], pass[5]}).score, 1e-12);
  // The old rule (no supersession) needs twice as many broken windows.
  ValidityFusionSettings old_rule;
  old_rule.supersede_s = 0.0;
  EXPECT_FALSE(fuse(pass, kHeadV1, old_rule).flagged);
  EXPECT_TRUE(fuse(approach_then_broken("r1", kT0Ms, 4, 6), kHeadV1, old_rule).flagged);
  // Independent of the order the reports are added in.
  std::vector<MismatchReport> shuffled = pass;
  std::reverse(shuffled.begin(), shuffled.end());
  TileValidityAccumulator acc(kHeadV1, ValidityFusionSettings{});
  for (const auto& r : shuffled) acc.add(r);
  EXPECT_NEAR(acc.result().score, fused.score, 1e-12);
  EXPECT_EQ(acc.result().reports_superseded, 4u);
}

TEST(ValidityFusion, OtherRobotsAndOlderPassesAreNotSuperseded) {
  // Another robot saw the tile intact minutes ago: its evidence stands.
  auto other = approach_then_broken("r2", kT0Ms, 4, 0);
  auto mine = approach_then_broken("r1", kT0Ms + 30000, 0, 2);
  std::vector<MismatchReport> both = other;
  both.insert(both.end(), mine.begin(), mine.end());
  EXPECT_FALSE(fuse(both).flagged);
  EXPECT_EQ(fuse(both).reports_superseded, 0u);
  // The same robot an hour earlier (another pass): it stands too.
  auto earlier = approach_then_broken("r1", kT0Ms - 3600 * 1000, 4, 0);
  earlier.insert(earlier.end(), mine.begin(), mine.end());
  EXPECT_FALSE(fuse(earlier).flagged);
  EXPECT_EQ(fuse(earlier).reports_superseded, 0u);
  // Windows after the verdict are not superseded: a robot that sees the
  // tile intact again after a glitch pulls the score back up.
  auto glitch = approach_then_broken("r1", kT0Ms, 0, 2);
  for (int i = 0; i < 8; ++i) {
    glitch.push_back(testing::scripted_report("after" + std::to_string(i), "r1", kT0Ms + 2000 + 5000 * i, false));
  }
  EXPECT_FALSE(fuse(glitch).flagged);
  EXPECT_EQ(fuse(glitch).reports_superseded, 0u);
  ValidityFusionSettings bad;
  bad.supersede_s = -1.0;
  EXPECT_EQ(bad.validate().code(), StatusCode::kInvalidArgument);
}

// Issue 17: report times are judged against the store's clock. One ok report
// from a robot whose clock runs a year ahead must not age the fleet's broken
// reports to nothing, and broken reports dated 2^62 ms must not condemn a
// tile for good.
TEST(ValidityFusion, AClockFarAheadDoesNotOutweighTheFleet) {
  constexpr std::int64_t kYearMs = 365 * kDayMs;
  std::vector<MismatchReport> reports;
  for (int i = 0; i < 3; ++i) {
    reports.push_back(
        scripted_report("b" + std::to_string(i), "robot-" + std::to_string(i % 2), kT0Ms + i * 60'000, true));
  }
  MismatchReport ahead = scripted_report("ahead", "robot-skewed", kT0Ms + 200'000 + kYearMs, false);
  ahead.received_unix_ms = kT0Ms + 200'000;
  reports.push_back(ahead);
  for (int i = 0; i < 50; ++i) {
    reports.push_back(scripted_report("late" + std::to_string(i), "robot-" + std::to_string(i % 2),
                                      kT0Ms + 300'000 + i * 60'000, true));
  }
  const auto r = fuse(reports);
  EXPECT_TRUE(r.flagged) << "score " << r.score;
  EXPECT_LT(r.score, 0.2);
  EXPECT_LT(r.newest_observed_unix_ms, kT0Ms + kDayMs);
  EXPECT_EQ(judged_observed_unix_ms(ahead, {}), ahead.received_unix_ms);

  // Two broken reports dated 2^62 ms, then the fleet's ok reports.
  std::vector<MismatchReport> poisoned;
  for (int i = 0; i < 2; ++i) {
    MismatchReport far = scripted_report("far" + std::to_string(i), "robot-skewed", std::int64_t{1} << 62, true);
    far.received_unix_ms = kT0Ms + i * 1000;
    poisoned.push_back(far);
  }
  for (int i = 0; i < 10; ++i) {
    poisoned.push_back(scripted_report("ok" + std::to_string(i), "robot-" + std::to_string(i % 2),
                                       kT0Ms + 3'600'000 + i * 60'000, false));
  }
  const auto p = fuse(poisoned);
  EXPECT_FALSE(p.flagged) << "score " << p.score;
  EXPECT_GT(p.score, 0.7);

  // Within the tolerance the robot's own time stands.
  MismatchReport slightly = scripted_report("slightly", "robot-a", kT0Ms + 60'000, false);
  slightly.received_unix_ms = kT0Ms;
  EXPECT_EQ(judged_observed_unix_ms(slightly, {}), kT0Ms + 60'000);
}

// Issue 17: a detail is read for its top-level verdict only, within a size
// bound, since every fusion of the tile parses it again.
TEST(ValidityFusion, AVerdictIsReadFromBoundedFlatDetailsOnly) {
  const ValidityFusionSettings s;
  MismatchReport r = testing::scripted_report("d1", "r", kT0Ms, /*bad=*/false);
  r.detail_json = R"({"evidence": "broken", "nested": )" + std::string(20'000, '[') + std::string(20'000, ']') +
                  R"(, "judgement": "broken"})";
  EXPECT_NEAR(assess_report(r, kHeadV1, s).breakage, s.verdict_broken, 0.01);
  r.detail_json = R"({"evidence": "broken", "pad": ")" + std::string(100'000, 'x') + R"("})";
  EXPECT_LT(assess_report(r, kHeadV1, s).breakage, 0.05) << "a 100 KB detail is not read for a verdict";
}

TEST(ValidityFusion, NoReportsMeansIntact) {
  const auto r = fuse({});
  EXPECT_DOUBLE_EQ(r.score, 1.0);
  EXPECT_FALSE(r.flagged);
  EXPECT_EQ(r.reports_total, 0u);
}

}  // namespace
}  // namespace fleetmap
