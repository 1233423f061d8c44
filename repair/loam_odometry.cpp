#include "repair/loam_odometry.hpp"

#include <chrono>
#include <cmath>

#include <Eigen/Eigenvalues>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace fleetmap {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The motion scaled to a fraction s of its duration (constant twist,
// rotation and translation interpolated separately: fine over one sweep).
Eigen::Isometry3d scale_motion(const Eigen::Isometry3d& T, double s) {
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = loam_so3_exp(s * loam_so3_log(T.linear()));
  out.translation() = s * T.translation();
  return out;
}

// PCA of k points: centroid, eigenvalues ascending, eigenvectors as columns.
void pca(const Eigen::Vector3f* points, int k, Eigen::Vector3f& centroid, Eigen::Vector3f& eigenvalues,
         Eigen::Matrix3f& eigenvectors) {
  centroid.setZero();
  for (int i = 0; i < k; ++i) centroid += points[i];
  centroid /= static_cast<float>(k);
  Eigen::Matrix3f cov = Eigen::Matrix3f::Zero();
  for (int i = 0; i < k; ++i) {
    const Eigen::Vector3f d = points[i] - centroid;
    cov.noalias() += d * d.transpose();
  }
  cov /= static_cast<float>(k);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3f> solver;
  solver.computeDirect(cov);
  eigenvalues = solver.eigenvalues();
  eigenvectors = solver.eigenvectors();
}

constexpr int kMapNeighbours = 5;  // LOAM's mapping fits 5 nearest points

}  // namespace

Status LoamOdometryConfig::validate() const {
  FLEETMAP_RETURN_IF_ERROR(features.validate());
  if (!(sweep_duration_s > 0.0)) return InvalidArgument("loam odometry: sweep_duration_s must be > 0");
  if (scan_to_scan_iterations < 1 || scan_to_map_iterations < 0) {
    return InvalidArgument("loam odometry: need scan_to_scan_iterations >= 1 and scan_to_map_iterations >= 0");
  }
  if (!(scan_to_scan_nearest_m > 0.0) || !(scan_to_scan_neighbour_m > 0.0)) {
    return InvalidArgument("loam odometry: scan-to-scan search radii must be > 0");
  }
  if (scan_to_scan_ring_window < 1) return InvalidArgument("loam odometry: scan_to_scan_ring_window must be >= 1");
  if (!(map_cell_m > 0.0) || !(map_edge_spacing_m >= 0.0) || !(map_plane_spacing_m >= 0.0) ||
      !(map_radius_m > map_cell_m)) {
    return InvalidArgument("loam odometry: need map_cell_m > 0, spacings >= 0, map_radius_m > map_cell_m");
  }
  if (!(map_plane_fit_tolerance_m > 0.0) || !(map_line_eigen_ratio > 1.0)) {
    return InvalidArgument("loam odometry: need map_plane_fit_tolerance_m > 0 and map_line_eigen_ratio > 1");
  }
  if (!(map_line_min_vertical >= 0.0 && map_line_min_vertical <= 1.0)) {
    return InvalidArgument("loam odometry: map_line_min_vertical must be in [0, 1]");
  }
  if (!(degeneracy_remap_eigenvalue >= 0.0)) return InvalidArgument("loam odometry: degeneracy_remap_eigenvalue must be >= 0");
  if (!(kernel_scale_m > 0.0) || !(lm_lambda >= 0.0) || !(degeneracy_eigenvalue >= 0.0)) {
    return InvalidArgument("loam odometry: need kernel_scale_m > 0, lm_lambda >= 0, degeneracy_eigenvalue >= 0");
  }
  if (min_correspondences < 6) return InvalidArgument("loam odometry: min_correspondences must be >= 6");
  FLEETMAP_RETURN_IF_ERROR(gravity.validate());
  FLEETMAP_RETURN_IF_ERROR(motion_prior.validate());
  return Status::Ok();
}

