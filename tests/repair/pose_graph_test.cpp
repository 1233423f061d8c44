// The repair pose graph spreads a known odometry drift between two anchors
// and leaves no seam where the drifting chain meets the anchored ends.
#include "repair/pose_graph.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "localizer/se3.hpp"

namespace fleetmap {
namespace {

Eigen::Isometry3d pose(double x, double y, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, 0.0);
  return T;
}

TEST(PoseGraph, DistributesKnownDriftAndRemovesTheSeam) {
  // Truth: 41 poses along a gentle curve, 1 m apart.
  constexpr int n = 41;
  std::vector<Eigen::Isometry3d> truth;
  for (int i = 0; i < n; ++i) truth.push_back(pose(i * 1.0, 0.002 * i * i, 0.004 * i));
  // Odometry with a systematic drift: 2 % scale and 3 mrad of yaw per step.
  const Eigen::Isometry3d bias = pose(0.0, 0.0, 0.003);
  std::vector<Eigen::Isometry3d> odom{truth[0]};
  PoseGraph g;
  g.add_node(truth[0]);
  for (int i = 1; i < n; ++i) {
    Eigen::Isometry3d rel = truth[i - 1].inverse() * truth[i];
    rel.translation() *= 1.02;
    rel = rel * bias;
    odom.push_back(odom.back() * rel);
    g.add_node(odom.back());
    ASSERT_TRUE(g.add_relative(i - 1, i, rel, pose_information(0.01, 0.001)).ok());
  }
  const double drift_m = (odom.back().translation() - truth.back().translation()).norm();
  ASSERT_GT(drift_m, 2.0) << "the test needs a visible drift";
  // Anchors at both ends (three poses each, as NDT on the valid map gives).
  for (int i : {0, 1, 2, n - 3, n - 2, n - 1}) {
    ASSERT_TRUE(g.add_prior(i, truth[i], pose_information(0.02, 0.002)).ok());
  }
  auto r = g.optimize();
  ASSERT_TRUE(r.ok()) << r.status().to_string();
  EXPECT_TRUE(r->converged);
  EXPECT_LT(r->final_cost, r->initial_cost);
  // Both ends sit on their anchors: no seam where the stretch meets the valid map.
  for (int i : {0, n - 1}) {
    EXPECT_LT((g.pose(i).translation() - truth[i].translation()).norm(), 0.05) << "node " << i;  // ~2 sigma of the anchors
  }
  // The drift is spread along the chain: every pose far closer to the truth
  // than dead reckoning ends up, and neighbouring poses stay consistent.
  double worst = 0.0, worst_step = 0.0;
  for (int i = 0; i < n; ++i) {
    worst = std::max(worst, (g.pose(i).translation() - truth[i].translation()).norm());
    if (i > 0) {
      const Eigen::Isometry3d est = g.pose(i - 1).inverse() * g.pose(i);
      const Eigen::Isometry3d tru = truth[i - 1].inverse() * truth[i];
      worst_step = std::max(worst_step, (est.translation() - tru.translation()).norm());
    }
  }
  EXPECT_LT(worst, 0.15 * drift_m) << "drift " << drift_m << " m";
  EXPECT_LT(worst_step, 0.06) << "a step between consecutive poses (a seam) survived";
  EXPECT_LT(r->max_prior_residual_m, 0.05);
}

TEST(PoseGraph, RefusesAFreeGaugeAndBadFactors) {
  PoseGraph g;
  g.add_node(Eigen::Isometry3d::Identity());
  g.add_node(pose(1, 0, 0));
  ASSERT_TRUE(g.add_relative(0, 1, pose(1, 0, 0), pose_information(0.1, 0.01)).ok());
  EXPECT_EQ(g.optimize().status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(g.add_relative(0, 0, pose(1, 0, 0), pose_information(0.1, 0.01)).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(g.add_relative(0, 5, pose(1, 0, 0), pose_information(0.1, 0.01)).code(), StatusCode::kInvalidArgument);
  PoseInformation bad = -pose_information(0.1, 0.01);
  EXPECT_EQ(g.add_prior(0, Eigen::Isometry3d::Identity(), bad).code(), StatusCode::kInvalidArgument);
  PoseInformation nan = pose_information(0.1, 0.01);
  nan(0, 0) = std::nan("");
  EXPECT_EQ(g.add_prior(0, Eigen::Isometry3d::Identity(), nan).code(), StatusCode::kInvalidArgument);
}

TEST(PoseGraph, PriorOnlyPullsToTheAnchor) {
  PoseGraph g;
  g.add_node(pose(0.5, -0.3, 0.2));
  ASSERT_TRUE(g.add_prior(0, pose(1.0, 2.0, -0.1), pose_information(0.05, 0.01)).ok());
  auto r = g.optimize();
  ASSERT_TRUE(r.ok());
  EXPECT_LT((g.pose(0).translation() - Eigen::Vector3d(1.0, 2.0, 0.0)).norm(), 1e-6);
}

}  // namespace
}  // namespace fleetmap
