#include "tools/sim/survey.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>

#include "tools/sim/random.hpp"

namespace fleetmap::sim {
namespace {

// Voxel keys pack (ix, iy, iz) + 2^20 in 21 bits each, x-major, so sorting
// keys sorts points by x, then y, then z voxel. Valid for |index| < 2^20
// (±104 km at 10 cm voxels); run_survey checks the world fits.
constexpr int kKeyBits = 21;
constexpr std::int64_t kKeyBias = std::int64_t{1} << (kKeyBits - 1);
constexpr std::uint64_t kKeyMask = (std::uint64_t{1} << kKeyBits) - 1;
constexpr std::uint64_t kEmptyKey = ~std::uint64_t{0};

std::uint64_t pack_key(std::int64_t ix, std::int64_t iy, std::int64_t iz) {
  return (static_cast<std::uint64_t>(ix + kKeyBias) << (2 * kKeyBits)) |
         (static_cast<std::uint64_t>(iy + kKeyBias) << kKeyBits) | static_cast<std::uint64_t>(iz + kKeyBias);
}
void unpack_key(std::uint64_t key, std::int64_t& ix, std::int64_t& iy, std::int64_t& iz) {
  ix = static_cast<std::int64_t>((key >> (2 * kKeyBits)) & kKeyMask) - kKeyBias;
  iy = static_cast<std::int64_t>((key >> kKeyBits) & kKeyMask) - kKeyBias;
  iz = static_cast<std::int64_t>(key & kKeyMask) - kKeyBias;
}

// Offsets within a voxel are summed as integers of 10 µm: integer addition
// is associative, so the centroid does not depend on the order of insertion.
constexpr double kQuantum_m = 1e-5;
constexpr double kIntensityQuantum = 1.0 / 64.0;

// Fixed shard count (not the thread count): the result may not depend on it.
constexpr int kShardBits = 4;
constexpr int kShards = 1 << kShardBits;

struct SurveyHit {
  std::uint64_t key = kEmptyKey;  // kEmptyKey: no return
  std::int32_t qx = 0, qy = 0, qz = 0;
  std::uint16_t intensity_q = 0;
  SurfaceClass surface = SurfaceClass::kRoad;
};

// 32 bytes: the tables hold millions of voxels. Sums are int32 in quanta;
// `count_limit` keeps them from overflowing (a voxel hit that often has a
// converged centroid: further hits are not added).
struct VoxelEntry {
  std::uint64_t key = kEmptyKey;
  std::int32_t sx = 0, sy = 0, sz = 0;
  std::uint32_t sum_intensity = 0;
  std::uint32_t count = 0;
  SurfaceClass surface = SurfaceClass::kRoad;
};
static_assert(sizeof(VoxelEntry) == 32, "voxel entries are meant to stay small");

// Open addressing with linear probing; grows at 70 % load.
class VoxelTable {
 public:
  explicit VoxelTable(std::uint32_t count_limit = 1) : count_limit_(count_limit) {}
  void add(const SurveyHit& h) {
    if ((size_ + 1) * 10 > slots_.size() * 7) grow();
    const std::size_t mask = slots_.size() - 1;
    std::size_t i = static_cast<std::size_t>(mix64(h.key)) & mask;
    while (slots_[i].key != kEmptyKey && slots_[i].key != h.key) i = (i + 1) & mask;
    VoxelEntry& e = slots_[i];
    if (e.key == kEmptyKey) {
      e.key = h.key;
      e.surface = h.surface;  // the first hit names the voxel (batch order: deterministic)
      ++size_;
    }
    if (e.count >= count_limit_) return;
    e.sx += h.qx;
    e.sy += h.qy;
    e.sz += h.qz;
    e.sum_intensity += h.intensity_q;
    ++e.count;
  }
  std::size_t size() const { return size_; }
  // Appends the occupied entries to `out`, then frees the table.
  void move_to(std::vector<VoxelEntry>& out) {
    for (const VoxelEntry& e : slots_)
      if (e.key != kEmptyKey) out.push_back(e);
    clear();
  }
  void clear() {
    std::vector<VoxelEntry>().swap(slots_);
    size_ = 0;
  }

