// NdtMatcher: point-to-distribution NDT scan matching (Biber & Strasser 2003;
// Magnusson 2009, "The three-dimensional normal-distributions transform",
// chapter 6), with analytic gradient and Hessian and Newton steps safeguarded
// by a backtracking (Armijo) line search.
//
// Cost (Magnusson eq. 6.9-6.10): for each source point x_k transformed into
// the target frame and each cell (mu, C^-1) of the neighbouring voxels,
//   f += d1 * exp(-d2/2 * q^T C^-1 q),   q = T x_k - mu,
// with d1 < 0, d2 > 0 from the outlier ratio (eq. 6.8). Minimising f is
// maximising the reported `score` = -f.
//
// Parametrisation: instead of Magnusson's Euler angles (eq. 6.17-6.21) the
// increment delta = (v, w) acts on the current estimate T = (R, t) as
//   R <- Exp(w) R,  t <- t + v,
// i.e. translation in target axes and a rotation about the sensor origin in
// target axes. Then dx/dv = I, dx/dw = -[R p]x and the only second
// derivatives are d2x/dw_i dw_j = 1/2 (e_i x (e_j x Rp) + e_j x (e_i x Rp)):
// the same structure as Magnusson's eq. 6.19/6.21 without the Euler
// singularities, and rotation decoupled from translation because the pivot is
// the sensor, not the (possibly distant) frame origin.
//
// Thread safety: an NdtMatcher may be used by one thread at a time; it runs
// its parallel loops in its own tbb::task_arena of settings.num_threads.
#pragma once

#include <tbb/task_arena.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "localizer/ndt_target.hpp"
#include "storage/status.hpp"

namespace fleetmap {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// Which voxels a point is scored against: its own, plus the 6 face
// neighbours (7, ndt_omp's DIRECT7), or the whole 3x3x3 block (27).
enum class NdtNeighbours { kOne = 1, kSeven = 7, kTwentySeven = 27 };

struct NdtMatcherSettings {
  NdtNeighbours neighbours = NdtNeighbours::kSeven;
  // Coarse-to-fine (Magnusson 2009 section 6.3.1; Stoyanov et al. 2012,
  // "Fast and accurate scan registration through minimization of the
  // distance between compact 3D NDT representations"): when the target
  // carries coarse levels (NdtTarget::coarse_levels), align(target, ...)
  // runs them first. The settings below only act on those coarse levels;
  // the finest level always uses all source points, `neighbours` and the
  // thresholds above, so the final accuracy is the single-level one.
  bool coarse_to_fine = true;
  // Coarse levels have few cells: the whole 3x3x3 block smooths their cost
  // and widens the basin (7 there lost 3 of 20 basin starts on the
  // simulated street, 1 lost 11).
  NdtNeighbours coarse_neighbours = NdtNeighbours::kTwentySeven;
  // A coarse cell averages many source points' worth of surface: several
  // hundred points, taken evenly from the (voxel-ordered) source, fix the
  // coarse pose about as well as thousands at a fraction of the cost (on the
  // street, 800 kept all 20 basin starts, 400 lost one, 200 six).
  std::size_t coarse_max_points = 800;
  // Coarse levels stop at the thresholds times this factor times their
  // resolution ratio: only the finest level converges tightly.
  double coarse_epsilon_scale = 4.0;
  int coarse_max_iterations = 30;
  // Coarse levels may scale the translation step cap by their resolution
  // ratio. Off: the longer steps overshot into other minima on the street.
  bool coarse_scale_steps = false;
  // Early exit (tracking): when a coarse level moves the pose less than this
  // fraction of the next level's resolution (and less than
  // coarse_skip_rotation_rad), the guess was already inside the finer
  // basins and the remaining coarse levels are skipped.
  double coarse_skip_fraction = 0.1;
  double coarse_skip_rotation_rad = 0.02;
  int max_iterations = 30;
  // Converged when an accepted step moves less than both thresholds.
  double translation_epsilon_m = 1e-3;
  double rotation_epsilon_rad = 1e-4;
  // A full Newton step (the line search accepted it undamped) converges when
  // below this many times the thresholds: near the minimum Newton's error
  // shrinks quadratically (Nocedal & Wright, thm. 3.5), so what is left
  // after a step of a few millimetres is far below the thresholds and the
  // confirming iteration (one more evaluation of every point) is saved.
  // 1: every step must be below the thresholds (the localizer's behaviour).
  double newton_epsilon_scale = 1.0;
  // Expected fraction of source points with no counterpart in the map
  // (Magnusson eq. 6.7; PCL's default 0.55).
  double outlier_ratio = 0.55;
  // Trust caps on one Newton step; longer steps are scaled down as a whole.
  double max_step_translation_m = 0.5;
  double max_step_rotation_rad = 0.1;
  // Backtracking: halve the step up to this many times until the Armijo
  // condition f(a) <= f(0) + c * a * g^T d holds.
  int max_line_search_halvings = 8;
  double armijo_c = 1e-4;
  // Fewer source points with a cell than this: no correspondences.
  std::size_t min_inliers = 10;
  // Worker threads for the per-point loops; 0 means TBB's default.
  int num_threads = 0;
  // The per-(point, cell) terms (Mahalanobis form, exp, the 3x3 sums) in
  // float over vectorised batches, summed in double; false: all in double
  // (the reference the float kernel is tested against, and what a finite-
  // difference check of the derivatives needs). The two agree to about 1e-6
  // relative in cost and derivatives; poses after a match to well under a
  // millimetre.
  bool float_kernel = true;

