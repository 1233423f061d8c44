#include "localizer/ndt_matcher.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <sstream>

namespace fleetmap {
namespace {

// Symmetric positive definite inverse with eigenvalues floored relative to
// the largest, and the Newton direction -H^-1 g built from |eigenvalues| so
// that it always descends (an indefinite H far from the optimum would
// otherwise point uphill along negative-curvature directions).
Matrix6d floored_inverse(const Matrix6d& hessian, bool absolute, double relative_floor) {
  Eigen::SelfAdjointEigenSolver<Matrix6d> solver(0.5 * (hessian + hessian.transpose()));
  Vector6d lambda = solver.eigenvalues();
  if (absolute) lambda = lambda.cwiseAbs();
  const double largest = std::max(lambda.cwiseAbs().maxCoeff(), 1e-12);
  const double floor = relative_floor * largest;
  for (int i = 0; i < 6; ++i) lambda(i) = std::max(lambda(i), floor);
  return solver.eigenvectors() * lambda.cwiseInverse().asDiagonal() * solver.eigenvectors().transpose();
}

// For the step only: curvature below this fraction of the largest is raised
// to it, so one nearly flat direction cannot take the whole (capped) step.
constexpr double kStepEigenvalueFloor = 1e-4;

}  // namespace

const char* ndt_termination_name(NdtTermination termination) {
  switch (termination) {
    case NdtTermination::kConverged: return "converged";
    case NdtTermination::kMaxIterations: return "max_iterations";
    case NdtTermination::kLineSearchFailed: return "line_search_failed";
    case NdtTermination::kEmptyTarget: return "empty_target";
    case NdtTermination::kNoValidSource: return "no_valid_source";
    case NdtTermination::kNoCorrespondences: return "no_correspondences";
  }
  return "unknown";
}

Status NdtMatcherSettings::validate() const {
  if (max_iterations < 1) return InvalidArgument("NDT max_iterations must be >= 1");
  if (!(translation_epsilon_m > 0.0) || !(rotation_epsilon_rad > 0.0)) {
    return InvalidArgument("NDT convergence thresholds must be > 0");
  }
  if (!(outlier_ratio > 0.0 && outlier_ratio < 1.0)) return InvalidArgument("NDT outlier_ratio must be in (0, 1)");
  if (!(max_step_translation_m > 0.0) || !(max_step_rotation_rad > 0.0)) {
    return InvalidArgument("NDT step limits must be > 0");
  }
  if (max_line_search_halvings < 0) return InvalidArgument("NDT max_line_search_halvings must be >= 0");
  if (!(armijo_c > 0.0 && armijo_c < 0.5)) return InvalidArgument("NDT armijo_c must be in (0, 0.5)");
  if (num_threads < 0) return InvalidArgument("NDT num_threads must be >= 0");
  if (!(newton_epsilon_scale >= 1.0 && newton_epsilon_scale <= 1e3)) {
    return InvalidArgument("NDT newton_epsilon_scale must be in [1, 1000]");
  }
  if (coarse_max_points < min_inliers) return InvalidArgument("NDT coarse_max_points must be >= min_inliers");
  if (!(coarse_epsilon_scale > 0.0)) return InvalidArgument("NDT coarse_epsilon_scale must be > 0");
  if (coarse_max_iterations < 1) return InvalidArgument("NDT coarse_max_iterations must be >= 1");
  if (!(coarse_skip_fraction >= 0.0) || !(coarse_skip_rotation_rad >= 0.0)) {
    return InvalidArgument("NDT coarse skip thresholds must be >= 0");
  }
  for (const NdtNeighbours mode : {neighbours, coarse_neighbours}) {
    const int n = static_cast<int>(mode);
    if (n != 1 && n != 7 && n != 27) return InvalidArgument("NDT neighbours must be 1, 7 or 27");
  }
  return Status::Ok();
}

NdtDegeneracy ndt_translation_degeneracy(const Matrix6d& hessian, double relative_threshold) {
  NdtDegeneracy out;
  const Eigen::Matrix3d H = 0.5 * (hessian.topLeftCorner<3, 3>() + hessian.topLeftCorner<3, 3>().transpose());
  if (!H.allFinite()) return out;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(H);
  out.eigenvalues = solver.eigenvalues();
  out.eigenvectors = solver.eigenvectors();
  const double largest = out.eigenvalues(2);
  if (!(largest > 0.0)) {
    out.degenerate_dims = 3;  // no curvature at all: nothing is constrained
    return out;
  }
  while (out.degenerate_dims < 2 && out.eigenvalues(out.degenerate_dims) < relative_threshold * largest) {
    ++out.degenerate_dims;
  }
  return out;
}

Matrix6d inflate_degenerate_translation(const Matrix6d& covariance, const NdtDegeneracy& degeneracy, double min_std_m) {
  Matrix6d out = covariance;
  const double min_variance = min_std_m * min_std_m;
  for (int i = 0; i < degeneracy.degenerate_dims; ++i) {
    Vector6d v = Vector6d::Zero();
    v.head<3>() = degeneracy.eigenvectors.col(i);
    const double variance = v.dot(out * v);
    if (variance < min_variance) out.noalias() += (min_variance - variance) * v * v.transpose();
  }
  return out;
}

Eigen::Isometry3d apply_ndt_increment(const Eigen::Isometry3d& T, const Vector6d& delta) {
  const Eigen::Vector3d w = delta.tail<3>();
  const double angle = w.norm();
  const Eigen::Matrix3d dR =
      angle > 0.0 ? Eigen::AngleAxisd(angle, w / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = dR * T.linear();
  out.translation() = T.translation() + delta.head<3>();
  return out;
}

NdtGaussFit ndt_gauss_fit(double outlier_ratio, double resolution_m) {
  // Magnusson 2009, eq. 6.7-6.8: a Gaussian through the mixture of a normal
  // distribution (weight c1) and a uniform outlier density (c2).
  const double c1 = 10.0 * (1.0 - outlier_ratio);
  const double c2 = outlier_ratio / (resolution_m * resolution_m * resolution_m);
  const double d3 = -std::log(c2);
  NdtGaussFit fit;
  fit.d1 = -std::log(c1 + c2) - d3;
  fit.d2 = -2.0 * std::log((-std::log(c1 * std::exp(-0.5) + c2) - d3) / fit.d1);
  return fit;
}

NdtMatcher::NdtMatcher(const NdtMatcherSettings& settings)
    : settings_(settings), arena_(settings.num_threads > 0 ? settings.num_threads : tbb::task_arena::automatic) {}

Result<std::unique_ptr<NdtMatcher>> NdtMatcher::create(const NdtMatcherSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  return std::unique_ptr<NdtMatcher>(new NdtMatcher(settings));
}

Result<NdtResult> NdtMatcher::align(const NdtTarget& target, const std::vector<Eigen::Vector3f>& source_points,
                                    const Eigen::Isometry3d& T_target_source_guess) {
  if (!settings_.coarse_to_fine || target.coarse_levels().empty()) {
    auto result = align_level(target, source_points, T_target_source_guess,
                              LevelSettings{1.0, settings_.neighbours, settings_.max_iterations});
    if (result.ok()) result->level_elapsed_s[0] = result->elapsed_s;
    return result;
  }
  levels_.clear();
  for (const auto& level : target.coarse_levels()) levels_.push_back(level.get());
  levels_.push_back(&target);
  return align(levels_, source_points, T_target_source_guess);
}

const std::vector<Eigen::Vector3f>& NdtMatcher::coarse_subsample(const std::vector<Eigen::Vector3f>& source_points) {
  const std::size_t n = source_points.size();
  const std::size_t stride =
      std::max<std::size_t>(1, (n + settings_.coarse_max_points - 1) / settings_.coarse_max_points);
  coarse_source_.clear();
  for (std::size_t i = stride / 2; i < n; i += stride) coarse_source_.push_back(source_points[i]);
  return coarse_source_;
}

Result<NdtResult> NdtMatcher::align(const std::vector<const NdtTarget*>& coarse_to_fine,
                                    const std::vector<Eigen::Vector3f>& source_points,
                                    const Eigen::Isometry3d& T_target_source_guess) {
  if (coarse_to_fine.empty()) return InvalidArgument("NDT coarse-to-fine alignment needs at least one target");
  for (const NdtTarget* level : coarse_to_fine) {
    if (!level) return InvalidArgument("NDT coarse-to-fine alignment: null target");
  }
  if (!T_target_source_guess.matrix().allFinite()) return InvalidArgument("NDT initial guess is not finite");
  const auto start = std::chrono::steady_clock::now();
  const double finest_resolution_m = coarse_to_fine.back()->resolution_m();
  const std::vector<Eigen::Vector3f>& coarse_source =
      coarse_to_fine.size() > 1 && source_points.size() > settings_.coarse_max_points ? coarse_subsample(source_points)
                                                                                      : source_points;
  Eigen::Isometry3d guess = T_target_source_guess;
  int iterations = 0;
  std::array<double, 4> level_elapsed_s{};
  for (std::size_t i = 0; i + 1 < coarse_to_fine.size(); ++i) {
    const NdtTarget& level = *coarse_to_fine[i];
    const double ratio = level.resolution_m() / finest_resolution_m;
    const LevelSettings coarse_settings{settings_.coarse_epsilon_scale * ratio, settings_.coarse_neighbours,
                                        settings_.coarse_max_iterations, settings_.coarse_scale_steps ? ratio : 1.0};
    FLEETMAP_ASSIGN_OR_RETURN(NdtResult coarse, align_level(level, coarse_source, guess, coarse_settings));
    iterations += coarse.iterations;
    level_elapsed_s[std::min<std::size_t>(i, level_elapsed_s.size() - 1)] += coarse.elapsed_s;
    // A level that could not match (an empty coarse window) or that left
    // the map leaves the guess; any other progress is kept.
    if (coarse.iterations == 0 || coarse.termination == NdtTermination::kNoCorrespondences) continue;
    const Eigen::Isometry3d moved = guess.inverse() * coarse.T_target_source;
    guess = coarse.T_target_source;
    // Early exit: this level barely moved the pose, so the guess already
    // sat in its basin and, being coarse-consistent, in the finer ones:
    // go straight to the finest level.
    const double next_resolution_m = coarse_to_fine[i + 1]->resolution_m();
    if (coarse.converged && moved.translation().norm() < settings_.coarse_skip_fraction * next_resolution_m &&
        Eigen::AngleAxisd(moved.linear()).angle() < settings_.coarse_skip_rotation_rad) {
      break;
    }
  }
  FLEETMAP_ASSIGN_OR_RETURN(NdtResult result,
                            align_level(*coarse_to_fine.back(), source_points, guess,
                                        LevelSettings{1.0, settings_.neighbours, settings_.max_iterations}));
  result.iterations += iterations;
  level_elapsed_s[std::min<std::size_t>(coarse_to_fine.size() - 1, level_elapsed_s.size() - 1)] += result.elapsed_s;
  result.level_elapsed_s = level_elapsed_s;
  result.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

Result<NdtResult> NdtMatcher::align_level(const NdtTarget& target, const std::vector<Eigen::Vector3f>& source_points,
                                          const Eigen::Isometry3d& T_target_source_guess, const LevelSettings& level) {
  const double epsilon_scale = level.epsilon_scale;
  const NdtNeighbours neighbours = level.neighbours;
  const auto start = std::chrono::steady_clock::now();
  if (!T_target_source_guess.matrix().allFinite()) return InvalidArgument("NDT initial guess is not finite");

  NdtResult result;
  result.T_target_source = T_target_source_guess;
  auto finish = [&](NdtTermination termination, std::string reason) {
    result.termination = termination;
    result.converged = termination == NdtTermination::kConverged;
    result.reason = std::move(reason);
    result.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return result;
  };
  if (target.empty()) return finish(NdtTermination::kEmptyTarget, "the NDT target has no cells (no map loaded here?)");

  cell_cache_.reset(target, source_points.size(), static_cast<std::size_t>(neighbours));
  CellCache* cache = &cell_cache_;
  NdtEvaluation current = evaluate_with(target, source_points, result.T_target_source, true, neighbours, cache);
  auto record = [&](const NdtEvaluation& eval) {
    result.score = -eval.cost;
    result.num_points = eval.num_points;
    result.num_inliers = eval.num_inliers;
    result.inlier_fraction =
        eval.num_points > 0 ? static_cast<double>(eval.num_inliers) / static_cast<double>(eval.num_points) : 0.0;
    result.hessian = eval.hessian;
  };
  record(current);
  if (current.num_points == 0) return finish(NdtTermination::kNoValidSource, "the source has no finite points");
  if (current.num_inliers < settings_.min_inliers) {
    std::ostringstream message;
    message << current.num_inliers << " of " << current.num_points
            << " source points lie near a target cell at the initial guess (need " << settings_.min_inliers << ")";
    return finish(NdtTermination::kNoCorrespondences, message.str());
  }

  NdtTermination termination = NdtTermination::kMaxIterations;
  std::string reason = "still moving after max_iterations";
  for (int iteration = 0; iteration < level.max_iterations; ++iteration) {
    // Newton direction first (Magnusson alg. 2, line 14: solve H dp = -g);
    // if the line search finds no decrease along it (the quadratic model is
    // poor far from the optimum), the steepest-descent direction second.
    auto capped = [&](Vector6d d) {
      // Trust caps: scale the whole step so it stays in the region where the
      // model is believable. Steepest descent takes the full capped length.
      const double t_norm = std::max(d.head<3>().norm(), 1e-300), r_norm = std::max(d.tail<3>().norm(), 1e-300);
      const double cap = std::min(level.step_scale * settings_.max_step_translation_m / t_norm,
                                  settings_.max_step_rotation_rad / r_norm);
      return Vector6d(d * std::min(1.0, cap));
    };
    const Vector6d newton =
        capped(-floored_inverse(current.hessian, /*absolute=*/true, kStepEigenvalueFloor) * current.gradient);
    const Vector6d steepest = [&] {
      const Vector6d d = -current.gradient;
      const double t_norm = std::max(d.head<3>().norm(), 1e-300), r_norm = std::max(d.tail<3>().norm(), 1e-300);
      return Vector6d(d * std::min(level.step_scale * settings_.max_step_translation_m / t_norm,
                                   settings_.max_step_rotation_rad / r_norm));
    }();

    // Backtracking line search with the Armijo sufficient-decrease test
    // (Nocedal & Wright, alg. 3.1). The full step is tried with derivatives,
    // since near the optimum it is accepted and they are needed next anyway.
    Vector6d step = newton;
    double alpha = 1.0;
    NdtEvaluation trial;
    bool accepted = false;
    for (int direction = 0; direction < 2 && !accepted; ++direction) {
      step = direction == 0 ? newton : steepest;
      const double slope = current.gradient.dot(step);  // < 0: a descent direction
      alpha = 1.0;
      trial = evaluate_with(target, source_points, apply_ndt_increment(result.T_target_source, step), true, neighbours,
                            cache);
      accepted = trial.cost <= current.cost + settings_.armijo_c * alpha * slope;
      for (int h = 0; !accepted && h < settings_.max_line_search_halvings; ++h) {
        alpha *= 0.5;
        const NdtEvaluation cheap = evaluate_with(
            target, source_points, apply_ndt_increment(result.T_target_source, alpha * step), false, neighbours, cache);
        if (cheap.cost <= current.cost + settings_.armijo_c * alpha * slope) {
          accepted = true;
          trial = evaluate_with(target, source_points, apply_ndt_increment(result.T_target_source, alpha * step), true,
                                neighbours, cache);
        }
      }
      // Near the minimum a tiny Newton step that cannot decrease f means
      // convergence: no need to try the gradient.
      if (!accepted && newton.head<3>().norm() < 10.0 * epsilon_scale * settings_.translation_epsilon_m &&
          newton.tail<3>().norm() < 10.0 * epsilon_scale * settings_.rotation_epsilon_rad) {
        break;
      }
    }
    const Vector6d taken = alpha * step;
    const bool full_newton = accepted && alpha == 1.0 && step == newton;
    const double tiny_scale = epsilon_scale * (full_newton ? settings_.newton_epsilon_scale : 1.0);
    const bool tiny = taken.head<3>().norm() < tiny_scale * settings_.translation_epsilon_m &&
                      taken.tail<3>().norm() < tiny_scale * settings_.rotation_epsilon_rad;
    if (!accepted) {
      // No decrease along a descent direction: at the minimum to numerical
      // precision when the step is already tiny, a failure otherwise.
      if (newton.head<3>().norm() < 10.0 * epsilon_scale * settings_.translation_epsilon_m &&
          newton.tail<3>().norm() < 10.0 * epsilon_scale * settings_.rotation_epsilon_rad) {
        termination = NdtTermination::kConverged;
        reason = "no further decrease at the minimum";
      } else {
        termination = NdtTermination::kLineSearchFailed;
        reason = "no decrease along the Newton or the steepest-descent direction";
      }
      break;
    }
    result.T_target_source = apply_ndt_increment(result.T_target_source, taken);
    result.iterations = iteration + 1;
    current = trial;
    record(current);
    if (current.num_inliers < settings_.min_inliers) {
      termination = NdtTermination::kNoCorrespondences;
      reason = "the estimate left the map";
      break;
    }
    if (tiny) {
      termination = NdtTermination::kConverged;
      reason = "step below the thresholds";
      break;
    }
  }
  result.covariance = floored_inverse(result.hessian, /*absolute=*/false, 1e-12);
  return finish(termination, reason);
}

}  // namespace fleetmap
