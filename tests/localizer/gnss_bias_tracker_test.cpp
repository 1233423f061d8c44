#include "localizer/gnss_bias_tracker.hpp"

#include <random>

#include <gtest/gtest.h>

namespace fleetmap {
namespace {

// 60 s of 5 Hz fixes with the paper's steady bias and 0.15 m of noise,
// against a pose known to 2 cm: the estimate settles on the bias.
TEST(GnssBiasTracker, LearnsASteadyBiasFromNoisyFixes) {
  GnssBiasTracker tracker;
  EXPECT_FALSE(tracker.usable(0.0));
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0.0, 0.15);
  const Eigen::Vector2d bias(-0.46, 0.12);
  double t = 0.0;
  for (; t < 60.0; t += 0.2) {
    const Eigen::Vector2d truth(2.0 * t, 5.0);
    EXPECT_TRUE(tracker.observe(t, truth + bias + Eigen::Vector2d(n(rng), n(rng)), truth, 0.15, 0.02));
  }
  EXPECT_NEAR(tracker.bias_m().x(), bias.x(), 0.05);
  EXPECT_NEAR(tracker.bias_m().y(), bias.y(), 0.05);
  EXPECT_TRUE(tracker.usable(t));
  EXPECT_LT(tracker.std_m(t), 0.1);
  // Without observations the estimate ages: usable for a while, not forever.
  EXPECT_TRUE(tracker.usable(t + 30.0));
  EXPECT_FALSE(tracker.usable(t + 200.0));
}

// A multipath jump of 3 m for 5 s: the fixes are gated out and the estimate
// does not follow them; fixes after the burst are taken again.
TEST(GnssBiasTracker, DoesNotLearnFromAMultipathJump) {
  GnssBiasTracker tracker;
  const Eigen::Vector2d bias(-0.46, 0.0);
  double t = 0.0;
  for (; t < 30.0; t += 0.2) tracker.observe(t, bias, Eigen::Vector2d::Zero(), 0.15, 0.02);
  const Eigen::Vector2d before = tracker.bias_m();
  int gated = 0;
  for (; t < 35.0; t += 0.2) {
    gated += tracker.observe(t, bias + Eigen::Vector2d(2.1, -2.1), Eigen::Vector2d::Zero(), 0.3, 0.02) ? 0 : 1;
  }
  EXPECT_EQ(gated, 25);
  EXPECT_LT((tracker.bias_m() - before).norm(), 1e-9);
  EXPECT_TRUE(tracker.observe(t, bias, Eigen::Vector2d::Zero(), 0.15, 0.02));
}

// The weight of a fix follows the pose's std: along a featureless street the
// pose is the IMU's drift, and the bias must not learn that drift.
TEST(GnssBiasTracker, AnUncertainPoseTeachesLittle) {
  GnssBiasTracker sure, unsure;
  for (double t = 0.0; t < 20.0; t += 0.2) {
    sure.observe(t, Eigen::Vector2d(-0.46, 0.0), Eigen::Vector2d::Zero(), 0.15, 0.02);
    unsure.observe(t, Eigen::Vector2d(-0.46, 0.0), Eigen::Vector2d::Zero(), 0.15, 0.02);
  }
  // One more second: the pose is now 0.8 m off along x and knows it is uncertain.
  for (double t = 20.0; t < 21.0; t += 0.2) {
    sure.observe(t, Eigen::Vector2d(-0.46, 0.0), Eigen::Vector2d::Zero(), 0.15, 0.02);
    unsure.observe(t, Eigen::Vector2d(-0.46 + 0.5, 0.0), Eigen::Vector2d::Zero(), 0.15, 1.0);
  }
  EXPECT_LT(std::abs(unsure.bias_m().x() - sure.bias_m().x()), 0.02);
}

TEST(GnssBiasTracker, RejectsBadSettings) {
  GnssBiasTrackerSettings s;
  EXPECT_TRUE(s.validate().ok());
  s.gate_sigmas = -1.0;
  EXPECT_FALSE(s.validate().ok());
  s = {};
  s.initial_std_m = std::nan("");
  EXPECT_FALSE(s.validate().ok());
}

}  // namespace
}  // namespace fleetmap
