#include "repair/pose_graph.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>
#include <Eigen/Sparse>
#include <Eigen/SparseCholesky>

#include "localizer/se3.hpp"

namespace fleetmap {
namespace {

using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

// W = V D V^T -> S = D^1/2 V^T, so r^T W r = |S r|^2 (works for semi-definite W).
Result<Matrix6d> whitening(const PoseInformation& info) {
  if (!info.allFinite()) return InvalidArgument("pose graph: non-finite information matrix");
  if (!info.isApprox(info.transpose(), 1e-9 * std::max(1.0, info.norm()))) {
    return InvalidArgument("pose graph: information matrix is not symmetric");
  }
  Eigen::SelfAdjointEigenSolver<Matrix6d> eig(info);
  Vector6d d = eig.eigenvalues();
  if (d.minCoeff() < -1e-9 * std::max(1.0, d.maxCoeff())) {
    return InvalidArgument("pose graph: information matrix is not positive semi-definite");
  }
  d = d.cwiseMax(0.0).cwiseSqrt();
  return Matrix6d(d.asDiagonal() * eig.eigenvectors().transpose());
}

Vector6d relative_residual(const Eigen::Isometry3d& Z, const Eigen::Isometry3d& Ti, const Eigen::Isometry3d& Tj) {
  return se3_log(Z.inverse() * Ti.inverse() * Tj);
}

Vector6d prior_residual(const Eigen::Isometry3d& Z, const Eigen::Isometry3d& Ti) { return se3_log(Z.inverse() * Ti); }

Eigen::Isometry3d perturb(const Eigen::Isometry3d& T, int axis, double h) {
  Vector6d d = Vector6d::Zero();
  d[axis] = h;
  return T * se3_exp(d);
}

void add_block(std::vector<Eigen::Triplet<double>>& triplets, std::size_t bi, std::size_t bj, const Matrix6d& m) {
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 6; ++c) {
      if (m(r, c) != 0.0) {
        triplets.emplace_back(static_cast<int>(6 * bi) + r, static_cast<int>(6 * bj) + c, m(r, c));
      }
    }
  }
}

constexpr double kStep = 1e-6;  // central-difference step in the tangent space

}  // namespace

PoseInformation pose_information(double std_translation_m, double std_rotation_rad) {
  return pose_information(Eigen::Vector3d::Constant(std_translation_m), Eigen::Vector3d::Constant(std_rotation_rad));
}

PoseInformation pose_information(const Eigen::Vector3d& std_translation_m, const Eigen::Vector3d& std_rotation_rad) {
  PoseInformation info = PoseInformation::Zero();
  for (int k = 0; k < 3; ++k) {
    info(k, k) = 1.0 / (std_translation_m[k] * std_translation_m[k]);
    info(3 + k, 3 + k) = 1.0 / (std_rotation_rad[k] * std_rotation_rad[k]);
  }
  return info;
}

Status PoseGraphSettings::validate() const {
  if (max_iterations < 1) return InvalidArgument("pose graph: max_iterations must be >= 1");
  if (!(initial_lambda > 0.0) || !(converged_step > 0.0)) {
    return InvalidArgument("pose graph: initial_lambda and converged_step must be positive");
  }
  return Status::Ok();
}

std::size_t PoseGraph::add_node(const Eigen::Isometry3d& T_map_node) {
  poses_.push_back(T_map_node);
  return poses_.size() - 1;
}

Status PoseGraph::add_relative(std::size_t i, std::size_t j, const Eigen::Isometry3d& T_i_j,
                               const PoseInformation& info) {
  if (i >= poses_.size() || j >= poses_.size() || i == j) {
    return InvalidArgument("pose graph: relative factor between unknown or identical nodes");
  }
  if (!T_i_j.matrix().allFinite()) return InvalidArgument("pose graph: non-finite relative pose");
  FLEETMAP_ASSIGN_OR_RETURN(Matrix6d s, whitening(info));
  relatives_.push_back({i, j, T_i_j, s});
  return Status::Ok();
}

Status PoseGraph::add_prior(std::size_t i, const Eigen::Isometry3d& T_map_i, const PoseInformation& info) {
  if (i >= poses_.size()) return InvalidArgument("pose graph: prior on an unknown node");
  if (!T_map_i.matrix().allFinite()) return InvalidArgument("pose graph: non-finite prior pose");
  FLEETMAP_ASSIGN_OR_RETURN(Matrix6d s, whitening(info));
  priors_.push_back({i, T_map_i, s});
  return Status::Ok();
}

double PoseGraph::cost(const std::vector<Eigen::Isometry3d>& poses) const {
  double c = 0.0;
  for (const Relative& e : relatives_) c += (e.sqrt_info * relative_residual(e.Z, poses[e.i], poses[e.j])).squaredNorm();
  for (const Prior& p : priors_) c += (p.sqrt_info * prior_residual(p.Z, poses[p.i])).squaredNorm();
  return 0.5 * c;
}