Result<LoamOdometry> LoamOdometry::create(RingModel ring_model, LoamOdometryConfig config) {
  FLEETMAP_RETURN_IF_ERROR(config.validate());
  FLEETMAP_ASSIGN_OR_RETURN(LoamFeatureExtractor extractor, LoamFeatureExtractor::create(std::move(ring_model), config.features));
  return LoamOdometry(std::move(extractor), config);
}

LoamOdometry::LoamOdometry(LoamFeatureExtractor extractor, LoamOdometryConfig config)
    : extractor_(std::move(extractor)),
      config_(config),
      edge_map_(config.map_cell_m, config.map_edge_spacing_m),
      plane_map_(config.map_cell_m, config.map_plane_spacing_m),
      gravity_(config.gravity, config.T_lidar_imu),
      motion_filter_(config.motion_prior, config.T_lidar_imu) {
  motion_.set_identity();
}

void LoamOdometry::reset(const Eigen::Isometry3d& T_odom_lidar) {
  initialised_ = false;
  bootstrap_pending_ = false;
  T_lmap_initial_ = loam_orthonormalized(T_odom_lidar);
  T_lmap_prev_ = T_lmap_initial_;
  last_T_prev_curr_.setIdentity();
  last_dt_s_ = config_.sweep_duration_s;
  edge_map_.clear();
  plane_map_.clear();
  gravity_.reset();
  motion_filter_ = LoamMotionFilter(config_.motion_prior, config_.T_lidar_imu);
  prior_active_ = false;
  motion_.set_identity();
}

Eigen::Vector3d LoamOdometry::gravity_lmap() const {
  // Gravity points down the odom frame's z (the frame the alignment levels).
  return gravity_.T_odom_lmap().linear().transpose() * Eigen::Vector3d(0.0, 0.0, -config_.gravity.gravity_mps2);
}

bool LoamOdometry::set_sweep_motion(const Eigen::Isometry3d& T_prev_curr, double dt_s, double stamp_s,
                                    const std::vector<ImuSample>& imu) {
  if (!config_.deskew) {
    motion_.set_identity();
    return false;
  }
  // Velocity over the last interval, expressed in the current start frame.
  const Eigen::Vector3d velocity = T_prev_curr.linear().transpose() * T_prev_curr.translation() / dt_s;
  if (config_.use_imu && !imu.empty() &&
      motion_.set_from_imu(imu, stamp_s, config_.sweep_duration_s, config_.T_lidar_imu.linear(), velocity,
                           config_.gyro_bias_radps)
          .ok()) {
    return true;
  }
  Eigen::Isometry3d T_start_end = scale_motion(T_prev_curr, config_.sweep_duration_s / dt_s);
  T_start_end.translation() = velocity * config_.sweep_duration_s;
  // The duration was validated positive, so this cannot fail.
  (void)motion_.set_constant_velocity(T_start_end, config_.sweep_duration_s);
  return false;
}