  Status validate() const;
};

enum class NdtTermination {
  kConverged,          // step below the thresholds (or no further decrease possible at the minimum)
  kMaxIterations,      // still moving after max_iterations
  kLineSearchFailed,   // no decrease along the Newton direction
  kEmptyTarget,        // the target has no cells
  kNoValidSource,      // the source has no finite points
  kNoCorrespondences,  // too few source points near any cell at the current pose
};
const char* ndt_termination_name(NdtTermination termination);

struct NdtResult {
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  bool converged = false;
  NdtTermination termination = NdtTermination::kMaxIterations;
  std::string reason;           // human-readable detail of the termination
  int iterations = 0;           // Newton steps taken
  double score = 0.0;           // -f at the result (higher is better)
  std::size_t num_points = 0;   // finite source points
  std::size_t num_inliers = 0;  // points that found at least one cell
  double inlier_fraction = 0.0;
  // Hessian of f with respect to the increment (v, w) at the result, and its
  // inverse (eigenvalues floored so it is symmetric positive definite). f is
  // Magnusson's approximation of the negative log-likelihood (eq. 6.8), so
  // H^-1 is its Laplace covariance; scan points are not independent, so a
  // filter should inflate it.
  Matrix6d hessian = Matrix6d::Zero();
  Matrix6d covariance = Matrix6d::Identity();
  double elapsed_s = 0.0;
  // Wall time per level of a coarse-to-fine match, coarsest first (levels
  // past the fourth are added to the last entry; a skipped level stays 0).
  std::array<double, 4> level_elapsed_s{};
};

// Cost, gradient and Hessian at one pose (exposed for tests and diagnostics).
struct NdtEvaluation {
  double cost = 0.0;  // f (negative; lower is better)
  Vector6d gradient = Vector6d::Zero();
  Matrix6d hessian = Matrix6d::Zero();
  std::size_t num_points = 0;
  std::size_t num_inliers = 0;
};

// Degeneracy of the translation part of a match (Zhang, Kaess & Singh 2016,
// "On degeneracy of optimization-based state estimation problems"): the
// eigen-decomposition of the translation block of the Hessian (the
// information of the match about the sensor position) and which of its
// eigen-directions are not constrained by the scene. A direction is
// degenerate when its eigenvalue is below `relative_threshold` times the
// largest one: on a street lined by two plain walls the curvature along the
// street is a few percent of the curvature across it (the far ends and the
// sampling texture of the 1 m cells), elsewhere it is 30-50 %.
struct NdtDegeneracy {
  Eigen::Vector3d eigenvalues = Eigen::Vector3d::Zero();       // ascending
  Eigen::Matrix3d eigenvectors = Eigen::Matrix3d::Identity();  // columns, map axes
  int degenerate_dims = 0;  // the first degenerate_dims eigen-directions are degenerate
};
NdtDegeneracy ndt_translation_degeneracy(const Matrix6d& hessian, double relative_threshold);

// The covariance of a match with every degenerate translation direction
// (ndt_translation_degeneracy) raised to at least min_std_m along it. The
// Hessian's own curvature there is mostly the texture of the voxel grid (a
// point on a wall is pulled towards the nearest cell mean in the wall's
// plane), which pins the match to its initial guess and would let a filter
// believe a guess it never checked; with the inflated variance the filter
// keeps its own (IMU) estimate along that direction instead, and a scene
// that does constrain it (an end wall in view) still corrects it. Adding
// (min_std² − vᵀΣv)·vvᵀ keeps the matrix symmetric positive definite.
Matrix6d inflate_degenerate_translation(const Matrix6d& covariance, const NdtDegeneracy& degeneracy, double min_std_m);

// Applies an increment (v, w) as described above: R <- Exp(w) R, t <- t + v.
Eigen::Isometry3d apply_ndt_increment(const Eigen::Isometry3d& T, const Vector6d& delta);

// Magnusson eq. 6.8: the Gaussian fit (d1, d2) to the outlier-mixture
// log-likelihood for a cell of side resolution_m.
struct NdtGaussFit {
  double d1 = 0.0;
  double d2 = 0.0;
};
NdtGaussFit ndt_gauss_fit(double outlier_ratio, double resolution_m);

class NdtMatcher {
 public:
  // kInvalidArgument for invalid settings.
  static Result<std::unique_ptr<NdtMatcher>> create(const NdtMatcherSettings& settings);