Result<PoseGraphResult> PoseGraph::optimize(const PoseGraphSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (priors_.empty()) return FailedPrecondition("pose graph: no prior factor, the gauge is free");
  const std::size_t n = poses_.size();
  PoseGraphResult result;
  result.initial_cost = cost(poses_);
  double current = result.initial_cost;
  double lambda = settings.initial_lambda;
  std::vector<Eigen::Triplet<double>> triplets;
  Eigen::VectorXd b(6 * n);
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver;

  for (int it = 0; it < settings.max_iterations; ++it) {
    result.iterations = it + 1;
    triplets.clear();
    b.setZero();
    // Gauss-Newton normal equations H d = -b from the whitened residuals.
    for (const Relative& e : relatives_) {
      const Eigen::Isometry3d& Ti = poses_[e.i];
      const Eigen::Isometry3d& Tj = poses_[e.j];
      const Vector6d r = e.sqrt_info * relative_residual(e.Z, Ti, Tj);
      Matrix6d Ji, Jj;
      for (int k = 0; k < 6; ++k) {
        Ji.col(k) = e.sqrt_info * (relative_residual(e.Z, perturb(Ti, k, kStep), Tj) -
                                   relative_residual(e.Z, perturb(Ti, k, -kStep), Tj)) / (2.0 * kStep);
        Jj.col(k) = e.sqrt_info * (relative_residual(e.Z, Ti, perturb(Tj, k, kStep)) -
                                   relative_residual(e.Z, Ti, perturb(Tj, k, -kStep))) / (2.0 * kStep);
      }
      add_block(triplets, e.i, e.i, Ji.transpose() * Ji);
      add_block(triplets, e.j, e.j, Jj.transpose() * Jj);
      add_block(triplets, e.i, e.j, Ji.transpose() * Jj);
      add_block(triplets, e.j, e.i, Jj.transpose() * Ji);
      b.segment<6>(static_cast<Eigen::Index>(6 * e.i)) += Ji.transpose() * r;
      b.segment<6>(static_cast<Eigen::Index>(6 * e.j)) += Jj.transpose() * r;
    }
    for (const Prior& p : priors_) {
      const Eigen::Isometry3d& Ti = poses_[p.i];
      const Vector6d r = p.sqrt_info * prior_residual(p.Z, Ti);
      Matrix6d J;
      for (int k = 0; k < 6; ++k) {
        J.col(k) = p.sqrt_info * (prior_residual(p.Z, perturb(Ti, k, kStep)) -
                                  prior_residual(p.Z, perturb(Ti, k, -kStep))) / (2.0 * kStep);
      }
      add_block(triplets, p.i, p.i, J.transpose() * J);
      b.segment<6>(static_cast<Eigen::Index>(6 * p.i)) += J.transpose() * r;
    }
    Eigen::SparseMatrix<double> H(static_cast<Eigen::Index>(6 * n), static_cast<Eigen::Index>(6 * n));
    H.setFromTriplets(triplets.begin(), triplets.end());
    const Eigen::VectorXd diag = H.diagonal();

    // Levenberg-Marquardt: damp, try, accept on decrease, else damp harder.
    bool accepted = false;
    double max_step = 0.0;
    for (int attempt = 0; attempt < 10 && !accepted; ++attempt) {
      Eigen::SparseMatrix<double> A = H;
      for (Eigen::Index k = 0; k < A.rows(); ++k) A.coeffRef(k, k) += lambda * std::max(diag[k], 1e-9);
      solver.compute(A);
      if (solver.info() != Eigen::Success) {
        return FailedPrecondition("pose graph: singular normal equations (a node without factors?)");
      }
      const Eigen::VectorXd d = solver.solve(-b);
      if (!d.allFinite()) return FailedPrecondition("pose graph: the linear solve diverged");
      std::vector<Eigen::Isometry3d> trial(n);
      for (std::size_t i = 0; i < n; ++i) {
        trial[i] = poses_[i] * se3_exp(d.segment<6>(static_cast<Eigen::Index>(6 * i)));
      }
      const double c = cost(trial);
      if (c <= current) {
        poses_ = std::move(trial);
        current = c;
        lambda = std::max(lambda * 0.3, 1e-12);
        max_step = d.cwiseAbs().maxCoeff();
        accepted = true;
      } else {
        lambda *= 10.0;
      }
    }
    if (!accepted || max_step < settings.converged_step) {
      result.converged = true;  // no decrease left: at the minimum to numerical precision
      break;
    }
  }
  result.final_cost = current;
  for (const Relative& e : relatives_) {
    result.max_relative_residual_m = std::max(
        result.max_relative_residual_m, relative_residual(e.Z, poses_[e.i], poses_[e.j]).head<3>().norm());
  }
  for (const Prior& p : priors_) {
    result.max_prior_residual_m =
        std::max(result.max_prior_residual_m, prior_residual(p.Z, poses_[p.i]).head<3>().norm());
  }
  return result;
}

}  // namespace fleetmap