Result<LoamResult> LoamOdometry::process(const LidarScan& scan, const std::vector<ImuSample>& imu) {
  const auto t_start = Clock::now();
  if (initialised_ && !(scan.stamp_s > last_stamp_s_)) {
    return InvalidArgument("loam odometry: sweep stamp " + std::to_string(scan.stamp_s) +
                           " does not follow the previous one " + std::to_string(last_stamp_s_));
  }
  LoamResult result;
  result.stamp_s = scan.stamp_s;
  FLEETMAP_RETURN_IF_ERROR(extractor_.extract(scan, features_));
  const bool use_gravity = config_.use_imu && config_.gravity.enabled;
  if (use_gravity) gravity_.add_imu(imu);
  result.sharp = features_.sharp.size();
  result.less_sharp = features_.less_sharp.size();
  result.flat = features_.flat.size();
  result.less_flat = features_.less_flat.size();
  result.features_ms = ms_since(t_start);
  if (features_.flat.size() + features_.sharp.size() < static_cast<std::size_t>(config_.min_correspondences)) {
    return FailedPrecondition("loam odometry: sweep at " + std::to_string(scan.stamp_s) + " has only " +
                              std::to_string(features_.flat.size() + features_.sharp.size()) + " features");
  }

  if (!initialised_) {
    result.imu_used = set_sweep_motion(Eigen::Isometry3d::Identity(), config_.sweep_duration_s, scan.stamp_s, imu);
    deskew_features(motion_, features_.less_sharp, src_less_sharp_);
    deskew_features(motion_, features_.less_flat, src_less_flat_);
    edge_map_.insert(src_less_sharp_, T_lmap_initial_);
    plane_map_.insert(src_less_flat_, T_lmap_initial_);
    build_target();
    first_features_ = features_;
    first_imu_ = imu;
    first_stamp_s_ = scan.stamp_s;
    bootstrap_pending_ = true;
    initialised_ = true;
    last_stamp_s_ = scan.stamp_s;
    T_lmap_prev_ = T_lmap_initial_;
    if (use_gravity) gravity_.update(scan.stamp_s, T_lmap_initial_);
    if (config_.motion_prior.enabled && config_.use_imu) motion_filter_.reset(scan.stamp_s, T_lmap_initial_.translation());
    result.first_scan = true;
    result.T_odom_lidar = T_lmap_initial_;
    result.T_sweep_start_end = motion_.T_start_end();
    result.total_ms = ms_since(t_start);
    return result;
  }

  const double dt = scan.stamp_s - last_stamp_s_;
  // Prediction: the last motion at constant velocity, rotation from the gyro.
  Eigen::Isometry3d T_prev_curr = scale_motion(last_T_prev_curr_, dt / last_dt_s_);
  if (config_.use_imu && !imu.empty()) {
    const auto R = integrate_gyro(imu, last_stamp_s_, scan.stamp_s, config_.T_lidar_imu.linear(),
                                  config_.gyro_bias_radps);
    if (R.ok()) T_prev_curr.linear() = *R;
  }
  // The IMU filter, propagated on a copy (committed only if the sweep
  // registers, so a refused sweep leaves the state as it was). Once it has
  // settled it predicts the translation and is the degenerate directions'
  // prior.
  LoamMotionFilter filter = motion_filter_;
  const bool filter_on = config_.motion_prior.enabled && config_.use_imu && !imu.empty() && filter.initialised();
  prior_active_ = false;
  if (filter_on) {
    filter.propagate(imu, scan.stamp_s, T_lmap_prev_.linear(), T_lmap_prev_.linear() * T_prev_curr.linear(),
                     gravity_lmap());
    if (filter.ready()) {
      prior_active_ = true;
      T_lmap_prior_.linear() = T_lmap_prev_.linear() * T_prev_curr.linear();
      T_lmap_prior_.translation() = filter.position_m();
      T_prev_curr = loam_orthonormalized(T_lmap_prev_.inverse() * T_lmap_prior_);
    }
  }
  result.prior_used = prior_active_;
  FLEETMAP_RETURN_IF_ERROR(register_sweep(scan.stamp_s, dt, imu, T_prev_curr, result));
  if (bootstrap_pending_) {
    // The first sweep went into the map de-skewed with no motion known (it
    // is skewed by a whole sweep's travel). Now that the motion is
    // estimated, de-skew it properly, rebuild the map from it and register
    // again; twice is enough for the estimate to settle.
    for (int pass = 0; pass < 2; ++pass) {
      rebuild_from_first_sweep(T_prev_curr, dt);
      FLEETMAP_RETURN_IF_ERROR(register_sweep(scan.stamp_s, dt, imu, T_prev_curr, result));
    }
    bootstrap_pending_ = false;
    first_imu_.clear();
  }
  // Chained every sweep: kept on SE(3) (see loam_orthonormalized).
  const Eigen::Isometry3d T_lmap_curr = loam_orthonormalized(T_lmap_prev_ * T_prev_curr);
  if (filter_on) {
    // LOAM's position teaches the filter only where the sweep constrains it.
    result.prior_measured_directions =
        filter.update_position(T_lmap_curr.translation(), translational_information(final_information_lmap_));
    motion_filter_ = filter;
    result.prior_velocity_mps = filter.velocity_mps();
    result.prior_accel_bias_mps2 = filter.accel_bias_mps2();
  }

  edge_map_.insert(src_less_sharp_, T_lmap_curr);
  plane_map_.insert(src_less_flat_, T_lmap_curr);
  edge_map_.remove_far(T_lmap_curr.translation(), config_.map_radius_m);
  plane_map_.remove_far(T_lmap_curr.translation(), config_.map_radius_m);
  build_target();

  last_T_prev_curr_ = T_prev_curr;
  last_dt_s_ = dt;
  last_stamp_s_ = scan.stamp_s;
  T_lmap_prev_ = T_lmap_curr;
  if (use_gravity) {
    const GravityUpdate g = gravity_.update(scan.stamp_s, T_lmap_curr);
    result.gravity_applied = g.applied;
    result.gravity_tilt_rad = g.tilt_rad;
  }
  result.T_odom_lmap = gravity_.T_odom_lmap();
  result.T_odom_lidar = loam_orthonormalized(result.T_odom_lmap * T_lmap_curr);
  result.T_prev_curr = T_prev_curr;
  result.T_sweep_start_end = motion_.T_start_end();
  result.total_ms = ms_since(t_start);
  return result;
}

