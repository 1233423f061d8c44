#include "localizer/divergence_detector.hpp"

#include <gtest/gtest.h>

namespace fleetmap {
namespace {

DivergenceEvidence good() {
  DivergenceEvidence e;
  e.converged = true;
  e.score_per_point = 1.0;
  e.inlier_fraction = 0.9;
  e.prediction_mahalanobis = 1.0;
  e.prediction_jump_m = 0.05;
  e.gnss_disagreement_m = 0.4;
  e.gnss_std_m = 0.3;
  return e;
}

// A good scan at t whose GNSS fix is `disagreement` metres from the match.
DivergenceEvidence at(double t, double disagreement) {
  DivergenceEvidence e = good();
  e.stamp_s = t;
  e.gnss_disagreement_m = disagreement;
  return e;
}

TEST(DivergenceDetector, RaisesOnlyAfterConsecutiveSuspectScans) {
  DivergenceSettings s;
  s.raise_after = 3;
  s.clear_after = 4;
  DivergenceDetector d(s);
  DivergenceEvidence bad = good();
  bad.inlier_fraction = 0.1;
  // Two bad, one good, two bad: never three in a row.
  for (const auto& e : {bad, bad, good(), bad, bad}) {
    const auto v = d.observe(e);
    EXPECT_FALSE(v.alarm);
    EXPECT_EQ(v.suspect, e.inlier_fraction < 0.5);
  }
  const auto v = d.observe(bad);  // third in a row
  EXPECT_TRUE(v.alarm);
  EXPECT_TRUE(v.raised);
  EXPECT_EQ(v.reason, "low inlier fraction");
  // Falls only after clear_after good scans; a bad one restarts the count.
  EXPECT_TRUE(d.observe(good()).alarm);
  EXPECT_TRUE(d.observe(good()).alarm);
  EXPECT_TRUE(d.observe(good()).alarm);
  EXPECT_TRUE(d.observe(bad).alarm);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(d.observe(good()).alarm);
  const auto cleared = d.observe(good());
  EXPECT_FALSE(cleared.alarm);
  EXPECT_TRUE(cleared.cleared);
}

TEST(DivergenceDetector, EachTestCanMakeAScanSuspect) {
  DivergenceDetector d;
  EXPECT_FALSE(d.observe(good()).suspect);
  auto e = good();
  e.converged = false;
  EXPECT_EQ(d.observe(e).reason, "not converged");
  e = good();
  e.prediction_mahalanobis = 20.0;
  EXPECT_FALSE(d.observe(e).suspect);  // 5 cm: below the absolute floor
  e.prediction_jump_m = 0.4;
  EXPECT_EQ(d.observe(e).reason, "disagrees with prediction");
  e = good();
  e.prediction_jump_m = 2.0;
  EXPECT_EQ(d.observe(e).reason, "jump against prediction");
  e = good();
  e.gnss_disagreement_m.reset();  // outage: no GNSS test at all
  EXPECT_FALSE(d.observe(e).suspect);
  // GNSS is judged on the median of its window, once the window spans half
  // of gnss_window_s: a fresh detector whose window holds only disagreeing fixes.
  DivergenceDetector g;
  e = good();
  e.gnss_disagreement_m = 3.0;  // > max(2 m, 5 * 0.3 m)
  g.observe(e);
  e.stamp_s = 0.5 * g.settings().gnss_window_s;
  const auto v = g.observe(e);
  EXPECT_EQ(v.reason, "disagrees with gnss");
  EXPECT_TRUE(v.gnss_reason);
  ASSERT_TRUE(v.gnss_median_m.has_value());
  EXPECT_DOUBLE_EQ(*v.gnss_median_m, 3.0);
  e.gnss_std_m = 1.0;  // now 3 m is within 5 sigma
  EXPECT_FALSE(g.observe(e).suspect);
}

// Multipath in a street canyon: GNSS jumps 4.5 m for 5 s while the match is
// right. Judged fix by fix that is an alarm (it was: 104 false alarms on the
// 800 s run); the window's median keeps quiet. A matcher that really slid off
// stays off, and the median follows within half a window.
TEST(DivergenceDetector, GnssMultipathBurstIsNotADivergenceButASustainedOffsetIs) {
  DivergenceSettings s;
  s.gnss_window_s = 20.0;
  DivergenceDetector d(s);
  double t = 0.0;
  for (; t < 20.0; t += 0.1) EXPECT_FALSE(d.observe(at(t, 0.45)).suspect);
  for (; t < 25.0; t += 0.1) {
    const auto v = d.observe(at(t, 4.5));
    EXPECT_FALSE(v.suspect) << "t=" << t;
    EXPECT_FALSE(v.alarm);
  }
  for (; t < 40.0; t += 0.1) EXPECT_FALSE(d.observe(at(t, 0.45)).alarm);
  // Judged alone, the same burst raises at once.
  DivergenceSettings single = s;
  single.gnss_window_s = 0.0;
  DivergenceDetector alone(single);
  bool raised = false;
  for (int i = 0; i < 3; ++i) raised |= alone.observe(at(100.0 + 0.1 * i, 4.5)).raised;
  EXPECT_TRUE(raised);
  // A sustained 3 m offset (the pose slid) raises once the median moves.
  double raised_at = -1.0;
  for (; t < 70.0; t += 0.1) {
    const auto v = d.observe(at(t, 3.0));
    if (v.raised) raised_at = t;
    if (raised_at >= 0.0) break;
  }
  EXPECT_GT(raised_at, 40.0);
  EXPECT_LT(raised_at, 52.0);
}

// After a reset the GNSS window starts empty; its first fixes are no better
// than one fix, and in a multipath burst one fix is metres off. GNSS is not
// judged until the window spans half of gnss_window_s: a burst shorter than
// that raises nothing, a longer disagreement still does, and an overwhelming
// one raises at once.
TEST(DivergenceDetector, GnssIsNotJudgedUntilItsWindowFillsAfterAReset) {
  DivergenceSettings s;
  s.gnss_window_s = 20.0;
  s.min_gnss_window_fraction = 0.5;
  DivergenceDetector d(s);
  double t = 0.0;
  for (; t < 30.0; t += 0.1) d.observe(at(t, 0.45));
  d.reset();
  const double reset_at = t;
  double raised_at = -1.0;
  for (; t < reset_at + 15.0 && raised_at < 0.0; t += 0.1) {
    const auto v = d.observe(at(t, 2.7));
    if (t < reset_at + 9.95) {
      EXPECT_FALSE(v.suspect) << "t=" << t - reset_at << " s after the reset";
    }
    if (v.raised) raised_at = t - reset_at;
  }
  EXPECT_GE(raised_at, 10.0);
  EXPECT_LT(raised_at, 10.5);
  d.reset();
  EXPECT_TRUE(d.observe(at(t, 15.0)).raised);
  // With the fraction at 0 the first disagreeing fix after a reset counts.
  s.min_gnss_window_fraction = 0.0;
  DivergenceDetector eager(s);
  EXPECT_TRUE(eager.observe(at(0.0, 2.7)).suspect);
}

// An alarm is one episode: while it is up, further suspect scans do not raise
// it again; it falls after clear_after good scans.
TEST(DivergenceDetector, AlarmStaysOneEpisodeWhileSuspectScansContinue) {
  DivergenceSettings s;
  s.raise_after = 3;
  s.clear_after = 5;
  DivergenceDetector d(s);
  DivergenceEvidence bad = good();
  bad.prediction_jump_m = 2.0;
  int raised = 0;
  for (int i = 0; i < 30; ++i) raised += d.observe(bad).raised ? 1 : 0;
  EXPECT_EQ(raised, 1);
  EXPECT_TRUE(d.alarm());
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(d.observe(good()).alarm);
  EXPECT_TRUE(d.observe(good()).cleared);
}

TEST(DivergenceDetector, OverwhelmingGnssDisagreementRaisesAtOnceAndResetClears) {
  DivergenceDetector d;
  auto e = good();
  e.gnss_disagreement_m = 15.0;
  const auto v = d.observe(e);
  EXPECT_TRUE(v.raised);
  EXPECT_TRUE(d.alarm());
  d.reset();
  EXPECT_FALSE(d.alarm());
  EXPECT_FALSE(d.observe(good()).alarm);
}

}  // namespace
}  // namespace fleetmap
