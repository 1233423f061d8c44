// The least-squares core shared by LOAM's scan-to-scan and scan-to-map
// steps (Zhang & Singh 2014, Eqs. 2-3 for the distances, Section V-D for
// the robust, iteratively reweighted solve).
//
// A correspondence pairs a source point p (sensor frame) with a target
// line (point q, unit direction d) or plane (point q, unit normal n):
//     line:   r = (I - d d^T) (T p - q)    (3-vector, its norm is Eq. 2)
//     plane:  r = n^T (T p - q)            (Eq. 3)
// The increment (rho, phi) turns the sensor about its own position and then
// shifts it, R <- Exp(phi) R, t <- t + rho (axes of the target frame), so
// the Jacobian of T p is [I, -[R p]x]. Not T <- [Exp(phi) | rho] T, which
// turns about the frame's origin: a sensor d metres from the origin then
// has rotation and translation columns that differ by d x, and the normal
// matrix's smallest eigenvalue falls as 1/d^2 (on /work/data/sim800 it fell
// from 0.1 to 0.0003 over 200 m, the degeneracy remapping below froze the
// height/pitch mix at the prediction, and pitch ran away by 3 deg in
// 20 s). About the sensor, the conditioning is the scene's. Each Gauss-Newton step
// weights residuals with a Huber or Cauchy kernel (IRLS) and adds a
// Levenberg-Marquardt damping term.
//
// Degeneracy (Zhang, Kaess & Singh, "On degeneracy of optimization-based
// state estimation problems", ICRA 2016): directions of the normal matrix
// with eigenvalues below `degeneracy_eigenvalue` are not constrained by the
// geometry (a corridor along its axis); the step is projected onto the
// constrained directions (their "solution remapping") and the result
// reports the smallest eigenvalue.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fleetmap {

enum class RobustKernel { kNone, kHuber, kCauchy };

struct LoamCorrespondence {
  Eigen::Vector3f p_source = Eigen::Vector3f::Zero();
  Eigen::Vector3f q_target = Eigen::Vector3f::Zero();
  Eigen::Vector3f direction = Eigen::Vector3f::UnitZ();  // line direction or plane normal (unit)
  std::uint8_t kind = 0;                                 // kNone / kLine / kPlane
  static constexpr std::uint8_t kNone = 0, kLine = 1, kPlane = 2;
};

using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

struct NormalEquations {
  Matrix6d H = Matrix6d::Zero();
  Vector6d g = Vector6d::Zero();
  double cost = 0.0;  // robust cost
  int count = 0;      // valid correspondences
};

// Sums the weighted normal equations of all valid correspondences at T
// (parallel reduction; no allocation).
NormalEquations accumulate_normal_equations(const std::vector<LoamCorrespondence>& correspondences,
                                            const Eigen::Isometry3d& T, RobustKernel kernel, double kernel_scale_m);

struct SolveStep {
  Vector6d delta = Vector6d::Zero();  // (rho, phi)
  double min_eigenvalue = 0.0;        // of H, per correspondence
  Vector6d weakest_direction = Vector6d::Zero();  // its eigenvector (rho, phi)
  int degenerate_directions = 0;
  Matrix6d information = Matrix6d::Zero();  // H per correspondence (the lidar's alone)
  int prior_directions = 0;                 // directions taken from the prior
};

// A motion prior for the degenerate directions: `delta` is the increment
// that would take the current estimate onto the prior (same coordinates
// as SolveStep::delta); eigen-directions of H (per correspondence) below
// `eigenvalue` are stepped onto it instead of being solved or frozen.
struct StepPrior {
  Vector6d delta = Vector6d::Zero();
  double eigenvalue = 0.0;
};

// The damped, degeneracy-remapped step: solves (H + lambda diag(H)) delta = -g
// in the eigenbasis of H. Directions whose eigenvalue per correspondence is
// below degeneracy_eigenvalue are counted as degenerate; those below
// remap_eigenvalue (< 0: the same threshold) are dropped from the step.
// Counting and dropping differ on purpose: on a street the height is
// weakly but truly observed (ground is a fraction of the correspondences),
// and freezing it at the prediction lets height and pitch wander.
// With a prior, directions below prior->eigenvalue go to the prior (Zhang,
// Kaess & Singh 2016's remapping with an IMU prediction in place of the
// frozen last estimate: see loam_motion_prior.hpp).
SolveStep solve_step(const NormalEquations& eq, double lm_lambda, double degeneracy_eigenvalue,
                     double remap_eigenvalue = -1.0, const StepPrior* prior = nullptr);

// The increment taking T onto T_prior: translation difference and the
// rotation vector of R_prior R^T (apply_increment(delta, T) == T_prior).
Vector6d increment_towards(const Eigen::Isometry3d& T, const Eigen::Isometry3d& T_prior);

// The increment about the sensor: rotation Exp(phi) R, translation t + rho,
// the rotation re-projected onto SO(3).
Eigen::Isometry3d apply_increment(const Vector6d& delta, const Eigen::Isometry3d& T);

// T with its rotation block projected back onto SO(3) (through a unit
// quaternion). Every pose the odometry keeps across sweeps must go through
// this: Eigen's Isometry inverse() is a transpose, so a rotation that is off
// SO(3) by e comes out of T_prev^-1 * T_curr and T_prev * T_prev_curr off by
// 2e, and a pose chained that way each sweep doubles its rounding error
// every sweep (1e-16 reaches 1e-3 after ~45 sweeps, seen as a growing shear
// that reads as yaw drift).
Eigen::Isometry3d loam_orthonormalized(const Eigen::Isometry3d& T);

}  // namespace fleetmap