Status LoamOdometry::register_sweep(double stamp_s, double dt, const std::vector<ImuSample>& imu,
                                    Eigen::Isometry3d& T_prev_curr, LoamResult& result) {
  const auto t_s2s = Clock::now();
  result.imu_used = set_sweep_motion(T_prev_curr, dt, stamp_s, imu);
  deskew_features(motion_, features_.sharp, src_sharp_);
  deskew_features(motion_, features_.flat, src_flat_);
  const SolveStep s2s = scan_to_scan(T_prev_curr, result);
  result.scan_to_scan_ms = ms_since(t_s2s);
  if (result.scan_to_scan_correspondences < config_.min_correspondences) {
    return FailedPrecondition("loam odometry: only " + std::to_string(result.scan_to_scan_correspondences) +
                              " scan-to-scan correspondences at " + std::to_string(stamp_s));
  }
  result.min_eigenvalue = s2s.min_eigenvalue;
  result.weakest_direction = s2s.weakest_direction;
  result.degenerate_directions = s2s.degenerate_directions;
  result.prior_directions = s2s.prior_directions;
  {
    // Scan-to-scan increments are in the previous sweep's axes: into lmap's.
    Matrix6d rotate = Matrix6d::Zero();
    rotate.topLeftCorner<3, 3>() = T_lmap_prev_.linear();
    rotate.bottomRightCorner<3, 3>() = T_lmap_prev_.linear();
    final_information_lmap_ = rotate * s2s.information * rotate.transpose();
  }

  // Re-de-skew with the estimated motion (the paper solves the de-skew and
  // the motion jointly; one re-projection after the solve is close).
  set_sweep_motion(T_prev_curr, dt, stamp_s, imu);
  deskew_features(motion_, features_.less_sharp, src_less_sharp_);
  deskew_features(motion_, features_.less_flat, src_less_flat_);

  // While bootstrapping, the map is the previous sweep alone: scan-to-map
  // would only repeat scan-to-scan with a poorer (PCA on sparse rings) fit.
  if (config_.scan_to_map && config_.scan_to_map_iterations > 0 && !bootstrap_pending_) {
    const auto t_s2m = Clock::now();
    Eigen::Isometry3d T_lmap_curr = T_lmap_prev_ * T_prev_curr;
    const SolveStep s2m = scan_to_map(T_lmap_curr, result);
    if (result.scan_to_map_correspondences >= config_.min_correspondences) {
      T_prev_curr = loam_orthonormalized(T_lmap_prev_.inverse() * T_lmap_curr);
      result.min_eigenvalue = s2m.min_eigenvalue;
      result.weakest_direction = s2m.weakest_direction;
      result.degenerate_directions = s2m.degenerate_directions;
      result.prior_directions = s2m.prior_directions;
      final_information_lmap_ = s2m.information;
      set_sweep_motion(T_prev_curr, dt, stamp_s, imu);
      deskew_features(motion_, features_.less_sharp, src_less_sharp_);
      deskew_features(motion_, features_.less_flat, src_less_flat_);
    }
    result.scan_to_map_ms = ms_since(t_s2m);
  }
  return Status::Ok();
}

