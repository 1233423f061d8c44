#include "localizer/trajectory_evaluation.hpp"

#include <cmath>
#include <sstream>

#include <gtest/gtest.h>

#include "localizer/nav_state.hpp"
#include "localizer/trajectory_io.hpp"

namespace fleetmap {
namespace {

// A truth trajectory at 100 Hz: a circle of radius 20 m at 1 m/s.
std::vector<PoseStamped> circle_truth(double duration_s) {
  std::vector<PoseStamped> truth;
  for (int i = 0; i <= static_cast<int>(duration_s * 100.0); ++i) {
    const double t = i * 0.01;
    const double a = t / 20.0;
    PoseStamped p;
    p.stamp_s = t;
    p.position_m = {20.0 * std::cos(a), 20.0 * std::sin(a), 0.0};
    p.orientation = quaternion_from_rpy(0.0, 0.0, a + M_PI / 2.0);
    truth.push_back(p);
  }
  return truth;
}

// Estimates at 10 Hz, at times between truth samples, offset by a constant.
std::vector<PoseEstimate> offset_estimates(const std::vector<PoseStamped>& truth, const Eigen::Vector3d& offset,
                                           double yaw_offset_rad) {
  std::vector<PoseEstimate> out;
  for (double t = 0.005; t < truth.back().stamp_s; t += 0.1) {
    PoseStamped gt;
    EXPECT_TRUE(interpolate_truth(truth, t, 0.2, gt));
    PoseEstimate e;
    e.stamp_s = t;
    e.position_m = gt.position_m + offset;
    e.orientation = gt.orientation * Eigen::AngleAxisd(yaw_offset_rad, Eigen::Vector3d::UnitZ());
    e.processing_s = 0.002;
    out.push_back(e);
  }
  return out;
}

TEST(TrajectoryEvaluation, ConstantOffsetGivesItsMeanAndNoSpread) {
  const auto truth = circle_truth(60.0);
  const auto est = offset_estimates(truth, {-0.46, 0.1, 0.0}, 1.5 * M_PI / 180.0);
  auto m = evaluate_trajectory("gnss", est, truth, EvaluationSettings{});
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_NEAR(m->x_m.mean, -0.46, 1e-4);
  EXPECT_NEAR(m->y_m.mean, 0.1, 1e-4);
  EXPECT_LT(m->x_m.std, 1e-3);  // interpolation between 100 Hz samples of a circle
  EXPECT_NEAR(m->yaw_deg.mean, 1.5, 1e-3);
  EXPECT_NEAR(m->horizontal_m.rmse, std::hypot(0.46, 0.1), 1e-3);
  EXPECT_DOUBLE_EQ(m->within_0_1_m, 0.0);
  EXPECT_DOUBLE_EQ(m->within_0_3_m, 0.0);
  EXPECT_EQ(m->alarm.divergences, 0);
  EXPECT_NEAR(m->latency_median_ms, 2.0, 1e-9);
  // A constant offset does not drift: the relative pose error is tiny
  // compared with the offset (only the yaw offset turns it).
  EXPECT_LT(m->rpe_translation_rmse_m, 0.05);
}

TEST(TrajectoryEvaluation, BaseFrameTurnsErrorsIntoAlongAndCrossTrack) {
  const auto truth = circle_truth(30.0);
  std::vector<PoseEstimate> est;
  for (double t = 0.0; t < 30.0; t += 0.1) {
    PoseStamped gt;
    ASSERT_TRUE(interpolate_truth(truth, t, 0.2, gt));
    PoseEstimate e;
    e.stamp_s = t;
    e.position_m = gt.position_m + gt.orientation * Eigen::Vector3d(0.0, 0.2, 0.0);  // 20 cm to the left
    e.orientation = gt.orientation;
    est.push_back(e);
  }
  EvaluationSettings s;
  s.base_frame = true;
  auto m = evaluate_trajectory("x", est, truth, s);
  ASSERT_TRUE(m.ok());
  EXPECT_NEAR(m->x_m.mean, 0.0, 1e-3);
  EXPECT_NEAR(m->y_m.mean, 0.2, 1e-3);
}

TEST(TrajectoryEvaluation, ScoresAlarmsAgainstTrueDivergences) {
  const auto truth = circle_truth(100.0);
  auto est = offset_estimates(truth, {0.02, 0.0, 0.0}, 0.0);
  // A divergence from 40 s to 50 s (3 m off), detected by an alarm at 41 s;
  // a second one from 70 s to 75 s that nobody notices; a false alarm at 20 s.
  for (auto& e : est) {
    if (e.stamp_s >= 40.0 && e.stamp_s < 50.0) e.position_m.x() += 3.0;
    if (e.stamp_s >= 70.0 && e.stamp_s < 75.0) e.position_m.y() += 2.0;
    if (std::abs(e.stamp_s - 41.005) < 0.01 || std::abs(e.stamp_s - 20.005) < 0.01) e.divergence_alarm = true;
  }
  auto m = evaluate_trajectory("ndt", est, truth, EvaluationSettings{});
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->alarm.divergences, 2);
  EXPECT_EQ(m->alarm.alarms, 2);
  EXPECT_EQ(m->alarm.true_alarms, 1);
  EXPECT_EQ(m->alarm.false_alarms, 1);
  EXPECT_EQ(m->alarm.detected_divergences, 1);
  EXPECT_EQ(m->alarm.missed_divergences, 1);
  EXPECT_DOUBLE_EQ(m->alarm.precision, 0.5);
  EXPECT_DOUBLE_EQ(m->alarm.recall, 0.5);
  EXPECT_NEAR(m->diverged_fraction, 15.0 / 100.0, 0.01);
  EXPECT_NEAR(m->horizontal_m.max_abs, 3.02, 0.01);  // 3 m on top of the 2 cm offset
}

TEST(TrajectoryEvaluation, RejectsBadInputs) {
  const auto truth = circle_truth(10.0);
  std::vector<PoseEstimate> late(1);
  late[0].stamp_s = 100.0;  // after the truth ends
  EXPECT_EQ(evaluate_trajectory("x", late, truth, {}).status().code(), StatusCode::kInvalidArgument);
  std::vector<PoseStamped> unsorted = {truth[2], truth[1]};
  EXPECT_EQ(evaluate_trajectory("x", offset_estimates(truth, Eigen::Vector3d::Zero(), 0.0), unsorted, {}).status().code(),
            StatusCode::kInvalidArgument);
  EvaluationSettings bad;
  bad.recovered_m = 5.0;  // above divergence_m
  EXPECT_EQ(evaluate_trajectory("x", offset_estimates(truth, Eigen::Vector3d::Zero(), 0.0), truth, bad).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(AxisStats, MatchesHandComputedValues) {
  const AxisStats s = axis_stats({1.0, -1.0, 3.0, -3.0});
  EXPECT_DOUBLE_EQ(s.mean, 0.0);
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(5.0));
  EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(5.0));
  EXPECT_DOUBLE_EQ(s.max_abs, 3.0);
  EXPECT_DOUBLE_EQ(s.p95_abs, 3.0);
}

TEST(TrajectoryIo, CsvRoundTripKeepsEveryColumn) {
  PoseEstimate e;
  e.stamp_s = 12.5;
  e.position_m = {1.25, -3.5, 0.75};
  e.orientation = quaternion_from_rpy(0.01, -0.02, 1.2);
  e.std_x_m = 0.03;
  e.std_y_m = 0.04;
  e.std_yaw_rad = 0.002;
  e.status = LocalizerStatus::kDeadReckoning;
  e.flags = kFlagGnssOutage | kFlagScanGap;
  e.divergence_alarm = true;
  e.ndt_score = 0.75;
  e.ndt_iterations = 7;
  e.ndt_inlier_fraction = 0.8;
  e.processing_s = 0.0042;
  std::ostringstream os;
  write_trajectory_header(os, TrajectoryFormat::kCsv, "ndt++");
  write_trajectory_row(os, TrajectoryFormat::kCsv, e);
  auto t = parse_trajectory(os.str(), "mem");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->method, "ndt++");
  ASSERT_EQ(t->poses.size(), 1u);
  const PoseEstimate& r = t->poses[0];
  EXPECT_DOUBLE_EQ(r.stamp_s, 12.5);
  EXPECT_NEAR((r.position_m - e.position_m).norm(), 0.0, 1e-6);
  EXPECT_NEAR(r.orientation.angularDistance(e.orientation), 0.0, 1e-8);
  EXPECT_EQ(r.status, LocalizerStatus::kDeadReckoning);
  EXPECT_EQ(r.flags, e.flags);
  EXPECT_TRUE(r.divergence_alarm);
  EXPECT_EQ(r.ndt_iterations, 7);
  EXPECT_NEAR(r.processing_s, 0.0042, 1e-6);
}

TEST(TrajectoryIo, ReadsTumAndNamesTheLineOfAnError) {
  auto ok = parse_trajectory("# t x y z qx qy qz qw\n0.0 1 2 3 0 0 0 1\n0.1 1 2 3 0 0 0 1\n", "gt.tum");
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->poses.size(), 2u);
  auto bad = parse_trajectory("0.0 1 2 3 0 0 0 1\n0.1 1 2 x 0 0 0 1\n", "gt.tum");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("gt.tum:2"), std::string::npos) << bad.status();
  auto backwards = parse_trajectory("1.0 1 2 3 0 0 0 1\n0.5 1 2 3 0 0 0 1\n", "b.tum");
  EXPECT_FALSE(backwards.ok());
  auto short_row = parse_trajectory("1.0 1 2 3 0 0 1\n", "s.tum");
  EXPECT_FALSE(short_row.ok());
  auto not_unit = parse_trajectory("1.0 1 2 3 0 0 0 2\n", "q.tum");
  EXPECT_FALSE(not_unit.ok());
}

}  // namespace
}  // namespace fleetmap