 private:
  void grow() {
    std::vector<VoxelEntry> old;
    old.swap(slots_);
    slots_.assign(old.empty() ? 1024 : old.size() * 2, VoxelEntry{});
    const std::size_t mask = slots_.size() - 1;
    for (const VoxelEntry& e : old) {
      if (e.key == kEmptyKey) continue;
      std::size_t i = static_cast<std::size_t>(mix64(e.key)) & mask;
      while (slots_[i].key != kEmptyKey) i = (i + 1) & mask;
      slots_[i] = e;
    }
  }
  std::vector<VoxelEntry> slots_;
  std::size_t size_ = 0;
  std::uint32_t count_limit_;
};

struct PathPose {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  double yaw = 0.0;
  double time_s = 0.0;  // of the sweep's start: the survey drives at speed_mps
  // Where the survey believes it was (registers the map); unused when exact.
  bool exact = true;
  Eigen::Vector3d estimated_position = Eigen::Vector3d::Zero();
  Eigen::Matrix3d estimated_rotation = Eigen::Matrix3d::Identity();
};

// Smooth drift: per axis three sine waves in arc length.
class PoseDrift {
 public:
  explicit PoseDrift(const SurveyConfig& c) {
    Rng rng(derive_seed(c.seed, 0x6472696674ULL));  // "drift"
    for (int axis = 0; axis < 3; ++axis) {
      // Three waves of equal amplitude a have RMS a * sqrt(3 / 2).
      const double rms = axis == 2 ? 0.5 * c.pose_drift_m : c.pose_drift_m;
      for (Wave& w : waves_[axis]) {
        w.k = 6.283185307179586 / (c.pose_drift_wavelength_m * rng.uniform(0.5, 2.0));
        w.phase = rng.uniform(0.0, 6.283185307179586);
        w.amplitude = rms / std::sqrt(1.5);
      }
    }
  }
  Eigen::Vector3d at(double s) const {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    for (int axis = 0; axis < 3; ++axis)
      for (const Wave& w : waves_[axis]) e[axis] += w.amplitude * std::sin(w.k * s + w.phase);
    return e;
  }