  const NdtMatcherSettings& settings() const { return settings_; }

  // Aligns source points (sensor frame) onto the target from an initial
  // guess, coarse to fine over the target's coarse levels when it has them
  // and settings.coarse_to_fine is set. Failures to match (empty target, no usable source points, no
  // correspondences) come back as a result with converged = false and the
  // termination reason, because a localizer handles them at run time;
  // kInvalidArgument only for a non-finite guess.
  Result<NdtResult> align(const NdtTarget& target, const std::vector<Eigen::Vector3f>& source_points,
                          const Eigen::Isometry3d& T_target_source_guess);

  // Coarse-to-fine (Magnusson 2009, section 6.3.1 "iterative subdivision"):
  // aligns on each target in turn, each starting where the previous one
  // ended, so a coarse grid widens the basin and the fine one sets the
  // accuracy. Every level but the last is a coarse level (see the coarse_*
  // settings). The result is the finest level's, with iterations summed over
  // levels. An empty list is kInvalidArgument.
  Result<NdtResult> align(const std::vector<const NdtTarget*>& coarse_to_fine,
                          const std::vector<Eigen::Vector3f>& source_points,
                          const Eigen::Isometry3d& T_target_source_guess);

  // f, and when with_derivatives its gradient and Hessian, at one pose.
  NdtEvaluation evaluate(const NdtTarget& target, const std::vector<Eigen::Vector3f>& source_points,
                         const Eigen::Isometry3d& T_target_source, bool with_derivatives);

 private:
  explicit NdtMatcher(const NdtMatcherSettings& settings);
  struct LevelSettings {
    double epsilon_scale = 1.0;
    NdtNeighbours neighbours = NdtNeighbours::kSeven;
    int max_iterations = 30;
    double step_scale = 1.0;  // translation step cap multiplier
  };
  Result<NdtResult> align_level(const NdtTarget& target, const std::vector<Eigen::Vector3f>& source_points,
                                const Eigen::Isometry3d& T_target_source_guess, const LevelSettings& level);
  // Every k-th point of the source, at most coarse_max_points, into coarse_source_.
  const std::vector<Eigen::Vector3f>& coarse_subsample(const std::vector<Eigen::Vector3f>& source_points);
  // Per source point: the packed key of the voxel it fell in last and the
  // indices of that voxel's neighbour cells (kNoCell where empty), valid for
  // one target, one source and one neighbourhood (one align_level call).
  struct CellCache {
    const NdtTarget* target = nullptr;
    std::size_t num_neighbours = 0;
    std::vector<std::uint64_t> keys;   // VoxelKey::kEmptyKey: not looked up yet
    std::vector<std::uint32_t> cells;  // num_neighbours per point
    void reset(const NdtTarget& t, std::size_t points, std::size_t neighbours);
  };
  // cache may be null (no reuse between calls).
  NdtEvaluation evaluate_with(const NdtTarget& target, const std::vector<Eigen::Vector3f>& source_points,
                              const Eigen::Isometry3d& T_target_source, bool with_derivatives, NdtNeighbours neighbours,
                              CellCache* cache);

  NdtMatcherSettings settings_;
  tbb::task_arena arena_;
  std::vector<Eigen::Vector3f> coarse_source_;  // reused: no allocation per scan once grown
  std::vector<const NdtTarget*> levels_;        // reused by align(target, ...)
  CellCache cell_cache_;                        // reused: grown once, reset per level
};

}  // namespace fleetmap
