#include "localizer/gnss_multipath_guard.hpp"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace fleetmap {
namespace {

// A street along x: the filter is sure across it (y, 5 cm, with the fix's
// 0.375 m in S) and unsure along it (1 m).
Eigen::Matrix2d street_covariance() {
  Eigen::Matrix2d S = Eigen::Matrix2d::Zero();
  S(0, 0) = 1.0 + 0.375 * 0.375;
  S(1, 1) = 0.05 * 0.05 + 0.375 * 0.375;
  return S;
}

// Clean fixes at 5 Hz from t0_s on, innovation `at`: the guard's reference
// needs a few before it judges steps. Returns the stamp of the next fix.
double settle(GnssMultipathGuard& guard, double t0_s, const Eigen::Vector2d& at, const Eigen::Matrix2d& S) {
  double t = t0_s;
  for (int k = 0; k < 5; ++k, t += 0.2) EXPECT_TRUE(guard.accept(t, at, S));
  return t;
}

TEST(GnssMultipath, AJumpAcrossTheStreetIsNotConsistent) {
  EXPECT_FALSE(gnss_consistent_where_filter_is_sure({0.0, -1.2}, street_covariance(), 3.0));
  EXPECT_TRUE(gnss_consistent_where_filter_is_sure({1.5, 0.2}, street_covariance(), 3.0));
  // Turned by 40°: what counts is the filter's best-known direction, not the map axes.
  const double a = 40.0 * M_PI / 180.0;
  Eigen::Matrix2d R;
  R << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  const Eigen::Matrix2d S = R * street_covariance() * R.transpose();
  EXPECT_TRUE(gnss_consistent_where_filter_is_sure(R * Eigen::Vector2d(1.5, 0.2), S, 3.0));
  EXPECT_FALSE(gnss_consistent_where_filter_is_sure(R * Eigen::Vector2d(0.0, 1.3), S, 3.0));
  // Sure of nothing (no map for a while): a 2 m error is no sign of multipath.
  EXPECT_TRUE(gnss_consistent_where_filter_is_sure({1.5, -1.3}, Eigen::Matrix2d::Identity() * 4.0, 3.0));
}

TEST(GnssMultipath, NonFiniteInputIsNeverTaken) {
  EXPECT_FALSE(gnss_consistent_where_filter_is_sure({NAN, 0.0}, street_covariance(), 3.0));
  Eigen::Matrix2d bad = street_covariance();
  bad(0, 1) = INFINITY;
  EXPECT_FALSE(gnss_consistent_where_filter_is_sure({0.0, 0.0}, bad, 3.0));
  EXPECT_FALSE(gnss_consistent_where_filter_is_sure({0.0, 0.0}, Eigen::Matrix2d::Zero(), 3.0));
  GnssMultipathGuard guard;
  EXPECT_FALSE(guard.accept(0.0, {NAN, 0.0}, street_covariance()));
  EXPECT_FALSE(guard.accept(NAN, {0.0, 0.0}, street_covariance()));
}

// sim800c's burst at 577 s, along the street: 2.1 m for 6 s, the across
// part small enough to pass the direction test. The step test skips the
// burst's fixes, and the first fix after it is taken again.
TEST(GnssMultipath, ABurstAlongTheStreetIsSkippedUntilTheFixComesBack) {
  GnssMultipathGuard guard;
  std::mt19937 rng(3);
  std::normal_distribution<double> white(0.0, 0.18);
  int taken_clean = 0, taken_burst = 0, clean = 0;
  for (int k = 0; k < 100; ++k) {  // 20 s at 5 Hz
    const double t = 0.2 * k;
    const bool burst = t >= 6.0 && t < 12.0;
    const Eigen::Vector2d innovation = Eigen::Vector2d(white(rng), white(rng)) + (burst ? Eigen::Vector2d(2.1, 0.4) : Eigen::Vector2d::Zero());
    const bool taken = guard.accept(t, innovation, street_covariance());
    if (burst) {
      taken_burst += taken;
    } else {
      taken_clean += taken;
      ++clean;
    }
  }
  EXPECT_EQ(taken_burst, 0);
  EXPECT_GE(taken_clean, clean - 3);  // white noise alone rarely looks like a jump
  EXPECT_FALSE(guard.in_burst());
}

// An offset that does not go away is the filter's error, not the receiver's:
// after max_burst_s the fixes are taken again to correct it.
TEST(GnssMultipath, AnOffsetThatStaysIsTakenAfterMaxBurst) {
  GnssMultipathSettings s;
  s.max_burst_s = 4.0;
  GnssMultipathGuard guard(s);
  const Eigen::Matrix2d S = Eigen::Matrix2d::Identity() * 4.0;
  const double t = settle(guard, 0.0, {0.0, 0.0}, S);
  EXPECT_FALSE(guard.accept(t, {2.0, 0.0}, S));
  EXPECT_TRUE(guard.in_burst());
  EXPECT_FALSE(guard.accept(t + 3.0, {2.0, 0.0}, S));
  EXPECT_TRUE(guard.accept(t + 4.2, {2.0, 0.0}, S));
  for (double dt = 4.4; dt < 6.0; dt += 0.2) EXPECT_TRUE(guard.accept(t + dt, {1.9, 0.0}, S));  // the new level is the reference now
}

// After an outage (or a relocalization: reset) the innovations are not
// compared, so the first fix is judged by the direction test alone.
TEST(GnssMultipath, FixesFarApartOrAfterAResetAreNotCompared) {
  GnssMultipathGuard guard;
  const Eigen::Matrix2d S = Eigen::Matrix2d::Identity() * 4.0;
  settle(guard, 0.0, {0.0, 0.0}, S);
  EXPECT_TRUE(guard.accept(5.0, {1.8, 0.0}, S));
  guard.reset();
  EXPECT_TRUE(guard.accept(5.2, {-0.5, 0.5}, S));
}

// The filter drifts while the burst lasts, so the clean fixes after it do
// not come back to the old innovation; the receiver's step back ends it.
TEST(GnssMultipath, TheStepBackEndsABurstEvenIfTheFilterMovedMeanwhile) {
  GnssMultipathGuard guard;
  const Eigen::Matrix2d S = Eigen::Matrix2d::Identity() * 4.0;
  const double t = settle(guard, 0.0, {0.0, 0.0}, S);
  EXPECT_FALSE(guard.accept(t, {2.0, 0.0}, S));
  EXPECT_FALSE(guard.accept(t + 1.8, {2.4, 0.0}, S));  // filter drifting by 0.2 m/s
  EXPECT_TRUE(guard.accept(t + 2.0, {0.6, 0.0}, S));   // the fix is back: a step of 1.7 m
  EXPECT_FALSE(guard.in_burst());
}

// A relocalization moves the filter: the fixes after it are compared with
// those before, moved with it, so a multipath fix right after a recovery is
// still not taken as the new reference.
TEST(GnssMultipath, ARelocalizationShiftsTheReference) {
  GnssMultipathGuard guard;
  const Eigen::Matrix2d S = Eigen::Matrix2d::Identity() * 4.0;
  const double t = settle(guard, 0.0, {0.1, 0.0}, S);
  guard.shift({-0.8, 0.0});                              // the filter moved 0.8 m back
  EXPECT_TRUE(guard.accept(t, {-0.6, 0.1}, S));         // the same clean fix, seen from the new pose
  EXPECT_FALSE(guard.accept(t + 0.2, {1.6, 0.1}, S));   // a 2.2 m jump is still one
}

// sim800s2 at 514 s: white noise near the buildings moves one fix by 0.9 m
// from the one before (neither a jump), and a 1.1 m jump follows 0.6 s
// later. Judged against the last fix, the noise started a burst and the
// jump, a step from it, ended it: the burst's fixes pulled the pose 0.8 m.
// Against the average of the recent fixes the noise is no jump and the
// jump is, to its end.
TEST(GnssMultipath, NoiseOnOneFixNeitherStartsNorEndsABurst) {
  GnssMultipathGuard guard;
  const Eigen::Matrix2d S = street_covariance();
  double t = settle(guard, 0.0, {0.0, 0.0}, S);
  const std::vector<Eigen::Vector2d> before = {{-0.34, 0.29}, {0.52, -0.33}, {0.12, -0.14}, {0.15, 0.09}};
  for (const auto& i : before) {
    EXPECT_TRUE(guard.accept(t, i, S)) << t;
    t += 0.2;
  }
  const std::vector<Eigen::Vector2d> burst = {{1.03, 0.97}, {0.89, 0.73}, {0.80, 0.57}, {0.74, 0.64}, {1.00, 1.19},
                                              {0.58, 0.64}, {1.46, 0.52}, {0.56, 0.75}, {0.85, 0.63}};
  for (const auto& i : burst) {
    EXPECT_FALSE(guard.accept(t, i, S)) << t;
    t += 0.2;
  }
  EXPECT_TRUE(guard.accept(t, {0.43, -0.21}, S));  // the way back
  EXPECT_FALSE(guard.in_burst());
}

TEST(GnssMultipath, RejectsBadSettings) {
  GnssMultipathSettings s;
  EXPECT_TRUE(s.validate().ok());
  s.jump_m = 0.0;
  EXPECT_FALSE(s.validate().ok());
  s = GnssMultipathSettings{};
  s.reference_tau_s = -1.0;
  EXPECT_FALSE(s.validate().ok());
  s = GnssMultipathSettings{};
  s.max_burst_s = NAN;
  EXPECT_FALSE(s.validate().ok());
}

}  // namespace
}  // namespace fleetmap