 private:
  struct Wave {
    double k = 0.0, phase = 0.0, amplitude = 0.0;
  };
  Wave waves_[3][3];
};

// Checks the config and lays the sweep poses at uniform arc length along the
// closed path, with the survey's pose error when it has one.
Result<std::vector<PathPose>> sweep_poses(const World& world, const SurveyConfig& config) {
  FLEETMAP_RETURN_IF_ERROR(validate(config.lidar));
  if (!(config.voxel_m >= 0.005 && config.voxel_m <= 10.0))
    return InvalidArgument("survey: voxel_m must be in [0.005, 10]");
  if (!(config.sweep_spacing_m > 0.0 && config.sweep_spacing_m <= 100.0))
    return InvalidArgument("survey: sweep_spacing_m must be in (0, 100]");
  if (!(config.max_range_m > 0.0)) return InvalidArgument("survey: max_range_m must be > 0");
  if (!(config.speed_mps > 0.0 && config.speed_mps <= 100.0))
    return InvalidArgument("survey: speed_mps must be in (0, 100]");
  if (!(config.pose_drift_m >= 0.0 && config.pose_drift_m <= 1.0))
    return InvalidArgument("survey: pose_drift_m must be in [0, 1]");
  if (!(config.pose_drift_wavelength_m >= 5.0 && config.pose_drift_wavelength_m <= 1e4))
    return InvalidArgument("survey: pose_drift_wavelength_m must be in [5, 10000]");
  if (!(config.pose_jitter_m >= 0.0 && config.pose_jitter_m <= 1.0))
    return InvalidArgument("survey: pose_jitter_m must be in [0, 1]");
  if (!(config.pose_jitter_deg >= 0.0 && config.pose_jitter_deg <= 5.0))
    return InvalidArgument("survey: pose_jitter_deg must be in [0, 5]");
  if (!(std::abs(config.mount_height_m) < 100.0)) return InvalidArgument("survey: mount_height_m out of range");
  if (config.sweeps_per_batch < 1) return InvalidArgument("survey: sweeps_per_batch must be >= 1");
  if (config.chunk_points < 1) return InvalidArgument("survey: chunk_points must be >= 1");
  std::vector<Eigen::Vector2d> path = config.path_m;
  if (path.empty()) {
    for (const RouteWaypoint& w : world.route) path.push_back(w.position_m);
  }
  if (path.size() < 2) return InvalidArgument("survey: path needs at least 2 points");
  // Every voxel index must fit the key.
  const double reach =
      std::max(std::abs(world.bounds.min_m.cwiseAbs().maxCoeff()), std::abs(world.bounds.max_m.cwiseAbs().maxCoeff())) +
      config.max_range_m;
  if (reach / config.voxel_m >= static_cast<double>(kKeyBias - 1))
    return InvalidArgument("survey: world too large for voxel_m (voxel index beyond 2^20)");

  // Sweep poses at uniform arc length along the closed path.
  std::vector<double> cumulative(path.size() + 1, 0.0);
  for (std::size_t k = 0; k < path.size(); ++k)
    cumulative[k + 1] = cumulative[k] + (path[(k + 1) % path.size()] - path[k]).norm();
  const double length = cumulative.back();
  if (!(length > 0.0)) return InvalidArgument("survey: path has zero length");
  const auto sweep_count = static_cast<std::size_t>(std::max(1.0, std::floor(length / config.sweep_spacing_m)));
  std::vector<PathPose> poses(sweep_count);
  const bool with_pose_error = config.pose_drift_m > 0.0 || config.pose_jitter_m > 0.0 || config.pose_jitter_deg > 0.0;
  const PoseDrift drift(config);
  const std::uint64_t jitter_seed = derive_seed(config.seed, 0x6a6974ULL);  // "jit"
  {
    std::size_t seg = 0;
    for (std::size_t k = 0; k < sweep_count; ++k) {
      const double s = static_cast<double>(k) * config.sweep_spacing_m;
      while (seg + 1 < path.size() && cumulative[seg + 1] < s) ++seg;
      const Eigen::Vector2d a = path[seg], b = path[(seg + 1) % path.size()];
      const double seg_len = cumulative[seg + 1] - cumulative[seg];
      const double f = seg_len > 0.0 ? (s - cumulative[seg]) / seg_len : 0.0;
      const Eigen::Vector2d xy = a + (b - a) * f;
      poses[k].position = {xy.x(), xy.y(), world.ground_height(xy.x(), xy.y()) + config.mount_height_m};
      poses[k].yaw = std::atan2(b.y() - a.y(), b.x() - a.x());
      poses[k].time_s = s / config.speed_mps;
      if (with_pose_error) {
        Eigen::Vector3d jitter_m, jitter_rad;
        for (int axis = 0; axis < 3; ++axis) {
          const auto ax = static_cast<std::size_t>(axis);
          jitter_m[axis] = config.pose_jitter_m * hash_gaussian(jitter_seed, 6 * k + ax);
          jitter_rad[axis] =
              config.pose_jitter_deg * (3.14159265358979323846 / 180.0) * hash_gaussian(jitter_seed, 6 * k + 3 + ax);
        }
        poses[k].exact = false;
        poses[k].estimated_position = poses[k].position + drift.at(s) + jitter_m;
        poses[k].estimated_rotation = (Eigen::AngleAxisd(poses[k].yaw + jitter_rad.z(), Eigen::Vector3d::UnitZ()) *
                                       Eigen::AngleAxisd(jitter_rad.y(), Eigen::Vector3d::UnitY()) *
                                       Eigen::AngleAxisd(jitter_rad.x(), Eigen::Vector3d::UnitX()))
                                          .toRotationMatrix();
      }
    }
  }

  return poses;
}

}  // namespace

Result<SurveyStats> run_survey(const RayCaster& scene, const World& world, const SurveyConfig& config,
                               const MapPointSink& sink, const SurveyProgress& on_progress) {
  const auto t_start = std::chrono::steady_clock::now();
  if (!sink) return InvalidArgument("survey: no sink");
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<PathPose> poses, sweep_poses(world, config));
  const std::size_t sweep_count = poses.size();

