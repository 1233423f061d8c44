#include "repair/tile_rebuild.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <optional>

#include "localizer/ndt_target.hpp"
#include "localizer/ndt_voxel_map.hpp"
#include "localizer/voxel_downsample.hpp"
#include "localizer/voxel_key.hpp"
#include "mapserver/survey_viewpoints.hpp"
#include "repair/loam_deskew.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {
namespace {

using Clock = std::chrono::steady_clock;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

Eigen::Isometry3d translation(const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = t;
  return T;
}

// IMU samples covering [t0, t1] (one before and after, for interpolation).
void imu_between(const std::vector<ImuSample>* imu, double t0, double t1, std::vector<ImuSample>& out) {
  out.clear();
  if (imu == nullptr || imu->empty()) return;
  auto lo = std::lower_bound(imu->begin(), imu->end(), t0, [](const ImuSample& s, double t) { return s.stamp_s < t; });
  if (lo != imu->begin()) --lo;
  for (auto it = lo; it != imu->end(); ++it) {
    out.push_back(*it);
    if (it->stamp_s > t1) break;
  }
}

std::vector<Eigen::Vector3f> scan_points(const LidarScan& scan) {
  std::vector<Eigen::Vector3f> pts;
  pts.reserve(scan.points.size());
  for (const LidarPoint& p : scan.points) pts.emplace_back(p.x_m, p.y_m, p.z_m);
  return pts;
}

// Covariance of the matcher's left increment (translation and rotation in
// map axes) expressed for the pose graph's right perturbation (body axes).
Matrix6d to_body_covariance(const Matrix6d& cov_left, const Eigen::Matrix3d& R_map_body) {
  Matrix6d A = Matrix6d::Zero();
  A.topLeftCorner<3, 3>() = R_map_body.transpose();
  A.bottomRightCorner<3, 3>() = R_map_body.transpose();
  return A * cov_left * A.transpose();
}

PoseInformation information_from_covariance(Matrix6d cov, double min_std_m, double min_std_rad) {
  cov = 0.5 * (cov + cov.transpose());
  for (int k = 0; k < 3; ++k) {
    cov(k, k) += min_std_m * min_std_m;
    cov(3 + k, 3 + k) += min_std_rad * min_std_rad;
  }
  return cov.inverse();
}

double distance_xy_to_box(const AlignedBox3d& b, const Eigen::Vector3d& p) {
  const double dx = std::max({b.min_m.x() - p.x(), 0.0, p.x() - b.max_m.x()});
  const double dy = std::max({b.min_m.y() - p.y(), 0.0, p.y() - b.max_m.y()});
  return std::hypot(dx, dy);
}

struct Node {
  std::size_t scan_index = 0;
  double stamp_s = 0.0;
  Eigen::Isometry3d T_odom_lidar = Eigen::Isometry3d::Identity();
  SweepMotion motion;
  bool measured = true;  // LOAM measured its motion (false: first after a restart, or a rejected step)
  bool fusable = true;   // a motion to de-skew it is known (LOAM's or the localizer's)
};

// The NDT target of the valid tiles around the stretch.
Result<std::shared_ptr<const NdtTarget>> valid_map_target(TileSource& map, const TileGrid& grid, const Box2d& box,
                                                          const std::set<TileKey>& excluded,
                                                          const NdtVoxelSettings& voxel,
                                                          const Eigen::Vector3d& origin_near_m) {
  FLEETMAP_ASSIGN_OR_RETURN(TileKeyRange range, grid.key_range(box));
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileKey> keys, map.keys_in(range));
  std::vector<std::shared_ptr<const TileVoxels>> tiles;
  std::vector<const std::vector<NdtVoxel>*> lists;
  for (const TileKey& k : keys) {
    if (excluded.count(k)) continue;
    auto tile = map.fetch(k);
    if (!tile.ok()) {
      if (tile.status().code() == StatusCode::kNotFound) continue;
      return tile.status();
    }
    FLEETMAP_ASSIGN_OR_RETURN(auto vox, compute_tile_voxels((*tile)->cloud, grid.tile_size_m(), voxel));
    tiles.push_back(vox);
  }
  for (const auto& t : tiles) lists.push_back(&t->voxels);
  return NdtTarget::from_voxels(lists, voxel.resolution_m, origin_near_m);
}

