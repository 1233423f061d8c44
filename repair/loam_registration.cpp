#include "repair/loam_registration.hpp"

#include <cmath>

#include <Eigen/Eigenvalues>
#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include "repair/loam_deskew.hpp"

namespace fleetmap {
namespace {

double robust_weight(double r, RobustKernel kernel, double scale) {
  switch (kernel) {
    case RobustKernel::kNone:
      return 1.0;
    case RobustKernel::kHuber:
      return r <= scale ? 1.0 : scale / r;
    case RobustKernel::kCauchy:
      return 1.0 / (1.0 + (r / scale) * (r / scale));
  }
  return 1.0;
}

double robust_cost(double r, RobustKernel kernel, double scale) {
  switch (kernel) {
    case RobustKernel::kNone:
      return 0.5 * r * r;
    case RobustKernel::kHuber:
      return r <= scale ? 0.5 * r * r : scale * (r - 0.5 * scale);
    case RobustKernel::kCauchy:
      return 0.5 * scale * scale * std::log1p((r / scale) * (r / scale));
  }
  return 0.0;
}

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

}  // namespace

NormalEquations accumulate_normal_equations(const std::vector<LoamCorrespondence>& correspondences,
                                            const Eigen::Isometry3d& T, RobustKernel kernel, double kernel_scale_m) {
  return tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, correspondences.size(), 256), NormalEquations{},
      [&](const tbb::blocked_range<std::size_t>& range, NormalEquations acc) {
        for (std::size_t i = range.begin(); i != range.end(); ++i) {
          const LoamCorrespondence& c = correspondences[i];
          if (c.kind == LoamCorrespondence::kNone) continue;
          const Eigen::Vector3d Rp = T.linear() * c.p_source.cast<double>();
          const Eigen::Vector3d diff = Rp + T.translation() - c.q_target.cast<double>();
          const Eigen::Vector3d d = c.direction.cast<double>();
          Eigen::Matrix<double, 3, 6> J_point;
          J_point.leftCols<3>().setIdentity();
          J_point.rightCols<3>() = -skew(Rp);  // about the sensor (see the header)
          if (c.kind == LoamCorrespondence::kPlane) {
            const double r = d.dot(diff);
            const Eigen::Matrix<double, 1, 6> J = d.transpose() * J_point;
            const double w = robust_weight(std::abs(r), kernel, kernel_scale_m);
            acc.H.noalias() += w * J.transpose() * J;
            acc.g.noalias() += w * J.transpose() * r;
            acc.cost += robust_cost(std::abs(r), kernel, kernel_scale_m);
          } else {
            const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
            const Eigen::Vector3d r = P * diff;
            const Eigen::Matrix<double, 3, 6> J = P * J_point;
            const double rn = r.norm();
            const double w = robust_weight(rn, kernel, kernel_scale_m);
            acc.H.noalias() += w * J.transpose() * J;
            acc.g.noalias() += w * J.transpose() * r;
            acc.cost += robust_cost(rn, kernel, kernel_scale_m);
          }
          ++acc.count;
        }
        return acc;
      },
      [](NormalEquations a, const NormalEquations& b) {
        a.H += b.H;
        a.g += b.g;
        a.cost += b.cost;
        a.count += b.count;
        return a;
      });
}

SolveStep solve_step(const NormalEquations& eq, double lm_lambda, double degeneracy_eigenvalue,
                     double remap_eigenvalue, const StepPrior* prior) {
  if (remap_eigenvalue < 0.0) remap_eigenvalue = degeneracy_eigenvalue;
  SolveStep step;
  if (eq.count == 0) return step;
  const Matrix6d H = eq.H / eq.count;
  const Vector6d g = eq.g / eq.count;
  const Eigen::SelfAdjointEigenSolver<Matrix6d> solver(H);
  const Vector6d eigenvalues = solver.eigenvalues();  // ascending
  const Matrix6d& V = solver.eigenvectors();
  step.min_eigenvalue = eigenvalues(0);
  step.weakest_direction = V.col(0);
  step.information = H;
  const Vector6d prior_eigen = prior != nullptr ? Vector6d(V.transpose() * prior->delta) : Vector6d::Zero();
  // Damping in the eigenbasis: (lambda_i (1 + lm)) delta_i = -(V^T g)_i.
  const Vector6d g_eigen = V.transpose() * g;
  Vector6d delta_eigen = Vector6d::Zero();
  for (int i = 0; i < 6; ++i) {
    if (eigenvalues(i) < degeneracy_eigenvalue) ++step.degenerate_directions;
    if (prior != nullptr && eigenvalues(i) < prior->eigenvalue) {
      delta_eigen(i) = prior_eigen(i);  // the lidar cannot see this way: take the prior's motion
      ++step.prior_directions;
      continue;
    }
    if (eigenvalues(i) < remap_eigenvalue) continue;  // unconstrained: keep the prior (solution remapping)
    delta_eigen(i) = -g_eigen(i) / (eigenvalues(i) * (1.0 + lm_lambda));
  }
  step.delta = V * delta_eigen;
  return step;
}

Vector6d increment_towards(const Eigen::Isometry3d& T, const Eigen::Isometry3d& T_prior) {
  Vector6d delta;
  delta.head<3>() = T_prior.translation() - T.translation();
  delta.tail<3>() = loam_so3_log(T_prior.linear() * T.linear().transpose());
  return delta;
}

Eigen::Isometry3d apply_increment(const Vector6d& delta, const Eigen::Isometry3d& T) {
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = loam_so3_exp(delta.tail<3>()) * T.linear();
  out.translation() = T.translation() + delta.head<3>();
  return loam_orthonormalized(out);
}

Eigen::Isometry3d loam_orthonormalized(const Eigen::Isometry3d& T) {
  Eigen::Isometry3d out = T;
  out.linear() = Eigen::Quaterniond(T.linear()).normalized().toRotationMatrix();
  return out;
}

}  // namespace fleetmap