void LoamOdometry::rebuild_from_first_sweep(const Eigen::Isometry3d& T_first_second, double dt) {
  // The current sweep's de-skewed buffers are recomputed by register_sweep;
  // borrow them to hold the first sweep's points meanwhile.
  set_sweep_motion(T_first_second, dt, first_stamp_s_, first_imu_);
  deskew_features(motion_, first_features_.less_sharp, src_less_sharp_);
  deskew_features(motion_, first_features_.less_flat, src_less_flat_);
  edge_map_.clear();
  plane_map_.clear();
  edge_map_.insert(src_less_sharp_, T_lmap_initial_);
  plane_map_.insert(src_less_flat_, T_lmap_initial_);
  target_edges_.build(src_less_sharp_);
  target_planes_.build(src_less_flat_);
  target_edge_rings_.resize(first_features_.less_sharp.size());
  for (std::size_t i = 0; i < first_features_.less_sharp.size(); ++i) target_edge_rings_[i] = first_features_.less_sharp[i].ring;
  target_plane_rings_.resize(first_features_.less_flat.size());
  for (std::size_t i = 0; i < first_features_.less_flat.size(); ++i) target_plane_rings_[i] = first_features_.less_flat[i].ring;
}

void LoamOdometry::build_target() {
  target_edges_.build(src_less_sharp_);
  target_planes_.build(src_less_flat_);
  target_edge_rings_.resize(features_.less_sharp.size());
  for (std::size_t i = 0; i < features_.less_sharp.size(); ++i) target_edge_rings_[i] = features_.less_sharp[i].ring;
  target_plane_rings_.resize(features_.less_flat.size());
  for (std::size_t i = 0; i < features_.less_flat.size(); ++i) target_plane_rings_[i] = features_.less_flat[i].ring;
}

