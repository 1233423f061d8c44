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
  e.gnss_disagreement_m = 3.0;  // > max(2 m, 5 * 0.3 m)
  EXPECT_EQ(d.observe(e).reason, "disagrees with gnss");
  e.gnss_std_m = 1.0;  // now 3 m is within 5 sigma
  EXPECT_FALSE(d.observe(e).suspect);
  e = good();
  e.gnss_disagreement_m.reset();  // outage: no GNSS test at all
  EXPECT_FALSE(d.observe(e).suspect);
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
