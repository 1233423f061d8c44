// PoseGraph: a small SE(3) pose graph that spreads lidar-odometry drift over
// a repaired stretch (the "small pose graph" of issue 6, in the manner of
// Lu & Milios 1997 / g2o's SE(3) edges, Kümmerle et al. 2011).
//
// Nodes are poses T_map_i. Two kinds of factors:
//  - relative (odometry) factors Z_ij ~ T_i^-1 T_j with a 6x6 information
//    matrix: LOAM's sweep-to-sweep motion, accurate locally, drifting
//    globally;
//  - prior (anchor) factors Z_i ~ T_i: NDT poses on the valid map at both
//    ends of the stretch, and the localizer's GNSS/IMU poses with their
//    (looser) uncertainty in between.
// Residuals live in the tangent space, r = Log(Z^-1 T_i^-1 T_j) and
// r = Log(Z^-1 T_i) (twist order: translation, rotation, localizer/se3.hpp),
// and every pose is perturbed on the right, T_i <- T_i Exp(d_i). The
// problem is solved by Levenberg–Marquardt on the sparse normal equations
// (Eigen's SimplicialLDLT); Jacobians are central differences of the
// residual, exact enough for the few hundred nodes of a repair and far
// simpler to keep right than the closed forms (Barfoot §7.1.8).
//
// Thread safety: not thread-safe; one graph per repair.
#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "storage/status.hpp"

namespace fleetmap {

using PoseInformation = Eigen::Matrix<double, 6, 6>;

// Information of independent translation (m) and rotation (rad) 1-sigmas.
PoseInformation pose_information(double std_translation_m, double std_rotation_rad);
PoseInformation pose_information(const Eigen::Vector3d& std_translation_m, const Eigen::Vector3d& std_rotation_rad);

struct PoseGraphSettings {
  int max_iterations = 30;
  double initial_lambda = 1e-4;
  double converged_step = 1e-7;  // max |d| over all nodes (m or rad)
  Status validate() const;
};

struct PoseGraphResult {
  int iterations = 0;
  bool converged = false;
  double initial_cost = 0.0;  // 1/2 sum r^T W r
  double final_cost = 0.0;
  double max_prior_residual_m = 0.0;     // largest anchor translation residual at the end
  double max_relative_residual_m = 0.0;  // largest odometry translation residual at the end
};

class PoseGraph {
 public:
  // Returns the node's index.
  std::size_t add_node(const Eigen::Isometry3d& T_map_node);
  // kInvalidArgument for an unknown node, i == j or an information matrix
  // that is not symmetric positive semi-definite with finite entries.
  Status add_relative(std::size_t i, std::size_t j, const Eigen::Isometry3d& T_i_j, const PoseInformation& info);
  Status add_prior(std::size_t i, const Eigen::Isometry3d& T_map_i, const PoseInformation& info);

  std::size_t size() const { return poses_.size(); }
  const Eigen::Isometry3d& pose(std::size_t i) const { return poses_[i]; }
  const std::vector<Eigen::Isometry3d>& poses() const { return poses_; }

  // kFailedPrecondition when the graph has no prior (its gauge is free) or
  // the normal equations are singular (a node connected to nothing).
  Result<PoseGraphResult> optimize(const PoseGraphSettings& settings = {});

 private:
  struct Relative {
    std::size_t i, j;
    Eigen::Isometry3d Z;
    Eigen::Matrix<double, 6, 6> sqrt_info;  // upper Cholesky factor L^T, W = L L^T
  };
  struct Prior {
    std::size_t i;
    Eigen::Isometry3d Z;
    Eigen::Matrix<double, 6, 6> sqrt_info;
  };
  double cost(const std::vector<Eigen::Isometry3d>& poses) const;

  std::vector<Eigen::Isometry3d> poses_;
  std::vector<Relative> relatives_;
  std::vector<Prior> priors_;
};

}  // namespace fleetmap