void LoamOdometry::find_scan_to_scan_correspondences(const Eigen::Isometry3d& T) {
  const std::size_t n_edges = src_sharp_.size();
  correspondences_.resize(n_edges + src_flat_.size());
  const Eigen::Isometry3f Tf = T.cast<float>();
  const float nearest2 = static_cast<float>(config_.scan_to_scan_nearest_m * config_.scan_to_scan_nearest_m);
  const float neighbour2 = static_cast<float>(config_.scan_to_scan_neighbour_m * config_.scan_to_scan_neighbour_m);
  const int window = config_.scan_to_scan_ring_window;
  auto accept_any = [](std::uint32_t) { return true; };

  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, correspondences_.size(), 64),
                    [&](const tbb::blocked_range<std::size_t>& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      LoamCorrespondence& c = correspondences_[i];
      c.kind = LoamCorrespondence::kNone;
      const bool is_edge = i < n_edges;
      c.p_source = is_edge ? src_sharp_[i] : src_flat_[i - n_edges];
      const Eigen::Vector3f q = Tf * c.p_source;
      std::uint32_t j = 0, l = 0, m = 0;
      float d2 = 0.0f;
      if (is_edge) {
        // Eq. (2): the line through the nearest edge point j and the nearest
        // edge point l on a different, nearby ring.
        if (!target_edges_.nearest(q, nearest2, accept_any, j, d2)) continue;
        const int ring_j = target_edge_rings_[j];
        auto other_ring = [&](std::uint32_t idx) {
          const int r = target_edge_rings_[idx];
          return r != ring_j && std::abs(r - ring_j) <= window;
        };
        if (!target_edges_.nearest(q, neighbour2, other_ring, l, d2)) continue;
        const Eigen::Vector3f a = target_edges_.point(j);
        const Eigen::Vector3f ab = target_edges_.point(l) - a;
        if (ab.norm() < 1e-3f) continue;
        c.q_target = a;
        c.direction = ab.normalized();
        c.kind = LoamCorrespondence::kLine;
      } else {
        // Eq. (3): the plane through j, l on j's ring and m on a nearby ring.
        if (!target_planes_.nearest(q, nearest2, accept_any, j, d2)) continue;
        const int ring_j = target_plane_rings_[j];
        auto same_ring = [&](std::uint32_t idx) { return idx != j && target_plane_rings_[idx] == ring_j; };
        auto other_ring = [&](std::uint32_t idx) {
          const int r = target_plane_rings_[idx];
          return r != ring_j && std::abs(r - ring_j) <= window;
        };
        if (!target_planes_.nearest(q, neighbour2, same_ring, l, d2)) continue;
        if (!target_planes_.nearest(q, neighbour2, other_ring, m, d2)) continue;
        const Eigen::Vector3f a = target_planes_.point(j);
        const Eigen::Vector3f normal = (target_planes_.point(l) - a).cross(target_planes_.point(m) - a);
        if (normal.norm() < 1e-4f) continue;  // collinear: no plane
        c.q_target = a;
        c.direction = normal.normalized();
        c.kind = LoamCorrespondence::kPlane;
      }
    }
  });
}

void LoamOdometry::find_scan_to_map_correspondences(const Eigen::Isometry3d& T) {
  const std::size_t n_edges = src_less_sharp_.size();
  correspondences_.resize(n_edges + src_less_flat_.size());
  const Eigen::Isometry3f Tf = T.cast<float>();
  const float line_ratio = static_cast<float>(config_.map_line_eigen_ratio);
  const float plane_tol = static_cast<float>(config_.map_plane_fit_tolerance_m);
  const float plane_spread = static_cast<float>(config_.map_plane_min_spread_ratio);
  const float line_min_vertical = static_cast<float>(config_.map_line_min_vertical);

  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, correspondences_.size(), 64),
                    [&](const tbb::blocked_range<std::size_t>& range) {
    Eigen::Vector3f neighbours[kMapNeighbours];
    float dist2[kMapNeighbours];
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      LoamCorrespondence& c = correspondences_[i];
      c.kind = LoamCorrespondence::kNone;
      const bool is_edge = i < n_edges;
      c.p_source = is_edge ? src_less_sharp_[i] : src_less_flat_[i - n_edges];
      const Eigen::Vector3f q = Tf * c.p_source;
      const FeatureVoxelMap& map = is_edge ? edge_map_ : plane_map_;
      if (map.knn(q, kMapNeighbours, neighbours, dist2) < kMapNeighbours) continue;
      Eigen::Vector3f centroid, eigenvalues;
      Eigen::Matrix3f eigenvectors;
      pca(neighbours, kMapNeighbours, centroid, eigenvalues, eigenvectors);
      if (is_edge) {
        // A line: one dominant direction of spread (LOAM Section VI).
        if (!(eigenvalues(2) > line_ratio * eigenvalues(1))) continue;
        if (std::abs(eigenvectors(2, 2)) < line_min_vertical) continue;
        c.q_target = centroid;
        c.direction = eigenvectors.col(2);
        c.kind = LoamCorrespondence::kLine;
      } else {
        // A plane: spread in two directions, every neighbour on it.
        const Eigen::Vector3f normal = eigenvectors.col(0);
        // Five points along one ring arc (sparse rings on the ground) are a
        // line, whose "normal" is arbitrary: demand real 2-D spread.
        if (!(eigenvalues(1) > plane_spread * eigenvalues(2)) || !(eigenvalues(1) > 3.0f * eigenvalues(0))) continue;
        bool flat = true;
        for (int k = 0; k < kMapNeighbours && flat; ++k) flat = std::abs(normal.dot(neighbours[k] - centroid)) <= plane_tol;
        if (!flat) continue;
        c.q_target = centroid;
        c.direction = normal;
        c.kind = LoamCorrespondence::kPlane;
      }
    }
  });
}