  const LidarConfig& lc = config.lidar;
  const int rings = static_cast<int>(lc.beam_elevations_deg.size());
  const int columns = lc.columns_per_sweep;
  const std::size_t rays_per_sweep = lc.rays_per_sweep();
  const double max_range = std::min(config.max_range_m, lc.max_range_m);
  std::vector<Eigen::Vector3d> directions(rays_per_sweep);
  for (int col = 0; col < columns; ++col)
    for (int ring = 0; ring < rings; ++ring)
      directions[static_cast<std::size_t>(col) * static_cast<std::size_t>(rings) + static_cast<std::size_t>(ring)] =
          beam_direction(lc, ring, col);

  const auto batch = static_cast<std::size_t>(config.sweeps_per_batch);
  std::vector<SurveyHit> hits(batch * rays_per_sweep);
  std::vector<std::uint32_t> shard_order(hits.size());
  const long voxel_quanta = std::lround(config.voxel_m / kQuantum_m);
  const auto count_limit = static_cast<std::uint32_t>(
      std::min<long>(0x7fffffffL / voxel_quanta, 0xffffffffL / std::lround(255.0 / kIntensityQuantum)));
  std::vector<VoxelTable> tables(kShards, VoxelTable(count_limit));
  SurveyStats stats;
  stats.sweeps = sweep_count;
  const double inv_voxel = 1.0 / config.voxel_m;
  const std::uint64_t material_seed = derive_seed(config.seed, 0x6d6174ULL);  // "mat": foliage, glass

  for (std::size_t first = 0; first < sweep_count; first += batch) {
    const std::size_t n_sweeps = std::min(batch, sweep_count - first);
    const std::size_t n_rays = n_sweeps * rays_per_sweep;
    // 1. Cast every ray of the batch in parallel; each writes its own slot.
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, n_sweeps * static_cast<std::size_t>(columns), 32),
        [&](const tbb::blocked_range<std::size_t>& range) {
          for (std::size_t item = range.begin(); item != range.end(); ++item) {
            const std::size_t sw = item / static_cast<std::size_t>(columns);
            const std::size_t col = item % static_cast<std::size_t>(columns);
            const PathPose& pose = poses[first + sw];
            const double cy = std::cos(pose.yaw), sy = std::sin(pose.yaw);
            for (int ring = 0; ring < rings; ++ring) {
              const std::size_t local = col * static_cast<std::size_t>(rings) + static_cast<std::size_t>(ring);
              SurveyHit& out = hits[sw * rays_per_sweep + local];
              out.key = kEmptyKey;
              const Eigen::Vector3d& dl = directions[local];
              const Eigen::Vector3d d(cy * dl.x() - sy * dl.y(), sy * dl.x() + cy * dl.y(), dl.z());
              const std::uint64_t ray_key = (first + sw) * rays_per_sweep + local;
              const RayHit hit = scene.cast(
                  pose.position, d, max_range + 0.5,
                  ray_context(material_seed, ray_key, pose.time_s + firing_offset_s(lc, ring, static_cast<int>(col))));
              double range_m;
              float intensity;
              if (!measure_return(lc, hit, config.seed, ray_key, range_m, intensity) || range_m > max_range) continue;
              const Eigen::Vector3d p =
                  pose.exact ? Eigen::Vector3d(pose.position + d * range_m)
                             : Eigen::Vector3d(pose.estimated_position + pose.estimated_rotation * (dl * range_m));
              const double vx = std::floor(p.x() * inv_voxel), vy = std::floor(p.y() * inv_voxel),
                           vz = std::floor(p.z() * inv_voxel);
              out.key =
                  pack_key(static_cast<std::int64_t>(vx), static_cast<std::int64_t>(vy), static_cast<std::int64_t>(vz));
              // Clamped one quantum inside the voxel's faces so every centroid stays
              // strictly inside its voxel (floor(x / voxel) finds it again).
              const auto quantise = [&](double offset) {
                return static_cast<std::int32_t>(
                    std::clamp<long>(std::lround(offset / kQuantum_m), 1, voxel_quanta - 1));
              };
              out.qx = quantise(p.x() - vx * config.voxel_m);
              out.qy = quantise(p.y() - vy * config.voxel_m);
              out.qz = quantise(p.z() - vz * config.voxel_m);
              out.intensity_q =
                  static_cast<std::uint16_t>(std::lround(static_cast<double>(intensity) / kIntensityQuantum));
              out.surface = hit.surface;
            }
          }
        });
    // 2. Counting sort of the returns by shard, keeping batch order within one.
    std::size_t starts[kShards + 1] = {};
    for (std::size_t k = 0; k < n_rays; ++k)
      if (hits[k].key != kEmptyKey) ++starts[(mix64(hits[k].key) >> (64 - kShardBits)) + 1];
    for (int s = 0; s < kShards; ++s) starts[s + 1] += starts[s];
    std::size_t fill[kShards];
    std::copy(starts, starts + kShards, fill);
    for (std::size_t k = 0; k < n_rays; ++k)
      if (hits[k].key != kEmptyKey)
        shard_order[fill[mix64(hits[k].key) >> (64 - kShardBits)]++] = static_cast<std::uint32_t>(k);
    stats.rays += n_rays;
    stats.hits += starts[kShards];
    // 3. Each shard's table is filled by one task.
    tbb::parallel_for(0, kShards, [&](int s) {
      for (std::size_t k = starts[s]; k < starts[s + 1]; ++k)
        tables[static_cast<std::size_t>(s)].add(hits[shard_order[k]]);
    });
    if (on_progress) on_progress(first + n_sweeps, sweep_count);
  }
  std::vector<SurveyHit>().swap(hits);
  std::vector<std::uint32_t>().swap(shard_order);

  // Centroids, sorted by voxel key, streamed in chunks. Tables are emptied
  // one by one into a flat array, so the peak holds the voxels about once.
  std::vector<VoxelEntry> voxels;
  std::size_t total = 0;
  for (const VoxelTable& t : tables) total += t.size();
  voxels.reserve(total);
  for (VoxelTable& t : tables) t.move_to(voxels);
  tbb::parallel_sort(voxels.begin(), voxels.end(),
                     [](const VoxelEntry& a, const VoxelEntry& b) { return a.key < b.key; });
  stats.voxels = voxels.size();
  std::vector<MapPoint> chunk;
  chunk.reserve(std::min(config.chunk_points, voxels.size()));
  for (std::size_t k = 0; k < voxels.size(); ++k) {
    const VoxelEntry& e = voxels[k];
    std::int64_t ix, iy, iz;
    unpack_key(e.key, ix, iy, iz);
    const double n = e.count;
    MapPoint p;
    p.x_m = static_cast<double>(ix) * config.voxel_m + static_cast<double>(e.sx) / n * kQuantum_m;
    p.y_m = static_cast<double>(iy) * config.voxel_m + static_cast<double>(e.sy) / n * kQuantum_m;
    p.z_m = static_cast<double>(iz) * config.voxel_m + static_cast<double>(e.sz) / n * kQuantum_m;
    p.intensity = static_cast<float>(static_cast<double>(e.sum_intensity) / n * kIntensityQuantum);
    p.surface = e.surface;
    chunk.push_back(p);
    if (chunk.size() == config.chunk_points || k + 1 == voxels.size()) {
      FLEETMAP_RETURN_IF_ERROR(sink(chunk));
      chunk.clear();
    }
  }
  stats.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return stats;
}

