// CloudAligner: `fleetmap align`'s pipeline for two whole clouds (a PCD pair,
// a scan onto a small map): the target's NDT levels built once, then per
// source cloud a voxel-grid downsample and a three-stage NDT match.
//
// Schedule (docs/performance.md, "fleetmap align"):
//  1. the coarse levels, composed from the fine statistics (one pass over the
//     target's points, all levels in one target frame), on a few hundred
//     source points with the 3x3x3 neighbourhood (NdtMatcher's coarse_*
//     settings): the convergence basin;
//  2. the fine level on a sparse copy of the source (every k-th point): the
//     pose to millimetres at a fraction of the full cost;
//  3. the fine level on the whole downsampled source from there: the final
//     answer, usually after one or two Newton steps. It is the single-level
//     match on all points, so stages 1-2 change how fast it is reached, not
//     where it ends (when they land in its basin).
// Coarse-to-fine is Magnusson 2009, section 6.3.1; matching a subsampled
// scan first and the full scan last is the usual multi-resolution
// registration schedule (e.g. KISS-ICP's adaptive voxel size is its
// single-stage form).
//
// Coordinates: the clouds may carry large (UTM-like) coordinates; the source
// is shifted by its centroid before it becomes float, the target is
// voxelised relative to a corner of its coarsest grid near its centroid,
// and the result is returned in the clouds' own coordinates.
//
// Thread safety: one thread at a time per CloudAligner (it owns an NdtMatcher).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <memory>
#include <vector>

#include "localizer/ndt_matcher.hpp"
#include "localizer/ndt_target.hpp"
#include "storage/status.hpp"

namespace fleetmap {

struct CloudAlignmentSettings {
  // The finest NDT level (the answer's) and its coarse levels as integer
  // multiples of it, coarsest first (NdtVoxelSettings::coarse_factors).
  double resolution_m = 1.0;
  std::vector<int> coarse_factors = {2};
  // Source voxel grid (stage 3), and how many of its points stages 1-2 use
  // (0 or at least the whole source: no sparse stage, stages 1-2 then run
  // on the whole downsampled source).
  double leaf_m = 0.2;
  std::size_t sparse_points = 1500;
  // Neighbourhood, thresholds and threads of the match (coarse_* settings
  // act on the coarse levels as in NdtMatcher).
  NdtMatcherSettings matcher = default_matcher();
  // Input limit: clouds with more points are refused (kInvalidArgument),
  // so one request cannot exhaust memory.
  std::size_t max_points = 50'000'000;

  Status validate() const;

  // NdtMatcherSettings{} except that a full Newton step below 10 times the
  // thresholds (1 cm, 1e-3 rad) converges: stage 3 starts millimetres from
  // its minimum, so its first Newton step lands there and the iteration
  // that would confirm it is not needed.
  static NdtMatcherSettings default_matcher() {
    NdtMatcherSettings s;
    s.newton_epsilon_scale = 10.0;
    return s;
  }
};

struct CloudAlignment {
  NdtResult ndt;  // the final stage's result; iterations summed over the stages
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();  // the clouds' own coordinates
  std::size_t source_points = 0;                                      // finite input points
  std::size_t source_points_downsampled = 0;                          // after leaf_m (stage 3)
  std::size_t sparse_points = 0;                                      // stages 1-2 (0: no sparse stage)
  int sparse_iterations = 0;                                          // stages 1-2
  int fine_iterations = 0;                                            // stage 3
  double downsample_s = 0.0;                                          // centroid shift, voxel grid and sparse copy
  double match_s = 0.0;                                               // stages 1-3
  double total_s = 0.0;                                               // downsample_s + match_s
};

class CloudAligner {
 public:
  // Builds the target's levels from its points (coordinates of the target
  // cloud). kInvalidArgument for invalid settings, an empty or too large
  // cloud, or coordinates outside the voxel key range.
  static Result<std::unique_ptr<CloudAligner>> create(const std::vector<Eigen::Vector3d>& target_points,
                                                      const CloudAlignmentSettings& settings);

  // Aligns a source cloud (its own coordinates) onto the target from an
  // initial T_target_source in the clouds' coordinates. A match that does not
  // converge is a result with ndt.converged = false; kInvalidArgument for an
  // empty or too large source or a non-finite guess.
  Result<CloudAlignment> align(const std::vector<Eigen::Vector3d>& source_points,
                               const Eigen::Isometry3d& T_target_source_guess);

  const NdtTarget& target() const { return *target_; }
  std::size_t target_points() const { return target_points_; }
  double build_s() const { return build_s_; }  // time create() spent on the target

 private:
  CloudAligner(const CloudAlignmentSettings& settings, std::unique_ptr<NdtMatcher> matcher)
      : settings_(settings), matcher_(std::move(matcher)) {}

  CloudAlignmentSettings settings_;
  std::unique_ptr<NdtMatcher> matcher_;
  std::shared_ptr<const NdtTarget> target_;
  std::vector<const NdtTarget*> pyramid_;  // coarse levels, then the fine one
  std::vector<const NdtTarget*> fine_only_;
  std::vector<Eigen::Vector3f> source_local_;  // reused between calls
  std::vector<Eigen::Vector3f> sparse_;
  Eigen::Vector3d target_shift_m_ = Eigen::Vector3d::Zero();  // near the target's centroid, on its coarsest grid
  std::size_t target_points_ = 0;
  double build_s_ = 0.0;
};

}  // namespace fleetmap
