// The drift figures of trajectory_evaluation (KITTI segments and end point)
// against trajectories whose drift is known in closed form: a scale error
// drifts by exactly that fraction, a constant offset or a rotation of the
// whole trajectory about its start does not drift at all, and a path shorter
// than the shortest segment has no segment.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "localizer/trajectory_evaluation.hpp"

namespace fleetmap {
namespace {

// 1 km at 2 m/s, 10 Hz, yaw along the path: a rounded square loop, or a
// straight line.
std::vector<PoseStamped> loop_truth(bool straight = false) {
  std::vector<PoseStamped> truth;
  const double v = 2.0, dt = 0.1;
  Eigen::Vector3d p(500.0, -200.0, 10.0);
  double yaw = 0.3;
  for (int i = 0; i <= 5000; ++i) {
    PoseStamped s;
    s.stamp_s = i * dt;
    s.position_m = p;
    s.orientation = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
    truth.push_back(s);
    // Straight for 200 m, then a quarter turn over 50 m, and again.
    const double along = v * dt * i;
    const double phase = std::fmod(along, 250.0);
    const double turn_per_step = !straight && phase > 200.0 ? (M_PI / 2.0) / 250.0 : 0.0;
    p += v * dt * Eigen::Vector3d(std::cos(yaw), std::sin(yaw), 0.0);
    yaw += turn_per_step;
  }
  return truth;
}

// Estimates = T_fix * truth with positions scaled about the start by `scale`.
std::vector<PoseEstimate> transformed(const std::vector<PoseStamped>& truth, const Eigen::Isometry3d& T_fix,
                                      double scale) {
  std::vector<PoseEstimate> out;
  const Eigen::Vector3d start = truth.front().position_m;
  for (const PoseStamped& s : truth) {
    PoseEstimate e;
    e.stamp_s = s.stamp_s;
    e.position_m = T_fix * (start + scale * (s.position_m - start));
    e.orientation = Eigen::Quaterniond(T_fix.linear()) * s.orientation;
    e.status = LocalizerStatus::kTracking;
    out.push_back(e);
  }
  return out;
}

TEST(TrajectoryDrift, AScaleErrorDriftsByItsFraction) {
  // Straight, so every segment's chord is its length.
  const auto truth = loop_truth(/*straight=*/true);
  auto m = evaluate_trajectory("scaled", transformed(truth, Eigen::Isometry3d::Identity(), 1.01), truth,
                               EvaluationSettings{});
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_NEAR(m->path_length_m, 1000.0, 1.0);
  EXPECT_GT(m->drift_segments, 400u);  // starts every 10 m, lengths 100..800 m
  EXPECT_NEAR(m->drift_percent, 1.0, 0.01);
  EXPECT_NEAR(m->drift_rotation_deg_per_100m, 0.0, 1e-6);
  EXPECT_NEAR(m->endpoint_drift_percent, 1.0, 0.01);
}

TEST(TrajectoryDrift, OffsetAndHeadingErrorAtTheStartAreNotDrift) {
  const auto truth = loop_truth();
  // A wrong initial heading (2 deg about the start) and a GNSS-like offset:
  // large absolute errors, no relative ones.
  const Eigen::Vector3d start = truth.front().position_m;
  const Eigen::Isometry3d T_fix = Eigen::Translation3d(Eigen::Vector3d(-0.46, 0.2, 0.1)) * Eigen::Translation3d(start) *
                                  Eigen::AngleAxisd(2.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()) *
                                  Eigen::Translation3d(-start);
  auto m = evaluate_trajectory("rotated", transformed(truth, T_fix, 1.0), truth, EvaluationSettings{});
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_GT(m->horizontal_m.max_abs, 5.0);
  EXPECT_LT(m->drift_percent, 1e-6);
  EXPECT_LT(m->drift_rotation_deg_per_100m, 1e-6);
  // The end point moved by the rotation about the start only.
  const double chord = (truth.back().position_m - start).norm();
  EXPECT_NEAR(m->endpoint_drift_percent, 100.0 * 2.0 * std::sin(M_PI / 180.0) * chord / m->path_length_m, 1e-3);
}

TEST(TrajectoryDrift, AYawRateErrorShowsInRotationAndTranslationDrift) {
  const auto truth = loop_truth();
  // The estimate turns 0.001 deg per metre more than the truth: its heading
  // error grows linearly along the path.
  std::vector<PoseEstimate> est;
  Eigen::Vector3d p = truth.front().position_m;
  double along = 0.0;
  const double rate = 0.001 * M_PI / 180.0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    if (i > 0) {
      const double step = (truth[i].position_m - truth[i - 1].position_m).norm();
      const Eigen::Quaterniond q_prev = truth[i - 1].orientation *
                                        Eigen::Quaterniond(Eigen::AngleAxisd(rate * along, Eigen::Vector3d::UnitZ()));
      p += q_prev * Eigen::Vector3d(step, 0.0, 0.0);
      along += step;
    }
    PoseEstimate e;
    e.stamp_s = truth[i].stamp_s;
    e.position_m = p;
    e.orientation = truth[i].orientation * Eigen::Quaterniond(Eigen::AngleAxisd(rate * along, Eigen::Vector3d::UnitZ()));
    est.push_back(e);
  }
  auto m = evaluate_trajectory("turning", est, truth, EvaluationSettings{});
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_NEAR(m->drift_rotation_deg_per_100m, 0.1, 0.002);
  // Over a segment of length L the displacement error is at most rate L^2 / 2
  // (straight), i.e. rate L / 2 of L: 0.39 % at the mean L of 450 m; turns
  // in the segment shorten it somewhat.
  EXPECT_GT(m->drift_percent, 0.2);
  EXPECT_LT(m->drift_percent, 0.4);
}

TEST(TrajectoryDrift, ShortPathsHaveNoSegmentsAndBadSettingsAreRefused) {
  auto truth = loop_truth(/*straight=*/true);
  truth.resize(301);  // 60 m
  auto m = evaluate_trajectory("short", transformed(truth, Eigen::Isometry3d::Identity(), 1.05), truth,
                               EvaluationSettings{});
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->drift_segments, 0u);
  EXPECT_EQ(m->drift_percent, 0.0);
  EXPECT_NEAR(m->endpoint_drift_percent, 5.0, 0.05);  // straight: the end is 5 % of the path off
  EvaluationSettings s;
  s.drift_segment_lengths_m = {50.0};
  m = evaluate_trajectory("short", transformed(truth, Eigen::Isometry3d::Identity(), 1.05), truth, s);
  ASSERT_TRUE(m.ok());
  EXPECT_GT(m->drift_segments, 0u);
  EXPECT_NEAR(m->drift_percent, 5.0, 0.01);
  s.drift_segment_lengths_m = {100.0, -1.0};
  EXPECT_EQ(evaluate_trajectory("x", transformed(truth, Eigen::Isometry3d::Identity(), 1.0), truth, s).status().code(),
            StatusCode::kInvalidArgument);
  s = EvaluationSettings{};
  s.drift_segment_step_m = 0.0;
  EXPECT_EQ(evaluate_trajectory("x", transformed(truth, Eigen::Isometry3d::Identity(), 1.0), truth, s).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace fleetmap