Result<std::vector<MapPoint>> run_survey_to_vector(const RayCaster& scene, const World& world,
                                                   const SurveyConfig& config, SurveyStats* stats) {
  std::vector<MapPoint> all;
  auto result = run_survey(scene, world, config, [&](const std::vector<MapPoint>& chunk) {
    all.insert(all.end(), chunk.begin(), chunk.end());
    return Status::Ok();
  });
  if (!result.ok()) return result.status();
  if (stats) *stats = result.value();
  return all;
}

}  // namespace fleetmap::sim

namespace fleetmap::sim {

Result<std::vector<SurveyViewpoint>> survey_viewpoints(const World& world, const SurveyConfig& config) {
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<PathPose> poses, sweep_poses(world, config));
  const double max_range = std::min(config.max_range_m, config.lidar.max_range_m);
  std::vector<SurveyViewpoint> out;
  out.reserve(poses.size());
  const std::vector<double>& beams = config.lidar.beam_elevations_deg;  // ascending (validated)
  const int beam_count = evenly_spaced_beams(beams);
  for (const PathPose& pose : poses) {
    out.push_back(
        {pose.exact ? pose.position : pose.estimated_position, max_range, beams.front(), beams.back(), beam_count});
  }
  return out;
}

}  // namespace fleetmap::sim