namespace {

// Iteratively reweighted Gauss-Newton/LM with correspondences re-found
// before every step; shared by both registration stages.
// T_prior (same frame as T), if given, is the motion prior of the
// degenerate directions (loam_motion_prior.hpp).
template <typename Find>
SolveStep iterate_registration(Eigen::Isometry3d& T, int max_iterations, const LoamOdometryConfig& config,
                               const std::vector<LoamCorrespondence>& correspondences, Find&& find,
                               int& count_out, int& iterations_out, const Eigen::Isometry3d* T_prior) {
  SolveStep last;
  count_out = 0;
  iterations_out = 0;
  for (int it = 0; it < max_iterations; ++it) {
    find(T);
    const NormalEquations eq = accumulate_normal_equations(correspondences, T, config.kernel, config.kernel_scale_m);
    count_out = eq.count;
    iterations_out = it + 1;
    if (eq.count < config.min_correspondences) break;
    StepPrior prior;
    if (T_prior != nullptr) {
      prior.delta = increment_towards(T, *T_prior);
      prior.eigenvalue = config.motion_prior.prior_eigenvalue;
    }
    last = solve_step(eq, config.lm_lambda, config.degeneracy_eigenvalue, config.degeneracy_remap_eigenvalue,
                      T_prior != nullptr ? &prior : nullptr);
    T = apply_increment(last.delta, T);
    if (last.delta.head<3>().norm() < config.converged_translation_m &&
        last.delta.tail<3>().norm() < config.converged_rotation_rad) {
      break;
    }
  }
  return last;
}

}  // namespace

SolveStep LoamOdometry::scan_to_scan(Eigen::Isometry3d& T_prev_curr, LoamResult& result) {
  const Eigen::Isometry3d T_prev_prior = T_lmap_prev_.inverse() * T_lmap_prior_;
  return iterate_registration(
      T_prev_curr, config_.scan_to_scan_iterations, config_, correspondences_,
      [this](const Eigen::Isometry3d& T) { find_scan_to_scan_correspondences(T); },
      result.scan_to_scan_correspondences, result.scan_to_scan_iterations, prior_active_ ? &T_prev_prior : nullptr);
}

SolveStep LoamOdometry::scan_to_map(Eigen::Isometry3d& T_lmap_curr, LoamResult& result) {
  const SolveStep step = iterate_registration(
      T_lmap_curr, config_.scan_to_map_iterations, config_, correspondences_,
      [this](const Eigen::Isometry3d& T) { find_scan_to_map_correspondences(T); },
      result.scan_to_map_correspondences, result.scan_to_map_iterations, prior_active_ ? &T_lmap_prior_ : nullptr);
  result.scan_to_map_ground = result.scan_to_map_planes = result.scan_to_map_lines = 0;
  double ground_residual_sum_m = 0.0;
  for (const LoamCorrespondence& c : correspondences_) {
    if (c.kind == LoamCorrespondence::kLine) ++result.scan_to_map_lines;
    if (c.kind != LoamCorrespondence::kPlane) continue;
    ++result.scan_to_map_planes;
    if (std::abs(c.direction.z()) > 0.9f) {
      ++result.scan_to_map_ground;
      const Eigen::Vector3d q = T_lmap_curr * c.p_source.cast<double>();
      ground_residual_sum_m += std::abs(c.direction.cast<double>().dot(q - c.q_target.cast<double>()));
    }
  }
  if (result.scan_to_map_ground > 0) result.ground_mean_residual_m = ground_residual_sum_m / result.scan_to_map_ground;
  return step;
}

}  // namespace fleetmap
