#include "localizer/cloud_alignment.hpp"

#include <chrono>
#include <cmath>
#include <optional>
#include <string>

#include "localizer/voxel_downsample.hpp"

namespace fleetmap {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Mean of the finite points, summed relative to the first so large
// coordinates lose nothing; nullopt when none is finite.
std::optional<Eigen::Vector3d> finite_centroid(const std::vector<Eigen::Vector3d>& points) {
  std::optional<Eigen::Vector3d> first;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    if (!first) first = p;
    sum += p - *first;
    ++n;
  }
  if (!first) return std::nullopt;
  return *first + sum / static_cast<double>(n);
}

Eigen::Isometry3d translation(const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = t;
  return T;
}

// A stage that found nothing to match leaves the pose where it was.
bool moved_somewhere(const NdtResult& r) {
  return r.iterations > 0 && r.termination != NdtTermination::kNoCorrespondences &&
         r.T_target_source.matrix().allFinite();
}

}  // namespace

Status CloudAlignmentSettings::validate() const {
  NdtVoxelSettings voxel;
  voxel.resolution_m = resolution_m;
  voxel.coarse_factors = coarse_factors;
  FLEETMAP_RETURN_IF_ERROR(voxel.validate());
  if (!(leaf_m > 0.0) || !std::isfinite(leaf_m)) return InvalidArgument("alignment leaf must be positive and finite");
  if (sparse_points > 0 && sparse_points < matcher.min_inliers) {
    return InvalidArgument("alignment sparse_points must be 0 (none) or at least the matcher's min_inliers");
  }
  if (max_points == 0) return InvalidArgument("alignment max_points must be > 0");
  return matcher.validate();
}

Result<std::unique_ptr<CloudAligner>> CloudAligner::create(const std::vector<Eigen::Vector3d>& target_points,
                                                           const CloudAlignmentSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (target_points.empty()) return InvalidArgument("the target cloud has no points");
  if (target_points.size() > settings.max_points) {
    return InvalidArgument("the target cloud has " + std::to_string(target_points.size()) + " points (limit " +
                           std::to_string(settings.max_points) + ")");
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto matcher, NdtMatcher::create(settings.matcher));
  std::unique_ptr<CloudAligner> aligner(new CloudAligner(settings, std::move(matcher)));
  const auto t0 = Clock::now();
  NdtVoxelSettings voxel;
  voxel.resolution_m = settings.resolution_m;
  voxel.coarse_factors = settings.coarse_factors;
  const auto target_center = finite_centroid(target_points);
  if (!target_center) return InvalidArgument("the target cloud has no finite points");
  // Voxelised relative to its centroid, so the voxel key range (+-1048 km
  // at 1 m) covers a cloud of a few kilometres at UTM-like coordinates; the
  // shift is a whole number of the coarsest cells, so the grid stays where
  // it is in the cloud's own coordinates (NDT's minimum depends on where
  // the grid lies; PCL's grid lies there too).
  const double cell_m = settings.resolution_m * voxel.origin_multiple();
  aligner->target_shift_m_ = (*target_center / cell_m).array().floor().matrix() * cell_m;
  std::vector<Eigen::Vector3d> shifted;
  shifted.reserve(target_points.size());
  for (const auto& p : target_points) shifted.push_back(p - aligner->target_shift_m_);
  FLEETMAP_ASSIGN_OR_RETURN(aligner->target_, NdtTarget::from_points(shifted, voxel, Eigen::Vector3d::Zero()));
  aligner->build_s_ = seconds_since(t0);
  aligner->target_points_ = target_points.size();
  for (const auto& level : aligner->target_->coarse_levels()) aligner->pyramid_.push_back(level.get());
  aligner->pyramid_.push_back(aligner->target_.get());
  aligner->fine_only_.push_back(aligner->target_.get());
  return aligner;
}

Result<CloudAlignment> CloudAligner::align(const std::vector<Eigen::Vector3d>& source_points,
                                           const Eigen::Isometry3d& T_target_source_guess) {
  if (!T_target_source_guess.matrix().allFinite()) return InvalidArgument("the initial guess is not finite");
  const auto t0 = Clock::now();
  CloudAlignment out;
  const auto source_center = finite_centroid(source_points);
  if (!source_center) return InvalidArgument("the source cloud has no finite points");
  const Eigen::Vector3d center = *source_center;
  std::size_t finite = 0;
  for (const auto& p : source_points) finite += p.allFinite();
  if (finite > settings_.max_points) {
    return InvalidArgument("the source cloud has " + std::to_string(finite) + " points (limit " +
                           std::to_string(settings_.max_points) + ")");
  }
  source_local_.clear();
  source_local_.reserve(finite);
  for (const auto& p : source_points) {
    if (p.allFinite()) source_local_.push_back((p - center).cast<float>());
  }
  out.source_points = finite;
  FLEETMAP_ASSIGN_OR_RETURN(auto source, voxel_downsample(source_local_, settings_.leaf_m));
  // Every k-th point of the voxel-ordered source: the same sampling density
  // as the whole source (a coarser voxel grid would weight surfaces
  // differently and move the minimum by about a centimetre), so stage 2
  // ends millimetres from stage 3's minimum.
  sparse_.clear();
  if (settings_.sparse_points > 0 && settings_.sparse_points < source.size()) {
    const std::size_t stride = (source.size() + settings_.sparse_points - 1) / settings_.sparse_points;
    for (std::size_t i = stride / 2; i < source.size(); i += stride) sparse_.push_back(source[i]);
  }
  out.source_points_downsampled = source.size();
  out.sparse_points = sparse_.size();
  out.downsample_s = seconds_since(t0);

  // T_target_source(clouds) = origin * T(target frame) * shift(source centre).
  const auto t_match = Clock::now();
  const Eigen::Isometry3d T_cloud_target = translation(target_shift_m_ + target_->origin_m());
  const Eigen::Isometry3d T_source_local = translation(center);
  Eigen::Isometry3d pose = T_cloud_target.inverse() * T_target_source_guess * T_source_local;
  if (!sparse_.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(NdtResult first, matcher_->align(pyramid_, sparse_, pose));
    out.sparse_iterations = first.iterations;
    if (moved_somewhere(first)) pose = first.T_target_source;
    FLEETMAP_ASSIGN_OR_RETURN(out.ndt, matcher_->align(fine_only_, source, pose));
    out.fine_iterations = out.ndt.iterations;
    out.ndt.iterations += out.sparse_iterations;
  } else {
    FLEETMAP_ASSIGN_OR_RETURN(out.ndt, matcher_->align(pyramid_, source, pose));
    out.fine_iterations = out.ndt.iterations;
  }
  out.match_s = seconds_since(t_match);
  out.ndt.elapsed_s = out.match_s;
  out.T_target_source = T_cloud_target * out.ndt.T_target_source * T_source_local.inverse();
  out.total_s = seconds_since(t0);
  return out;
}

}  // namespace fleetmap