// Whether the old tile was right where the recording saw it: at least
// `min_share` of the rebuilt points have an old point in their voxel or one
// sharing a face with it (the
// old survey is denser than one recording; a shifted, blurred or emptied
// tile leaves the rebuilt points without old neighbours). Nothing rebuilt:
// nothing says the old tile was wrong.
bool old_tile_agrees(const std::vector<Eigen::Vector3d>& old_m, const std::vector<FusedPoint>& fused, double voxel_m,
                     double min_share) {
  if (fused.empty()) return true;
  const auto key = [voxel_m](const Eigen::Vector3d& p) {
    return VoxelKey{static_cast<std::int32_t>(std::floor(p.x() / voxel_m)),
                    static_cast<std::int32_t>(std::floor(p.y() / voxel_m)),
                    static_cast<std::int32_t>(std::floor(p.z() / voxel_m))};
  };
  std::vector<std::uint64_t> old_keys;
  old_keys.reserve(old_m.size());
  for (const Eigen::Vector3d& p : old_m) old_keys.push_back(key(p).packed());
  std::sort(old_keys.begin(), old_keys.end());
  std::size_t agreeing = 0;
  for (const FusedPoint& f : fused) {
    const VoxelKey k = key(f.position_m);
    // Its own voxel and the six sharing a face: a survey's surface passes
    // through them; points displaced by decimetres rarely do.
    static constexpr int kNeighbours[7][3] = {{0, 0, 0},  {1, 0, 0}, {-1, 0, 0}, {0, 1, 0},
                                              {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    bool near = false;
    for (const auto& d : kNeighbours) {
      near = near || std::binary_search(old_keys.begin(), old_keys.end(),
                                        VoxelKey{k.ix + d[0], k.iy + d[1], k.iz + d[2]}.packed());
    }
    agreeing += near ? 1 : 0;
  }
  return static_cast<double>(agreeing) >= min_share * static_cast<double>(fused.size());
}

}  // namespace

Result<TileRebuildResult> rebuild_tiles(const RepairSweepSource& source, const std::vector<PoseEstimate>& trajectory,
                                        TileSource& map, const TileGrid& grid, const RepairStretch& stretch,
                                        const std::vector<TileKey>& tiles, const std::set<TileKey>& excluded,
                                        const TileRebuildSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (!source.read) return InvalidArgument("rebuild: the sweep source has no reader");
  if (tiles.empty()) return InvalidArgument("rebuild: no tiles to rebuild");
  if (stretch.last_scan < stretch.first_scan || stretch.last_scan >= source.stamps_s.size()) {
    return InvalidArgument("rebuild: the stretch lies outside the sweep source");
  }
  TileRebuildResult result;
  TileRebuildStats& stats = result.stats;
  stats.sweeps = stretch.size();
  const double max_gap = 0.5;
  auto localizer_lidar = [&](double stamp) -> std::optional<Eigen::Isometry3d> {
    auto T = interpolate_pose(trajectory, stamp, max_gap);
    if (!T) return std::nullopt;
    return Eigen::Isometry3d(*T * source.T_base_lidar);
  };

  // The region being rebuilt, and the area whose valid tiles anchor it.
  AlignedBox3d region;
  region.min_m = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  region.max_m = -region.min_m;
  std::map<TileKey, std::pair<double, double>> z_range;
  for (const TileKey& k : tiles) {
    const Box2d b = grid.bounds(k);
    // The default range, widened to the replaced tile's heights: the old
    // tile alone does not bound the world's (a corrupted tile lost points, a
    // changed place grew: a rebuild clipped to the old heights left them out).
    double zmin = settings.default_z_min_m, zmax = settings.default_z_max_m;
    if (auto prior = map.fetch(k); prior.ok() && !(*prior)->cloud.points.empty()) {
      for (const TilePoint& p : (*prior)->cloud.points) {
        zmin = std::min(zmin, static_cast<double>(p.z_m) - settings.z_margin_m);
        zmax = std::max(zmax, static_cast<double>(p.z_m) + settings.z_margin_m);
      }
    }
    z_range[k] = {zmin, zmax};
    region.min_m = region.min_m.cwiseMin(Eigen::Vector3d(b.min_x, b.min_y, zmin));
    region.max_m = region.max_m.cwiseMax(Eigen::Vector3d(b.max_x, b.max_y, zmax));
  }
  region.min_m.head<2>().array() -= settings.region_margin_m;
  region.max_m.head<2>().array() += settings.region_margin_m;

  // 1. LOAM through the stretch (and the anchors on the way).
  LoamOdometryConfig loam_config = settings.loam;
  loam_config.sweep_duration_s = source.sweep_period_s;
  loam_config.T_lidar_imu = source.T_base_lidar.inverse() * source.T_base_imu;
  loam_config.use_imu = loam_config.use_imu && source.imu != nullptr && !source.imu->empty();
  std::optional<LoamOdometry> loam;
  Status loam_status = Status::Ok();
  if (settings.pose_source == RepairPoseSource::kLoam || settings.pose_source == RepairPoseSource::kAuto) {
    auto created = LoamOdometry::create(source.ring_model, loam_config);
    if (created.ok()) {
      loam.emplace(std::move(*created));
    } else if (settings.pose_source == RepairPoseSource::kLoam) {
      return created.status();
    } else {
      loam_status = created.status();
    }
  }
  FLEETMAP_ASSIGN_OR_RETURN(auto matcher, NdtMatcher::create(settings.ndt));

  const auto T_first = localizer_lidar(source.stamps_s[stretch.first_scan]);
  if (!T_first) return FailedPrecondition("rebuild: the trajectory has no pose at the stretch's first sweep");
  Box2d anchor_box{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                   -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  for (std::size_t i = stretch.first_scan; i <= stretch.last_scan; ++i) {
    if (auto T = localizer_lidar(source.stamps_s[i])) {
      anchor_box.min_x = std::min(anchor_box.min_x, T->translation().x());
      anchor_box.min_y = std::min(anchor_box.min_y, T->translation().y());
      anchor_box.max_x = std::max(anchor_box.max_x, T->translation().x());
      anchor_box.max_y = std::max(anchor_box.max_y, T->translation().y());
    }
  }
  const double reach = settings.fusion.max_range_m;
  anchor_box = {anchor_box.min_x - reach, anchor_box.min_y - reach, anchor_box.max_x + reach, anchor_box.max_y + reach};
  auto t_anchor_target = Clock::now();
  FLEETMAP_ASSIGN_OR_RETURN(
      auto target, valid_map_target(map, grid, anchor_box, excluded, settings.ndt_voxel, T_first->translation()));
  stats.anchor_ms += ms_since(t_anchor_target);
  const Eigen::Isometry3d T_map_target = translation(target->origin_m());

  std::vector<Node> nodes;
  PoseGraph graph;
  struct Anchor {
    std::size_t node;
    Eigen::Isometry3d T_map_lidar;
    PoseInformation info;
  };
  std::vector<Anchor> anchors;
  // The localizer's pose of a node and its reported 1-sigmas (x, y, yaw).
  struct LocalizerPrior {
    std::size_t node;
    Eigen::Isometry3d T_map_lidar;
    Eigen::Vector3d std;
  };
  std::vector<LocalizerPrior> localizer_priors;
  std::vector<ImuSample> imu;
  LidarScan scan;
  auto localizer_step = [&](double from_s, double to_s) -> std::optional<Eigen::Isometry3d> {
    auto A = localizer_lidar(from_s);
    auto B = localizer_lidar(to_s);
    if (!A || !B) return std::nullopt;
    return Eigen::Isometry3d(A->inverse() * *B);
  };
  // The lidar's motion over one sweep at the localizer's velocity between
  // two stamps (constant velocity, scaled to the sweep period).
  auto motion_from_step = [&](const Eigen::Isometry3d& step, double dt_s, SweepMotion& motion) {
    if (!(dt_s > 0.0)) {
      motion.set_identity();
      return;
    }
    const double f = source.sweep_period_s / dt_s;
    Eigen::Isometry3d T_start_end = Eigen::Isometry3d::Identity();
    const Eigen::AngleAxisd aa(step.linear());
    T_start_end.linear() = Eigen::AngleAxisd(aa.angle() * f, aa.axis()).toRotationMatrix();
    T_start_end.translation() = step.translation() * f;
    if (!motion.set_constant_velocity(T_start_end, source.sweep_period_s).ok()) motion.set_identity();
  };

  // One pass over the stretch: the chain of nodes, its relative edges, the
  // anchors and the localizer priors. With `use_loam` false the chain is
  // the localizer's own motion (no lidar odometry).
  auto build_chain = [&](bool use_loam, bool make_anchors) -> Status {
    nodes.clear();
    anchors.clear();
    localizer_priors.clear();
    graph = PoseGraph();
    stats.loam_sweeps = stats.loam_skipped = stats.loam_rejected = stats.loam_restarts = 0;
    stats.first_skip_reason.clear();
    stats.anchor_attempts = stats.anchors = stats.anchors_before_view = stats.anchors_after_view = 0;
    stats.loam_ms = 0.0;
    if (loam) loam->reset(*T_first);
    double prev_stamp = source.stamps_s[stretch.first_scan] - source.sweep_period_s;
    // LOAM restarts at the next sweep after a refused or rejected one: placed
    // at the last node's pose moved by the localizer's motion since then.
    bool restart_pending = false;
    for (std::size_t i = stretch.first_scan; i <= stretch.last_scan; ++i) {
      FLEETMAP_RETURN_IF_ERROR(source.read(i, scan));
      Node node;
      node.scan_index = i;
      node.stamp_s = scan.stamp_s;
      std::optional<Eigen::Isometry3d> fallback;
      if (use_loam) {
        const bool restarted = restart_pending;
        if (restart_pending) {
          Eigen::Isometry3d T_restart = localizer_lidar(scan.stamp_s).value_or(*T_first);
          if (!nodes.empty()) {
            if (auto step = localizer_step(nodes.back().stamp_s, scan.stamp_s)) {
              T_restart = nodes.back().T_odom_lidar * *step;
            }
          }
          loam->reset(T_restart);
          ++stats.loam_restarts;
          restart_pending = false;
        }
        auto t0 = Clock::now();
        imu_between(source.imu, prev_stamp, scan.stamp_s + source.sweep_period_s, imu);
        auto r = loam->process(scan, imu);
        stats.loam_ms += ms_since(t0);
        if (!r.ok()) {
          if (r.status().code() == StatusCode::kFailedPrecondition ||
              r.status().code() == StatusCode::kInvalidArgument) {
            if (stats.loam_skipped++ == 0) stats.first_skip_reason = r.status().to_string();
            // LOAM's state stays at the last good sweep; its constant-velocity
            // prediction only grows staler, so start it over at the next sweep.
            restart_pending = true;
            continue;
          }
          return r.status();
        }
        prev_stamp = scan.stamp_s;
        node.T_odom_lidar = r->T_odom_lidar;
        node.motion = loam->last_sweep_motion();
        // The edge from the previous node: LOAM's step, unless LOAM restarted
        // here (its first sweep after a reset has no measured step) or its
        // step disagrees wildly with the localizer's.
        if (!nodes.empty()) {
          const auto loc = localizer_step(nodes.back().stamp_s, scan.stamp_s);
          const Eigen::Isometry3d T_rel = nodes.back().T_odom_lidar.inverse() * node.T_odom_lidar;
          if (restarted || r->first_scan) {
            if (loc) fallback = *loc;
          } else if (loc) {
            const Eigen::Isometry3d D = loc->inverse() * T_rel;
            if (D.translation().norm() > settings.max_step_disagreement_m +
                                             settings.max_step_disagreement_fraction * loc->translation().norm() ||
                Eigen::AngleAxisd(D.linear()).angle() > settings.max_step_disagreement_rad) {
              fallback = *loc;
              ++stats.loam_rejected;
              node.T_odom_lidar = nodes.back().T_odom_lidar * *loc;
              restart_pending = true;
            }
          }
        }
        // A sweep whose motion LOAM did not measure (the first after a
        // restart, a rejected step) is de-skewed with the localizer's motion
        // at constant velocity instead, and makes no NDT anchor.
        node.measured = !fallback.has_value() && !r->first_scan;
        if (fallback && fallback->translation().norm() > 0.0 && scan.stamp_s > nodes.back().stamp_s) {
          motion_from_step(*fallback, scan.stamp_s - nodes.back().stamp_s, node.motion);
        }
        node.fusable = node.measured || fallback.has_value();
      } else {
        // The localizer's chain: its pose, its motion over the sweep (to the
        // next sweep's stamp, else from the previous one) and its step.
        const auto T = localizer_lidar(scan.stamp_s);
        if (!T) continue;
        node.T_odom_lidar = *T;
        const double t_next = scan.stamp_s + source.sweep_period_s;
        if (auto step = localizer_step(scan.stamp_s, t_next)) {
          motion_from_step(*step, source.sweep_period_s, node.motion);
        } else if (!nodes.empty()) {
          if (auto back = localizer_step(nodes.back().stamp_s, scan.stamp_s)) {
            motion_from_step(*back, scan.stamp_s - nodes.back().stamp_s, node.motion);
          }
        }
        if (!nodes.empty()) fallback = localizer_step(nodes.back().stamp_s, scan.stamp_s);
        node.measured = true;
        node.fusable = true;
      }
      nodes.push_back(node);
      const std::size_t id = graph.add_node(node.T_odom_lidar);
      if (id > 0) {
        if (fallback) {
          const double std_t =
              settings.fallback_std_m + settings.fallback_std_fraction * fallback->translation().norm();
          FLEETMAP_RETURN_IF_ERROR(
              graph.add_relative(id - 1, id, *fallback, pose_information(std_t, settings.fallback_std_rad)));
        } else {
          const Eigen::Isometry3d T_rel = nodes[id - 1].T_odom_lidar.inverse() * node.T_odom_lidar;
          const double std_t = settings.loam_std_m + settings.loam_std_fraction * T_rel.translation().norm();
          FLEETMAP_RETURN_IF_ERROR(
              graph.add_relative(id - 1, id, T_rel, pose_information(std_t, settings.loam_std_rad)));
        }
      }
      // The localizer's pose, a prior (weighted once the anchoring is known).
      if (auto e = interpolate_estimate(trajectory, scan.stamp_s, max_gap)) {
        localizer_priors.push_back(
            {id, *localizer_lidar(scan.stamp_s), Eigen::Vector3d(e->std_x_m, e->std_y_m, e->std_yaw_rad)});
      }
      // An NDT anchor on the valid map.
      if (make_anchors && node.measured && id % static_cast<std::size_t>(settings.anchor_every) == 0) {
        auto ta = Clock::now();
        ++stats.anchor_attempts;
        LidarScan deskewed = scan;
        deskew_scan(node.motion, deskewed);
        FLEETMAP_ASSIGN_OR_RETURN(auto down, voxel_downsample(scan_points(deskewed), settings.anchor_leaf_m));
        const Eigen::Isometry3d guess = localizer_lidar(scan.stamp_s).value_or(node.T_odom_lidar);
        std::vector<Eigen::Vector3f> valid_points;
        valid_points.reserve(down.size());
        for (const Eigen::Vector3f& p : down) {
          const Eigen::Vector3d pm = guess * p.cast<double>();
          const auto key = grid.key_of(pm.x(), pm.y());
          if (key && !excluded.count(*key)) valid_points.push_back(p);
        }
        const double excluded_fraction =
            down.empty() ? 1.0 : 1.0 - static_cast<double>(valid_points.size()) / static_cast<double>(down.size());
        if (excluded_fraction <= settings.anchor_max_excluded_fraction && !target->empty()) {
          FLEETMAP_ASSIGN_OR_RETURN(NdtResult m, matcher->align(*target, valid_points, T_map_target.inverse() * guess));
          const Eigen::Isometry3d T_map_lidar = T_map_target * m.T_target_source;
          if (m.converged && m.inlier_fraction >= settings.anchor_min_inlier_fraction &&
              m.num_inliers >= settings.anchor_min_inliers &&
              (T_map_lidar.translation() - guess.translation()).norm() <= settings.anchor_max_offset_m) {
            const Matrix6d cov =
                to_body_covariance(m.covariance * settings.anchor_covariance_scale, T_map_lidar.linear());
            anchors.push_back(
                {id, T_map_lidar,
                 information_from_covariance(cov, settings.anchor_min_std_m, settings.anchor_min_std_rad)});
            if (i < stretch.view_first_scan) ++stats.anchors_before_view;
            if (i > stretch.view_last_scan) ++stats.anchors_after_view;
          }
        }
        stats.anchor_ms += ms_since(ta);
      }
    }
    stats.loam_sweeps = use_loam ? nodes.size() : 0;
    stats.anchors = anchors.size();
    return Status::Ok();
  };

  RepairPoseSource used = settings.pose_source;
  if (used == RepairPoseSource::kAuto && !loam) {
    stats.pose_source_note =
        "LOAM unavailable (" + loam_status.to_string() + "): the localizer's motion with NDT anchors on the valid map";
    used = RepairPoseSource::kLocalizer;
  }
  if (used == RepairPoseSource::kAuto || used == RepairPoseSource::kLoam) {
    FLEETMAP_RETURN_IF_ERROR(build_chain(/*use_loam=*/true, /*make_anchors=*/true));
    // Is LOAM's chain worth more than the localizer's? Refused sweeps and
    // steps replaced by the localizer's motion both mean LOAM lost track.
    const double untrusted = static_cast<double>(stats.loam_skipped + stats.loam_rejected) /
                             static_cast<double>(std::max<std::size_t>(stats.sweeps, 1));
    char note[256];
    std::snprintf(note, sizeof note, "LOAM refused %zu and was rejected against the localizer on %zu of %zu sweeps",
                  stats.loam_skipped, stats.loam_rejected, stats.sweeps);
    stats.pose_source_note = note;
    if (used == RepairPoseSource::kAuto && (untrusted > settings.loam_max_untrusted_fraction || nodes.size() < 2)) {
      stats.pose_source_note += " (> " +
                                std::to_string(static_cast<int>(100.0 * settings.loam_max_untrusted_fraction)) +
                                " %): fell back to the localizer's motion with NDT anchors on the valid map";
      used = RepairPoseSource::kLocalizer;
    } else {
      used = RepairPoseSource::kLoam;
    }
  }
  if (used == RepairPoseSource::kLocalizer || used == RepairPoseSource::kTrajectory) {
    const std::size_t loam_skipped = stats.loam_skipped, loam_rejected = stats.loam_rejected;
    const std::size_t loam_restarts = stats.loam_restarts;
    const std::string first_skip = stats.first_skip_reason;
    // Given poses need no anchors (nothing would use them).
    FLEETMAP_RETURN_IF_ERROR(build_chain(/*use_loam=*/false, used == RepairPoseSource::kLocalizer));
    // Keep the figures of a LOAM pass that was tried and dropped.
    stats.loam_skipped = loam_skipped;
    stats.loam_rejected = loam_rejected;
    stats.loam_restarts = loam_restarts;
    stats.first_skip_reason = first_skip;
    if (used == RepairPoseSource::kTrajectory) stats.pose_source_note = "the trajectory's poses as given (no graph)";
  }
  stats.pose_source = to_string(used);
  if (nodes.size() < 2) return FailedPrecondition("rebuild: fewer than two sweeps of the stretch have a pose");
  if (anchors.empty() && localizer_priors.empty()) {
    return FailedPrecondition("rebuild: no sweep of the stretch matched the valid map and the trajectory has no pose");
  }

  std::vector<Eigen::Isometry3d> final_poses;
  stats.anchored_both_sides = stats.anchors_before_view > 0 && stats.anchors_after_view > 0;
  if (used == RepairPoseSource::kTrajectory) {
    for (const Node& n : nodes) final_poses.push_back(n.T_odom_lidar);
  } else {
    // 2-3. The pose graph. NDT anchors only when they hold both ends of the
    // stretch (see the settings); else the localizer's poses with their own
    // uncertainty carry the graph.
    const double inflation = stats.anchored_both_sides ? settings.localizer_std_inflation : 1.0;
    for (const LocalizerPrior& p : localizer_priors) {
      auto fin = [](double v, double floor_v) { return std::isfinite(v) ? std::max(v, floor_v) : 10.0 * floor_v; };
      const double sx = fin(p.std.x() * inflation, settings.localizer_min_std_m);
      const double sy = fin(p.std.y() * inflation, settings.localizer_min_std_m);
      const double syaw = fin(p.std.z() * inflation, settings.localizer_min_std_rad);
      Matrix6d cov = Matrix6d::Zero();
      cov.diagonal() << sx * sx, sy * sy, settings.localizer_z_std_m * settings.localizer_z_std_m,
          settings.localizer_tilt_std_rad * settings.localizer_tilt_std_rad,
          settings.localizer_tilt_std_rad * settings.localizer_tilt_std_rad, syaw * syaw;
      FLEETMAP_RETURN_IF_ERROR(
          graph.add_prior(p.node, p.T_map_lidar, to_body_covariance(cov, p.T_map_lidar.linear()).inverse()));
    }
    if (stats.anchored_both_sides) {
      for (const Anchor& a : anchors) FLEETMAP_RETURN_IF_ERROR(graph.add_prior(a.node, a.T_map_lidar, a.info));
    }
    auto tg = Clock::now();
    FLEETMAP_ASSIGN_OR_RETURN(stats.graph, graph.optimize(settings.graph));
    stats.graph_ms = ms_since(tg);
    final_poses = graph.poses();
  }
  for (std::size_t k = 0; k < nodes.size(); ++k) {
    const Eigen::Isometry3d& T = final_poses[k];
    stats.max_correction_m =
        std::max(stats.max_correction_m, (T.translation() - nodes[k].T_odom_lidar.translation()).norm());
    if (auto L = localizer_lidar(nodes[k].stamp_s)) {
      stats.max_localizer_offset_m =
          std::max(stats.max_localizer_offset_m, (T.translation() - L->translation()).norm());
    }
    result.poses.emplace_back(nodes[k].scan_index, T);
  }
  // 4-5. Fusion and held-out sweeps.
  auto tf = Clock::now();
  FLEETMAP_ASSIGN_OR_RETURN(auto fusion, OccupancyFusion::create(settings.fusion, region));
  std::vector<Eigen::Vector3d> points_map;
  std::vector<SurveyViewpoint> fused_from;
  // The recording lidar's vertical field of view: its lowest and highest ring.
  std::pair<double, double> fov_deg{-90.0, 90.0};
  int beams = 0;  // evenly spread rings: a far place between two was never sampled
  if (const auto& rings = source.ring_model.elevations_rad(); rings.size() >= 2) {
    fov_deg = {rings.front() * 180.0 / M_PI, rings.back() * 180.0 / M_PI};
    std::vector<double> rings_deg;
    for (const double r : rings) rings_deg.push_back(r * 180.0 / M_PI);
    beams = evenly_spaced_beams(rings_deg);
  }
  for (std::size_t k = 0; k < nodes.size(); ++k) {
    const Node& node = nodes[k];
    const Eigen::Isometry3d& T = final_poses[k];
    const bool in_view = node.scan_index >= stretch.view_first_scan && node.scan_index <= stretch.view_last_scan;
    const bool heldout = in_view && node.fusable && k % static_cast<std::size_t>(settings.heldout_every) == 1;
    const bool fuse = !heldout && node.fusable && k % static_cast<std::size_t>(settings.fuse_every) == 0 &&
                      distance_xy_to_box(region, T.translation()) <= settings.fusion_view_radius_m;
    if (!heldout && !fuse) continue;
    FLEETMAP_RETURN_IF_ERROR(source.read(node.scan_index, scan));
    deskew_scan(node.motion, scan);
    if (heldout) {
      HeldOutSweep h;
      h.scan_index = node.scan_index;
      h.stamp_s = node.stamp_s;
      h.T_map_lidar = T;
      FLEETMAP_ASSIGN_OR_RETURN(h.points_lidar, voxel_downsample(scan_points(scan), settings.heldout_leaf_m));
      result.heldout.push_back(std::move(h));
      continue;
    }
    points_map.clear();
    points_map.reserve(scan.points.size());
    for (const LidarPoint& p : scan.points) points_map.push_back(T * Eigen::Vector3d(p.x_m, p.y_m, p.z_m));
    fusion->insert_sweep(T.translation(), points_map);
    result.fused_scans.push_back(node.scan_index);
    fused_from.push_back({T.translation(), settings.fusion.max_range_m, fov_deg.first, fov_deg.second, beams});
    ++stats.fused_sweeps;
  }
  // Where the rebuilt tiles were seen from: the fused sweeps (and, for what a
  // tile keeps of its old points, the old version's viewpoints).
  FLEETMAP_ASSIGN_OR_RETURN(const SurveyViewpoints recording, SurveyViewpoints::create(std::move(fused_from)));
  for (const TileKey& k : tiles) {
    const Box2d b = grid.bounds(k);
    const auto [zmin, zmax] = z_range[k];
    const AlignedBox3d box{{b.min_x, b.min_y, zmin}, {b.max_x, b.max_y, zmax}};
    const std::vector<FusedPoint> fused = fusion->occupied(box);
    std::vector<FusedPoint> surface = fused;
    stats.gap_filled_points += fill_vertical_gaps(*fusion, settings.fill_vertical_gap_m, surface);
    const Eigen::Vector3d o = grid.origin(k);
    std::vector<Eigen::Vector3f> rel;
    rel.reserve(surface.size());
    for (const FusedPoint& f : surface) rel.push_back((f.position_m - o).cast<float>());
    if (settings.output_leaf_m > 0.0) {
      FLEETMAP_ASSIGN_OR_RETURN(rel, voxel_downsample(rel, settings.output_leaf_m));
    }
    TileCloud cloud;
    cloud.key = k;
    cloud.points.reserve(rel.size());
    const float s = static_cast<float>(grid.tile_size_m());
    if (settings.keep_unobserved_cell_m > 0.0) {
      // What the recording never saw of the tile stays as it was.
      auto old = map.fetch(k);
      if (!old.ok() && old.status().code() != StatusCode::kNotFound) return old.status();
      if (old.ok()) {
        std::vector<Eigen::Vector3d> old_m;
        old_m.reserve((*old)->cloud.points.size());
        for (const TilePoint& p : (*old)->cloud.points) {
          old_m.push_back(o + Eigen::Vector3d(p.x_m, p.y_m, p.z_m));
        }
        std::vector<bool> unseen;
        fusion->unobserved(old_m, settings.keep_unobserved_cell_m, unseen);
        if (old_tile_agrees(old_m, fused, settings.fusion.resolution_m, settings.keep_unobserved_min_agreement)) {
          for (std::size_t i = 0; i < old_m.size(); ++i) {
            if (unseen[i]) cloud.points.push_back((*old)->cloud.points[i]);
          }
          stats.kept_unobserved_points += cloud.points.size();
          if (!cloud.points.empty()) cloud.viewpoints = (*old)->cloud.viewpoints;
        }
      }
    }
    for (const Eigen::Vector3f& p : rel) {
      // Keep points strictly inside the tile after float rounding.
      TilePoint tp;
      tp.x_m = std::clamp(p.x(), 0.0f, std::nextafter(s, 0.0f));
      tp.y_m = std::clamp(p.y(), 0.0f, std::nextafter(s, 0.0f));
      tp.z_m = p.z();
      cloud.points.push_back(tp);
    }
    const std::vector<TileViewpoint> seen_from = recording.seeing_tile(grid, k, kMaxTileViewpoints);
    cloud.viewpoints.insert(cloud.viewpoints.end(), seen_from.begin(), seen_from.end());
    thin_viewpoints(cloud.viewpoints, kDefaultTileViewpoints);
    result.clouds[k] = std::move(cloud);
  }
  stats.fusion = fusion->stats();
  stats.fusion_ms = ms_since(tf);
  result.fusion = std::move(fusion);
  return result;
}

}  // namespace fleetmap
