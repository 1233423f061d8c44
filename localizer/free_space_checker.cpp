#include "localizer/free_space_checker.hpp"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <utility>

#include "localizer/free_space_tile_tree.hpp"
#include "localizer/hit_voxel_keys.hpp"
#include "localizer/horizon_sectors.hpp"
#include "localizer/ray_selection.hpp"
#include "localizer/segment_tiles.hpp"
#include "localizer/tile_regions.hpp"
#include "localizer/voxel_column_index.hpp"
#include "localizer/voxel_key.hpp"
#include "localizer/voxel_ray_walk.hpp"

namespace fleetmap {
namespace {

std::int32_t floor_div(std::int32_t a, std::int32_t b) {
  const std::int32_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

// The tile of voxel keys visited in order along a ray: the last tile's key
// range is kept, so only a step across a tile border divides (a ray changes
// tile at most every voxels_per_tile voxels per axis).
class RayTileTracker {
 public:
  explicit RayTileTracker(std::int32_t voxels_per_tile) : voxels_per_tile_(voxels_per_tile) {}
  // Whether `key` lies in another tile than the previous key (true for the
  // first); tile() is then its tile.
  bool entered_tile(const octomap::OcTreeKey& key) {
    const std::int32_t x = static_cast<std::int32_t>(key[0]) - kKeyCenter;
    const std::int32_t y = static_cast<std::int32_t>(key[1]) - kKeyCenter;
    const auto n = static_cast<std::uint32_t>(voxels_per_tile_);
    if (have_ && static_cast<std::uint32_t>(x - x0_) < n && static_cast<std::uint32_t>(y - y0_) < n) return false;
    tile_ = TileKey{floor_div(x, voxels_per_tile_), floor_div(y, voxels_per_tile_)};
    x0_ = tile_.ix * voxels_per_tile_;
    y0_ = tile_.iy * voxels_per_tile_;
    have_ = true;
    return true;
  }
  TileKey tile() const { return tile_; }
  // The key's column within the tile entered last (entered_tile's key).
  std::int32_t local_x(const octomap::OcTreeKey& key) const {
    return static_cast<std::int32_t>(key[0]) - kKeyCenter - x0_;
  }
  std::int32_t local_y(const octomap::OcTreeKey& key) const {
    return static_cast<std::int32_t>(key[1]) - kKeyCenter - y0_;
  }

 private:
  const std::int32_t voxels_per_tile_;
  TileKey tile_{0, 0};
  std::int32_t x0_ = 0, y0_ = 0;
  bool have_ = false;
};

// What check()'s walk of one ray met, in order: a tile entered (surface
// null; tree: its octree, null outside the window) or an occupied voxel
// crossed (tree: its tile's).
template <typename Tree>
struct RayEvent {
  octomap::OcTreeKey key;
  TileKey tile;
  const Tree* tree;
  const VoxelSurface* surface;
  int region = -1;  // >= 0: the ray enters this region of its tile (region_grid > 1)
};

// Per-thread scratch of the ray checks, reused scan after scan.
template <typename Tree>
struct RayScratchOf {
  std::vector<TileRayCounts> counts;
  std::vector<ViolatedVoxel> violated;  // check()'s, when its caller asks
  std::vector<SurveySight> sights;      // hidden_from_survey
  std::vector<RayEvent<Tree>> events;   // check()'s, one ray's: capacity for its longest walk
};

// Asks for the cache lines of [p, p + bytes) (at most three).
inline void prefetch_span(const void* p, std::size_t bytes) {
  const char* c = static_cast<const char*>(p);
  __builtin_prefetch(c);
  if (bytes > 64) __builtin_prefetch(c + 64);
  if (bytes > 1) __builtin_prefetch(c + bytes - 1);
}

// A ray's regions of one tile into its counts (TileRayCounts::region_*).
void add_region_bits(TileRayCounts& counts, std::uint32_t crossed, std::uint32_t violated) {
  for (int i = 0; i < kMaxTileRegions; ++i) {
    const std::uint32_t bit = std::uint32_t{1} << i;
    if (crossed & bit) ++counts.region_rays[i];
    if (violated & bit) ++counts.region_violating_rays[i];
  }
}

TileRayCounts& counts_of(std::vector<TileRayCounts>& counts, TileKey key) {
  for (TileRayCounts& c : counts) {
    if (c.key == key) return c;
  }
  counts.push_back(TileRayCounts{key});
  return counts.back();
}

// Whether a sorted list of packed keys holds one within `radius` voxels
// (Chebyshev) of `key`: per (x, y) column of the block one binary search
// for the z range, which is contiguous in the packing.
bool has_key_near(const std::vector<std::uint64_t>& sorted_keys, const octomap::OcTreeKey& key, int radius) {
  const int z_lo = std::max(0, static_cast<int>(key[2]) - radius);
  const int z_hi = std::min(65535, static_cast<int>(key[2]) + radius);
  for (int dx = -radius; dx <= radius; ++dx) {
    for (int dy = -radius; dy <= radius; ++dy) {
      const int x = static_cast<int>(key[0]) + dx, y = static_cast<int>(key[1]) + dy;
      if (x < 0 || y < 0 || x > 65535 || y > 65535) continue;
      const auto column = [&](int z) {
        return pack(octomap::OcTreeKey(static_cast<octomap::key_type>(x), static_cast<octomap::key_type>(y),
                                       static_cast<octomap::key_type>(z)));
      };
      const auto it = std::lower_bound(sorted_keys.begin(), sorted_keys.end(), column(z_lo));
      if (it != sorted_keys.end() && *it <= column(z_hi)) return true;
    }
  }
  return false;
}

// What the map points around a ray's closest approach say of which side of
// the ray the surface lies on (FreeSpaceChecker::check's beside test): the
// offsets perpendicular to the ray (their mean, and their reach along
// kSideDirections directions square to it) and the points' moments (their
// plane). Positions are relative to the closest approach.
class SideSums {
 public:
  static constexpr int kSideDirections = 32;
  explicit SideSums(const Eigen::Vector3d& u) : u_(u) {
    const Eigen::Vector3d a = u.unitOrthogonal(), b = u.cross(a);
    const Circle& circle = unit_circle();
    for (int k = 0; k < kSideDirections; ++k) {
      directions_[k] = circle.cos[k] * a + circle.sin[k] * b;
      reach_[k] = -std::numeric_limits<double>::infinity();
    }
  }
  void add(const Eigen::Vector3d& q) {
    const Eigen::Vector3d offset = q - u_ * q.dot(u_);
    offset_sum_ += offset;
    position_sum_ += q;
    moment_sum_ += q * q.transpose();
    for (int k = 0; k < kSideDirections; ++k) reach_[k] = std::max(reach_[k], offset.dot(directions_[k]));
    ++n;
  }
  double mean_offset_norm() const { return n ? (offset_sum_ / static_cast<double>(n)).norm() : 0.0; }
  // Whether some direction square to the ray has every point reach past the
  // ray by at most tolerance_m: the surface lies on one side of the ray and
  // the ray does not go through it.
  bool one_sided(double tolerance_m) const {
    for (int k = 0; k < kSideDirections; ++k) {
      if (reach_[k] <= tolerance_m) return true;
    }
    return false;
  }
  // Whether the points are planar (smallest eigenvalue <= planarity_ratio
  // times the middle one) and the ray meets that plane at |cos| below
  // min_incidence_cos.
  bool grazing_plane(double planarity_ratio, double min_incidence_cos) const {
    if (n < 3) return false;
    const double count = static_cast<double>(n);
    const Eigen::Vector3d mean = position_sum_ / count;
    const Eigen::Matrix3d covariance = moment_sum_ / count - mean * mean.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
    eig.computeDirect(covariance);
    const Eigen::Vector3d& ev = eig.eigenvalues();  // ascending
    if (!(ev(0) >= -1e-12 && ev(0) <= planarity_ratio * ev(1))) return false;
    return std::abs(eig.eigenvectors().col(0).normalized().dot(u_)) < min_incidence_cos;
  }
  std::uint32_t n = 0;

 private:
  // cos and sin of the kSideDirections angles, the same values the
  // constructor computed for every ray (two SideSums per rim test) before.
  struct Circle {
    double cos[kSideDirections], sin[kSideDirections];
  };
  static const Circle& unit_circle() {
    static const Circle circle = [] {
      Circle c;
      for (int k = 0; k < kSideDirections; ++k) {
        // volatile: libm's cos and sin at run time, as before, not the
        // compiler's (correctly rounded) constant folding, which may differ in the last bit.
        const volatile double angle = 2.0 * 3.14159265358979323846 * k / kSideDirections;
        c.cos[k] = std::cos(angle);
        c.sin[k] = std::sin(angle);
      }
      return c;
    }();
    return circle;
  }
  Eigen::Vector3d u_;
  Eigen::Vector3d offset_sum_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d position_sum_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d moment_sum_ = Eigen::Matrix3d::Zero();
  Eigen::Vector3d directions_[kSideDirections];
  double reach_[kSideDirections];
};

}  // namespace

struct FreeSpaceChecker::Scratch {
  Scratch(int num_threads, std::size_t support_scans)
      : arena(num_threads > 0 ? num_threads : tbb::task_arena::automatic), recent_hit_keys(support_scans - 1) {}
  tbb::task_arena arena;
  tbb::enumerable_thread_specific<RayScratchOf<TileTree>> per_thread;
  std::vector<std::uint64_t> hit_keys;  // packed voxel keys of the scan's hits, sorted (support test)
  std::vector<std::uint32_t> ray_hits;  // the hits rays are cast to (select_ray_hits)
  std::vector<float> ray_weights;       // ...its scratch
  // The hit keys of the scans before this one (support_scans - 1 of
  // them), a ring whose oldest entry is recent_hit_keys[next_recent]; each
  // scan's list is swapped in, so no allocation once they have grown.
  std::vector<std::vector<std::uint64_t>> recent_hit_keys;
  std::size_t next_recent = 0;
  std::mutex busy;  // check() is not reentrant: the scratch is shared
};

// The tree of a tile in a key-sorted snapshot of the resident tiles, or null.
template <typename Trees>
auto find_tile_tree(const Trees& trees, TileKey key) -> decltype(trees.begin()->second.get()) {
  const auto it =
      std::lower_bound(trees.begin(), trees.end(), key, [](const auto& entry, TileKey k) { return entry.first < k; });
  return it != trees.end() && it->first == key ? it->second.get() : nullptr;
}

// Walks the voxels of the ray from `from` to `to` through the resident
// tiles of a key-sorted snapshot, looking each tile up once per run of
// voxels in it, and calls visit(tree, surface) for every occupied voxel;
// stops early (and returns true) when visit does. False also for a ray
// outside the key space.
template <typename Trees, typename Visit>
bool any_surface_on_ray(const VoxelRayWalk& walk, const octomap::point3d& from, const octomap::point3d& to,
                        const Trees& trees, std::int32_t voxels_per_tile, Visit&& visit) {
  RayTileTracker tiles(voxels_per_tile);
  decltype(trees.begin()->second.get()) tree = nullptr;
  bool found = false;
  walk.walk(from, to, [&](const octomap::OcTreeKey& key) {
    if (tiles.entered_tile(key)) tree = find_tile_tree(trees, tiles.tile());
    if (!tree) return false;  // a tile outside the window: nothing known there
    const VoxelSurface* s = tree->surface(key);
    found = s && visit(*tree, *s);
    return found;
  });
  return found;
}

// Whether a ray from origin_m along the unit u goes through the map's surface
// in this voxel short of stop_t rather than beside it (check() says why):
// within sqrt(clearance2) of one of the voxel's points, and at a clear angle
// to their plane when they are planar. *along, when given: where it came
// closest; without it the first point near enough answers.
bool ray_meets_surface(const std::vector<Eigen::Vector3f>& points_m, const VoxelSurface& surface,
                       const Eigen::Vector3d& origin_m, const Eigen::Vector3d& u, double stop_t, double clearance2,
                       double min_incidence_cos, double* along) {
  if (surface.normal.squaredNorm() > 0.5f && std::abs(surface.normal.cast<double>().dot(u)) < min_incidence_cos) {
    return false;
  }
  double best = clearance2;
  bool near = false;
  for (std::uint32_t k = 0; k < surface.point_count; ++k) {
    const Eigen::Vector3d w = points_m[surface.first_point + k].cast<double>() - origin_m;
    const double a = w.dot(u);
    const double off2 = (w - u * a).squaredNorm();
    if (a > 0.0 && a <= stop_t && off2 <= best) {
      if (!along) return true;  // whether, not where: the first point settles it
      best = off2;
      *along = a;
      near = true;
    }
  }
  return near;
}

Result<std::unique_ptr<FreeSpaceChecker>> FreeSpaceChecker::create(const FreeSpaceSettings& settings,
                                                                   double tile_size_m) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (!(tile_size_m > 0.0) || !std::isfinite(tile_size_m)) return InvalidArgument("free space: tile size must be > 0");
  const double ratio = tile_size_m / settings.resolution_m;
  const double rounded = std::round(ratio);
  if (rounded < 1.0 || std::abs(ratio - rounded) > 1e-9 * ratio) {
    std::ostringstream message;
    message << "free space: resolution " << settings.resolution_m << " m does not divide the tile size " << tile_size_m
            << " m";
    return InvalidArgument(message.str());
  }
  return std::unique_ptr<FreeSpaceChecker>(
      new FreeSpaceChecker(settings, tile_size_m, static_cast<std::int32_t>(rounded)));
}

FreeSpaceChecker::FreeSpaceChecker(const FreeSpaceSettings& settings, double tile_size_m, std::int32_t voxels_per_tile)
    : settings_(settings),
      tile_size_m_(tile_size_m),
      voxels_per_tile_(voxels_per_tile),
      ray_walk_(std::make_unique<const VoxelRayWalk>(settings.resolution_m)),
      scratch_(std::make_unique<Scratch>(settings.num_threads, settings.support_scans)) {}

FreeSpaceChecker::~FreeSpaceChecker() = default;

void FreeSpaceChecker::select_rays(const Eigen::Vector3d& origin_m, const std::vector<Eigen::Vector3d>& hits_m,
                                   std::vector<std::uint32_t>& chosen, std::vector<float>& weights) const {
  RaySelectionSettings selection;
  selection.max_rays = settings_.max_rays;
  selection.range_exponent = settings_.ray_range_exponent;
  selection.max_ray_length_m = settings_.max_ray_length_m;
  select_ray_hits(selection, origin_m, hits_m, chosen, weights);
}

Result<std::vector<TileRayCounts>> FreeSpaceChecker::check(const Eigen::Vector3d& origin_m,
                                                           const std::vector<Eigen::Vector3d>& hits_m,
                                                           const std::vector<Eigen::Vector3f>* surface_normals,
                                                           std::vector<ViolatedVoxel>* violated,
                                                           const HitVoxelKeys* given_keys) const {
  if (violated) violated->clear();
  if (given_keys && given_keys->hits != hits_m.size()) return InvalidArgument("free space: hit keys of other hits");
  if (!origin_m.allFinite()) return InvalidArgument("free space: non-finite ray origin");
  if (surface_normals && surface_normals->size() != hits_m.size()) {
    return InvalidArgument("free space: one surface normal per hit");
  }
  std::vector<TileRayCounts> result;
  if (hits_m.empty()) return result;
  // A snapshot of the octrees: tiles loading meanwhile do not disturb this scan.
  std::vector<std::pair<TileKey, std::shared_ptr<const TileTree>>> trees;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    trees.assign(tiles_.begin(), tiles_.end());  // sorted by key
  }
  if (trees.empty()) return result;
  auto find_tree = [&](TileKey key) -> const TileTree* { return find_tile_tree(trees, key); };

  const double clearance2 = settings_.point_clearance_m * settings_.point_clearance_m;
  const double edge_radius2 = settings_.edge_radius_m * settings_.edge_radius_m;
  const double edge_wide_radius =
      std::max(settings_.edge_radius_m, settings_.edge_sparse_radius_m);  // 0 (off): the narrow sphere only
  const double edge_wide_radius2 = edge_wide_radius * edge_wide_radius;
  const octomap::point3d origin(static_cast<float>(origin_m.x()), static_cast<float>(origin_m.y()),
                                static_cast<float>(origin_m.z()));
  std::lock_guard<std::mutex> busy(scratch_->busy);
  auto& scratch = scratch_->per_thread;
  std::vector<std::uint32_t>& ray_hits = scratch_->ray_hits;
  select_rays(origin_m, hits_m, ray_hits, scratch_->ray_weights);
  const std::size_t rays = ray_hits.size();
  const TileRegionGrid regions{settings_.region_grid, voxels_per_tile_};
  const bool by_region = settings_.region_grid > 1;
  for (auto& local : scratch) {
    local.counts.clear();
    local.violated.clear();
  }
  // Every hit of the scan (not only the subsampled rays) supports the voxels around it.
  const int support_radius = settings_.support_radius_voxels;
  std::vector<std::uint64_t>& hit_keys = scratch_->hit_keys;
  hit_keys.clear();
  if (support_radius > 0 && given_keys) {
    hit_keys.assign(given_keys->unique.begin(), given_keys->unique.end());  // the same keys, sorted once
  } else if (support_radius > 0) {
    hit_keys.reserve(hits_m.size());
    for (const Eigen::Vector3d& h : hits_m) {
      octomap::OcTreeKey key;
      if (ray_walk_->key_of(h.x(), h.y(), h.z(), key)) hit_keys.push_back(pack(key));
    }
    std::sort(hit_keys.begin(), hit_keys.end());
    hit_keys.erase(std::unique(hit_keys.begin(), hit_keys.end()), hit_keys.end());
  }
  const std::vector<std::vector<std::uint64_t>>& recent = scratch_->recent_hit_keys;
  auto supported = [&](const octomap::OcTreeKey& key) {
    if (support_radius <= 0) return false;
    if (has_key_near(hit_keys, key, support_radius)) return true;
    // An earlier scan's hit supports only its own voxel: over the window a
    // ring lands beside each surface many times (the robot moves), so its
    // block would also excuse displaced points just in front of a surface.
    const std::uint64_t packed = pack(key);
    for (const std::vector<std::uint64_t>& keys : recent) {
      if (std::binary_search(keys.begin(), keys.end(), packed)) return true;
    }
    return false;
  };
  scratch_->arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays, 32), [&](const tbb::blocked_range<std::size_t>& range) {
      auto& local = scratch.local();
      for (std::size_t r = range.begin(); r != range.end(); ++r) {
        const std::size_t index = ray_hits[r];
        const Eigen::Vector3d d = hits_m[index] - origin_m;
        const double length = d.norm();
        if (!std::isfinite(length) || length > settings_.max_ray_length_m) continue;
        // |cos| of the ray against the surface normal: the surface's own when
        // known, and for a beam pointing down the ground's too (a beam that
        // ends on the foot of a wall also runs just above the ground): the
        // more grazing of the two.
        double incidence = 1.0;
        const Eigen::Vector3f* normal = surface_normals ? &(*surface_normals)[index] : nullptr;
        if (normal && normal->squaredNorm() > 0.5f) incidence = std::abs(d.dot(normal->cast<double>())) / length;
        if (d.z() < 0.0) incidence = std::min(incidence, -d.z() / length);
        const double margin = std::clamp(settings_.surface_clearance_m / std::max(incidence, 1e-6),
                                         settings_.stop_margin_m, settings_.max_stop_margin_m);
        if (length - margin <= settings_.resolution_m) continue;
        const Eigen::Vector3d end_m = origin_m + d * ((length - margin) / length);
        const octomap::point3d end(static_cast<float>(end_m.x()), static_cast<float>(end_m.y()),
                                   static_cast<float>(end_m.z()));
        // Whether the ray really goes through the map's surface in this voxel,
        // short of its stop point, rather than beside it: it passes within
        // point_clearance_m of one of the voxel's map points before the stop
        // point and, where those points are planar, at a clear angle to their
        // plane (|n.u| >= min_incidence_cos: a grazing ray runs along a facade
        // or the ground for metres while proving nothing). A ray that clips a
        // voxel's corner, an edge or the side of a pole misses its points.
        const Eigen::Vector3d u = d / length;
        const double stop_t = length - margin;
        // The rim test (see FreeSpaceSettings::edge_radius_m): the map
        // points within edge_radius_m of `closest` (the ray's point nearest
        // the map), over the voxel block around it, and whether their offsets
        // perpendicular to the ray lean to one side.
        // Calls visit(tree, surface, offset) for each occupied voxel of the
        // 3x3x3 block around key (in whichever tile's octree it lies).
        auto for_each_in_block = [&](const octomap::OcTreeKey& key, auto&& visit) {
          for (int dz = -1; dz <= 1; ++dz) {
            for (int dy = -1; dy <= 1; ++dy) {
              for (int dx = -1; dx <= 1; ++dx) {
                const int x = key[0] + dx, y = key[1] + dy, z = key[2] + dz;
                if (x < 0 || y < 0 || z < 0 || x > 65535 || y > 65535 || z > 65535) continue;
                const TileTree* t = find_tree(
                    TileKey{floor_div(x - kKeyCenter, voxels_per_tile_), floor_div(y - kKeyCenter, voxels_per_tile_)});
                const VoxelSurface* s = t ? t->surface(octomap::OcTreeKey(static_cast<octomap::key_type>(x),
                                                                          static_cast<octomap::key_type>(y),
                                                                          static_cast<octomap::key_type>(z)))
                                          : nullptr;
                if (s) visit(*t, *s, dx != 0 || dy != 0 || dz != 0);
              }
            }
          }
        };
        // Whether the ray passes beside the map's surface around `closest`
        // rather than through it (FreeSpaceSettings::edge_radius_m and
        // side_tolerance_m): over the sphere of edge_radius_m, or the wider
        // one for a sparsely sampled surface, the points lean to one side
        // of the ray (a rim), lie on one side of it altogether (a top the
        // ray skims over, along or across), or form a plane the ray meets
        // at a grazing angle.
        auto passes_beside_surface = [&](const octomap::OcTreeKey& key, const VoxelSurface& voxel,
                                         const Eigen::Vector3d& closest) {
          SideSums narrow(u), wide(u);
          for_each_in_block(key, [&](const TileTree& t, const VoxelSurface& s, bool) {
            for (std::uint32_t i = 0; i < s.point_count; ++i) {
              const Eigen::Vector3d q = t.points_m[s.first_point + i].cast<double>() - closest;
              const double q2 = q.squaredNorm();
              if (q2 > edge_wide_radius2) continue;
              wide.add(q);
              if (q2 <= edge_radius2) narrow.add(q);
            }
          });
          const bool use_narrow = narrow.n >= settings_.edge_min_points;
          if (!use_narrow && !(settings_.edge_sparse_radius_m > 0.0 && wide.n >= settings_.edge_min_points)) {
            return false;  // too few points to judge: the clearance alone decides
          }
          const SideSums& sums = use_narrow ? narrow : wide;
          const double radius = use_narrow ? settings_.edge_radius_m : settings_.edge_sparse_radius_m;
          if (sums.mean_offset_norm() >= settings_.edge_centroid_ratio * radius) return true;
          if (settings_.side_tolerance_m > 0.0 && sums.one_sided(settings_.side_tolerance_m)) return true;
          return settings_.neighbourhood_incidence && voxel.normal.squaredNorm() < 0.5f &&
                 sums.grazing_plane(settings_.planarity_ratio, settings_.min_incidence_cos);
        };
        // Whether the ray crosses the surface; where it comes closest is
        // read only for the few crossings the rim test judges.
        auto crosses_surface = [&](const TileTree& t, const VoxelSurface& surface) {
          return ray_meets_surface(t.points_m, surface, origin_m, u, stop_t, clearance2, settings_.min_incidence_cos,
                                   nullptr);
        };
        auto closest_along = [&](const TileTree& t, const VoxelSurface& surface) {
          double along = 0.0;
          ray_meets_surface(t.points_m, surface, origin_m, u, stop_t, clearance2, settings_.min_incidence_cos, &along);
          return along;
        };
        // Walk the keys; tiles change rarely along a ray, so the last tree is cached.
        RayTileTracker tiles(voxels_per_tile_);
        const TileTree* tree = nullptr;
        TileRayCounts* counts = nullptr;
        bool violated_here = false;
        bool supported_here = false;
        bool permeable_here = false;
        bool foliage_here = false;
        // Regions of the tile this ray crossed and violated (region_grid > 1).
        RayRegionTracker region(regions);
        std::uint32_t regions_crossed = 0, regions_violated = 0;
        std::uint32_t region_bit = 0;  // the judged event's region (events in the walk's order)
        auto close_tile = [&] {
          if (counts && supported_here && !violated_here) ++counts->supported_rays;
          if (counts && permeable_here) ++counts->permeable_rays;
          if (counts && foliage_here && !violated_here) ++counts->foliage_rays;
          if (counts && regions_crossed) add_region_bits(*counts, regions_crossed, regions_violated);
        };
        // Whether this voxel lies in foliage's fringe: of its occupied
        // neighbours (26), at least 3 and at least as many permeable as
        // solid. A lone "permeable" voxel at a thick wall's corner (two
        // faces and the top in one voxel) must not excuse the wall.
        auto beside_foliage = [&](const octomap::OcTreeKey& key) {
          int permeable = 0, solid = 0;
          for_each_in_block(key, [&](const TileTree&, const VoxelSurface& s, bool neighbour) {
            if (neighbour) ++(s.permeable ? permeable : solid);
          });
          return permeable >= 3 && permeable >= solid;
        };
        // Out of line (rare), so that the walk's per-voxel test inlines.
        auto enter_tile = [&](TileKey tile, const TileTree* tile_tree) __attribute__((noinline)) {
          close_tile();
          tree = tile_tree;  // find_tree(tile), looked up by the walk
          violated_here = false;
          supported_here = false;
          permeable_here = false;
          foliage_here = false;
          regions_crossed = regions_violated = 0;
          region_bit = 0;
          counts = nullptr;
          if (tree) {
            counts = &counts_of(local.counts, tile);
            ++counts->rays;  // a ray re-entering a tile (rare) counts again, with its violation flag reset
          }
        };
        auto cross_occupied = [&](const octomap::OcTreeKey& key, const VoxelSurface& surface)
            __attribute__((noinline)) {
          if (surface.permeable) {
            permeable_here = true;  // what a volume of scatterers lets through
            return;
          }
          if (!crosses_surface(*tree, surface)) return;
          if (supported(key)) {
            supported_here = true;
            return;
          }
          // Last, as it reads the block's points: only unsupported crossings get here.
          if (settings_.edge_radius_m > 0.0 &&
              passes_beside_surface(key, surface, origin_m + u * closest_along(*tree, surface)))
            return;
          if (settings_.foliage_fringe && beside_foliage(key)) {
            foliage_here = true;
            return;
          }
          ++counts->violated_voxels;
          if (violated)
            local.violated.push_back(ViolatedVoxel{counts->key, static_cast<std::uint32_t>(index), pack(key)});
          regions_violated |= region_bit;
          if (!violated_here) {
            ++counts->violating_rays;
            violated_here = true;
          }
        };
        // The walk first, recording the tiles entered and the occupied
        // voxels crossed, each crossed voxel's surface asked from memory as
        // it is found; then every crossing's first points asked for; then
        // the events judged in the walk's order, exactly as a walk judging
        // each as it came would. The crossings' reads (surface, then its
        // points) are cache misses that depend on each other; asked for
        // together they overlap instead of waiting one after the other.
        // Sized once for the walk's bound on its keys (one crossing a key,
        // and as many tile entries), so that a push rarely has to grow it.
        auto& events = local.events;
        const std::size_t max_events = 2 * (3 * static_cast<std::size_t>(stop_t / settings_.resolution_m) + 8);
        if (events.size() < max_events) events.resize(max_events);
        std::size_t n_events = 0;
        auto record = [&](const RayEvent<TileTree>& e) {
          if (n_events == events.size()) events.resize(2 * events.size());
          events[n_events++] = e;
        };
        const TileTree* walk_tree = nullptr;
        // Most voxels a ray passes are empty: that test is small and inlines into the walk.
        // Inlined into the walk's loop: as a call per voxel it costs a quarter of the monitor.
        ray_walk_->walk(
            origin, end, [&](const octomap::OcTreeKey& key) __attribute__((always_inline)) {
              if (tiles.entered_tile(key)) {
                walk_tree = find_tree(tiles.tile());
                record({key, tiles.tile(), walk_tree, nullptr});
                region.reset();
              }
              if (!walk_tree) return false;
              if (by_region && region.entered_region(tiles.local_x(key), tiles.local_y(key)))
                record({key, TileKey{0, 0}, walk_tree, nullptr, region.index()});
              if (const VoxelSurface* surface = walk_tree->surface(key)) {
                prefetch_span(surface, sizeof(VoxelSurface));
                record({key, TileKey{0, 0}, walk_tree, surface});
              }
              return false;  // walk on: every voxel of the ray
            });
        for (std::size_t k = 0; k < n_events; ++k) {
          const auto& e = events[k];
          if (e.surface && !e.surface->permeable && e.surface->point_count > 0) {
            prefetch_span(&e.tree->points_m[e.surface->first_point], e.surface->point_count * sizeof(Eigen::Vector3f));
          }
        }
        for (std::size_t k = 0; k < n_events; ++k) {
          const auto& e = events[k];
          if (e.surface) {
            cross_occupied(e.key, *e.surface);
          } else if (e.region >= 0) {
            region_bit = std::uint32_t{1} << e.region;
            regions_crossed |= region_bit;
          } else {
            enter_tile(e.tile, e.tree);
          }
        }
        close_tile();
      }
    });
  });
  if (!scratch_->recent_hit_keys.empty()) {  // this scan's hits become the newest of the recent scans
    std::swap(scratch_->recent_hit_keys[scratch_->next_recent], hit_keys);
    scratch_->next_recent = (scratch_->next_recent + 1) % scratch_->recent_hit_keys.size();
  }
  for (auto& local : scratch) {
    for (const TileRayCounts& c : local.counts) {
      TileRayCounts& total = counts_of(result, c.key);
      total.rays += c.rays;
      total.violating_rays += c.violating_rays;
      total.violated_voxels += c.violated_voxels;
      total.supported_rays += c.supported_rays;
      total.permeable_rays += c.permeable_rays;
      total.foliage_rays += c.foliage_rays;
      for (int i = 0; i < kMaxTileRegions; ++i) {
        total.region_rays[i] += c.region_rays[i];
        total.region_violating_rays[i] += c.region_violating_rays[i];
      }
    }
    if (violated) violated->insert(violated->end(), local.violated.begin(), local.violated.end());
  }
  std::sort(result.begin(), result.end(), [](const TileRayCounts& a, const TileRayCounts& b) { return a.key < b.key; });
  return result;
}

namespace {
// The map support of one voxel (FreeSpaceChecker::map_support): its own
// voxel first (most points of an intact map stop there), then the block
// around it column by column, whose columns may lie in a neighbouring
// tile's grid. The last tile's key range is kept, so a lookup divides only
// when it leaves that tile (hits come in voxel order, mostly in the tile of
// the hit before).
template <typename Trees>
class VoxelSupport {
 public:
  using Tree = decltype(std::declval<const Trees&>().begin()->second.get());
  VoxelSupport(const Trees& trees, std::int32_t voxels_per_tile, int radius)
      : trees_(trees), voxels_per_tile_(voxels_per_tile), radius_(radius) {}

  FreeSpaceChecker::PointSupport of(const octomap::OcTreeKey& key) {
    if (!in_last_tile(key[0], key[1])) enter(key[0], key[1]);
    const Tree own = last_tree_;
    if (!own) return FreeSpaceChecker::PointSupport::kNoTile;
    const int r = radius_;
    bool found = own->surface(key) != nullptr;
    const std::uint32_t z_lo = static_cast<std::uint32_t>(std::max(0, static_cast<int>(key[2]) - r));
    const std::uint32_t z_hi = static_cast<std::uint32_t>(std::min(65535, static_cast<int>(key[2]) + r));
    for (int dx = -r; dx <= r && !found; ++dx) {
      for (int dy = -r; dy <= r && !found; ++dy) {
        const int x = static_cast<int>(key[0]) + dx, y = static_cast<int>(key[1]) + dy;
        if (x < 0 || y < 0 || x > 65535 || y > 65535) continue;
        const Tree tree = in_last_tile(x, y)
                              ? own
                              : find_tile_tree(trees_, TileKey{floor_div(x - kKeyCenter, voxels_per_tile_),
                                                               floor_div(y - kKeyCenter, voxels_per_tile_)});
        found = tree && tree->occupied_index.any_in_column(static_cast<std::uint32_t>(x), static_cast<std::uint32_t>(y),
                                                           z_lo, z_hi);
      }
    }
    return found ? FreeSpaceChecker::PointSupport::kSupported : FreeSpaceChecker::PointSupport::kUnsupported;
  }

 private:
  bool in_last_tile(int x, int y) const {
    const auto n = static_cast<std::uint32_t>(voxels_per_tile_);
    return have_last_ && static_cast<std::uint32_t>(x - x0_) < n && static_cast<std::uint32_t>(y - y0_) < n;
  }
  void enter(int x, int y) {
    const TileKey tile{floor_div(x - kKeyCenter, voxels_per_tile_), floor_div(y - kKeyCenter, voxels_per_tile_)};
    last_tree_ = find_tile_tree(trees_, tile);
    x0_ = tile.ix * voxels_per_tile_ + kKeyCenter;
    y0_ = tile.iy * voxels_per_tile_ + kKeyCenter;
    have_last_ = true;
  }

  const Trees& trees_;
  const std::int32_t voxels_per_tile_;
  const int radius_;
  Tree last_tree_ = nullptr;
  int x0_ = 0, y0_ = 0;
  bool have_last_ = false;
};
}  // namespace

void FreeSpaceChecker::map_support(const std::vector<Eigen::Vector3d>& points_m, std::vector<PointSupport>& out) const {
  out.resize(points_m.size());
  std::vector<std::pair<TileKey, std::shared_ptr<const TileTree>>> trees;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    trees.assign(tiles_.begin(), tiles_.end());  // sorted by key
  }
  const int r = std::max(1, settings_.support_radius_voxels);
  scratch_->arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points_m.size(), 256),
                      [&](const tbb::blocked_range<std::size_t>& range) {
                        VoxelSupport<decltype(trees)> support(trees, voxels_per_tile_, r);
                        for (std::size_t i = range.begin(); i != range.end(); ++i) {
                          const Eigen::Vector3d& p = points_m[i];
                          octomap::OcTreeKey key;
                          out[i] = PointSupport::kNoTile;
                          if (!p.allFinite() || !ray_walk_->key_of(p.x(), p.y(), p.z(), key)) continue;
                          out[i] = support.of(key);
                        }
                      });
  });
}

void FreeSpaceChecker::hit_keys(const std::vector<Eigen::Vector3d>& hits_m, HitVoxelKeys& out) const {
  out.build(hits_m, [&](const Eigen::Vector3d& p, std::uint64_t& packed) {
    octomap::OcTreeKey key;
    if (!p.allFinite() || !ray_walk_->key_of(p.x(), p.y(), p.z(), key)) return false;
    packed = pack(key);
    return true;
  });
}

void FreeSpaceChecker::map_support(const HitVoxelKeys& keys, std::vector<PointSupport>& out) const {
  out.assign(keys.hits, PointSupport::kNoTile);  // hits without a key stay kNoTile
  std::vector<std::pair<TileKey, std::shared_ptr<const TileTree>>> trees;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    trees.assign(tiles_.begin(), tiles_.end());  // sorted by key
  }
  const int r = std::max(1, settings_.support_radius_voxels);
  scratch_->arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, keys.unique.size(), 256),
                      [&](const tbb::blocked_range<std::size_t>& range) {
                        VoxelSupport<decltype(trees)> support(trees, voxels_per_tile_, r);
                        for (std::size_t u = range.begin(); u != range.end(); ++u) {
                          const std::uint64_t packed = keys.unique[u];
                          const octomap::OcTreeKey key(static_cast<octomap::key_type>(packed >> 32),
                                                       static_cast<octomap::key_type>(packed >> 16),
                                                       static_cast<octomap::key_type>(packed));
                          const PointSupport s = support.of(key);
                          for (std::uint32_t k = keys.run_begin[u]; k != keys.run_begin[u + 1]; ++k) {
                            out[keys.sorted[k].index] = s;
                          }
                        }
                      });
  });
}

void FreeSpaceChecker::map_horizon(const Eigen::Vector3d& origin_m, std::vector<float>& horizon_m,
                                   const std::vector<std::uint8_t>* wanted) const {
  std::fill(horizon_m.begin(), horizon_m.end(), 0.0f);
  if (horizon_m.empty() || !origin_m.allFinite()) return;
  if (wanted && wanted->size() != horizon_m.size()) wanted = nullptr;
  const double reach = 0.7072 * settings_.coverage_column_m;  // a column's half diagonal
  // The tiles farthest first: raising is a maximum, so the order changes no
  // sector, but once the far columns have raised theirs a nearer column
  // mostly raises nothing, which raise_horizon settles without the exact
  // atan2 and asin. Scratch of this thread, reused scan after scan.
  thread_local std::vector<std::pair<double, const TileTree*>> by_distance;
  by_distance.clear();
  std::lock_guard<std::mutex> lock(mutex_);
  for (const auto& [key, tile] : tiles_) {
    const double x0 = static_cast<double>(tile->columns_min_m.x()) - origin_m.x();
    const double y0 = static_cast<double>(tile->columns_min_m.y()) - origin_m.y();
    const double x1 = static_cast<double>(tile->columns_max_m.x()) - origin_m.x();
    const double y1 = static_cast<double>(tile->columns_max_m.y()) - origin_m.y();
    // Raising is a maximum: a tile that can raise no wanted sector changes none of them.
    if (wanted && !box_may_raise(x0, y0, x1, y1, reach, *wanted)) continue;
    const double far_x = std::max(std::abs(x0), std::abs(x1)), far_y = std::max(std::abs(y0), std::abs(y1));
    by_distance.emplace_back(far_x * far_x + far_y * far_y, tile.get());
  }
  std::sort(by_distance.begin(), by_distance.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  for (const auto& [distance2, tile] : by_distance) {
    for (const Eigen::Vector2f& c : tile->columns_m) {
      raise_horizon(static_cast<double>(c.x()) - origin_m.x(), static_cast<double>(c.y()) - origin_m.y(), reach,
                    horizon_m);
    }
  }
}

bool FreeSpaceChecker::permeable_near(const Eigen::Vector3d& p_m, int radius_voxels) const {
  octomap::OcTreeKey key;
  if (!p_m.allFinite() || !ray_walk_->key_of(p_m.x(), p_m.y(), p_m.z(), key)) return false;
  std::lock_guard<std::mutex> lock(mutex_);
  for (int dx = -radius_voxels; dx <= radius_voxels; ++dx) {
    for (int dy = -radius_voxels; dy <= radius_voxels; ++dy) {
      const int x = key[0] + dx, y = key[1] + dy;
      if (x < 0 || y < 0 || x > 65535 || y > 65535) continue;
      const auto it = tiles_.find(
          TileKey{floor_div(x - kKeyCenter, voxels_per_tile_), floor_div(y - kKeyCenter, voxels_per_tile_)});
      if (it == tiles_.end()) continue;
      for (int dz = -radius_voxels; dz <= radius_voxels; ++dz) {
        const int z = key[2] + dz;
        if (z < 0 || z > 65535) continue;
        const VoxelSurface* s = it->second->surface(octomap::OcTreeKey(
            static_cast<octomap::key_type>(x), static_cast<octomap::key_type>(y), static_cast<octomap::key_type>(z)));
        if (s && s->permeable) return true;
      }
    }
  }
  return false;
}

void FreeSpaceChecker::seen_through_foliage(const Eigen::Vector3d& origin_m,
                                            const std::vector<Eigen::Vector3d>& points_m,
                                            const std::vector<std::uint8_t>& ask,
                                            std::vector<std::uint8_t>& seen_through_foliage) const {
  seen_through_foliage.assign(points_m.size(), 0);
  if (!origin_m.allFinite() || ask.size() != points_m.size()) return;
  std::vector<std::pair<TileKey, std::shared_ptr<const TileTree>>> trees;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& [key, tree] : tiles_) {
      if (tree->permeable > 0) trees.emplace_back(key, tree);  // sorted by key
    }
  }
  if (trees.empty()) return;
  const octomap::point3d origin(static_cast<float>(origin_m.x()), static_cast<float>(origin_m.y()),
                                static_cast<float>(origin_m.z()));
  std::lock_guard<std::mutex> busy(scratch_->busy);
  scratch_->arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points_m.size(), 64),
                      [&](const tbb::blocked_range<std::size_t>& range) {
                        for (std::size_t i = range.begin(); i != range.end(); ++i) {
                          if (!ask[i]) continue;
                          const Eigen::Vector3d d = points_m[i] - origin_m;
                          const double length = d.norm();
                          if (!std::isfinite(length) || length <= settings_.stop_margin_m) continue;
                          const Eigen::Vector3d end_m = origin_m + d * ((length - settings_.stop_margin_m) / length);
                          const octomap::point3d end(static_cast<float>(end_m.x()), static_cast<float>(end_m.y()),
                                                     static_cast<float>(end_m.z()));
                          if (any_surface_on_ray(*ray_walk_, origin, end, trees, voxels_per_tile_,
                                                 [](const TileTree&, const VoxelSurface& s) { return s.permeable; })) {
                            seen_through_foliage[i] = 1;
                          }
                        }
                      });
  });
}

void FreeSpaceChecker::hidden_from_survey(const SurveyViewpoints* fallback, std::size_t max_viewpoints,
                                          const std::vector<Eigen::Vector3d>& points_m,
                                          const std::vector<std::uint8_t>& ask, std::vector<std::uint8_t>& hidden,
                                          const std::vector<std::uint64_t>* seen_now, double seen_min_distance_m,
                                          const std::vector<Eigen::Vector3f>* face_normals) const {
  hidden.assign(points_m.size(), 0);
  if (seen_now && seen_now->empty()) seen_now = nullptr;
  if (ask.size() != points_m.size()) return;
  if (face_normals && face_normals->size() != points_m.size()) face_normals = nullptr;
  if (fallback && fallback->empty()) fallback = nullptr;
  std::vector<std::pair<TileKey, std::shared_ptr<const TileTree>>> trees;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!fallback && tiles_with_viewpoints_ == 0) return;
    trees.assign(tiles_.begin(), tiles_.end());  // sorted by key
  }
  // A point is judged from the viewpoints of the tile version it lies in
  // (a rebuilt tile was seen from its repair recording, not the survey);
  // tiles that carry none fall back to the map-wide list.
  // survey_epoch: the viewpoints are the survey's (a tile of survey
  // content, or the fallback), whose lines through a rebuilt tile are unknown.
  auto viewpoints_of = [&](const Eigen::Vector3d& p_m, bool& survey_epoch) -> const SurveyViewpoints* {
    const TileKey tile{static_cast<std::int32_t>(std::floor(p_m.x() / tile_size_m_)),
                       static_cast<std::int32_t>(std::floor(p_m.y() / tile_size_m_))};
    const TileTree* tree = find_tile_tree(trees, tile);
    if (tree && !tree->viewpoints.empty()) {
      survey_epoch = !tree->later_content;
      return &tree->viewpoints;
    }
    survey_epoch = true;
    return fallback;
  };
  // The resident tiles of later content (sorted, as trees is): a survey's
  // line through one is not known to have been clear (the survey saw what
  // stood there before the repair; the rebuilt points are what a later
  // recording saw, and the places it missed are empty in it).
  std::vector<TileKey> later_tiles;
  if (!settings_.survey_sights_through_later_tiles) {
    for (const auto& [key, tree] : trees) {
      if (tree->later_content) later_tiles.push_back(key);
    }
  }
  const double clearance2 = settings_.point_clearance_m * settings_.point_clearance_m;
  // A surface the run sees where the map has none stands where the survey's
  // beam passed too, unless it is new (seen_surfaces.hpp); the place's own
  // tile is the one being judged, and its unmapped surfaces are the evidence.
  // Nor do its voxels within seen_min_distance_m of the place stop a line: a
  // line reaching a surface at a grazing angle runs through the voxels of
  // that same surface before it (within a 0.4 m voxel of it for the last
  // 0.4 / sin(angle) metres), and the map's points of it, had they not been
  // lost, would not have stopped the beam that sampled them.
  const double near2 = seen_min_distance_m * seen_min_distance_m;
  const double res = settings_.resolution_m;
  auto crosses_seen_surface = [&](const octomap::point3d& from, const octomap::point3d& end, TileKey place_tile,
                                  const Eigen::Vector3d& place_m) {
    bool crossed = false;
    ray_walk_->walk(from, end, [&](const octomap::OcTreeKey& key) {
      const VoxelKey v{static_cast<std::int32_t>(key[0]) - kKeyCenter, static_cast<std::int32_t>(key[1]) - kKeyCenter,
                       static_cast<std::int32_t>(key[2]) - kKeyCenter};
      if (TileKey{floor_div(v.ix, voxels_per_tile_), floor_div(v.iy, voxels_per_tile_)} == place_tile) return false;
      const Eigen::Vector3d centre = (Eigen::Vector3d(v.ix, v.iy, v.iz) + Eigen::Vector3d::Constant(0.5)) * res;
      if ((centre - place_m).squaredNorm() < near2) return false;
      crossed = std::binary_search(seen_now->begin(), seen_now->end(), v.packed());
      return crossed;
    });
    return crossed;
  };
  // Whether nothing mapped stands between a survey viewpoint and a point.
  // A survey beam is stopped by any surface it meets, however grazing (the
  // rim of a lawn 30 m out is where its ring landed): min_incidence_cos only
  // serves sights to the place itself, kept as they were without beams.
  auto line_of_sight = [&](const Eigen::Vector3d& from_m, const Eigen::Vector3d& to_m, double min_incidence_cos,
                           TileKey place_tile) {
    const Eigen::Vector3d d = to_m - from_m;
    const double length = d.norm();
    if (!std::isfinite(length)) return false;
    const double stop_t = length - settings_.stop_margin_m;
    if (stop_t <= settings_.resolution_m) return true;  // nothing between: the survey stood at it
    const Eigen::Vector3d u = d / length;
    const Eigen::Vector3d end_m = from_m + u * stop_t;
    const octomap::point3d from(static_cast<float>(from_m.x()), static_cast<float>(from_m.y()),
                                static_cast<float>(from_m.z()));
    const octomap::point3d end(static_cast<float>(end_m.x()), static_cast<float>(end_m.y()),
                               static_cast<float>(end_m.z()));
    octomap::OcTreeKey from_key, end_key;  // a line outside the key space is not a line of sight
    if (!ray_walk_->key_of(from, from_key) || !ray_walk_->key_of(end, end_key)) return false;
    const bool blocked = any_surface_on_ray(
        *ray_walk_, from, end, trees, voxels_per_tile_, [&](const TileTree& tree, const VoxelSurface& s) {
          // Foliage stops a share of the survey's rays: what lies behind it may have gone unseen.
          return s.permeable ||
                 ray_meets_surface(tree.points_m, s, from_m, u, stop_t, clearance2, min_incidence_cos, nullptr);
        });
    return !blocked && !(seen_now && crosses_seen_surface(from, end, place_tile, to_m));
  };
  std::lock_guard<std::mutex> busy(scratch_->busy);
  scratch_->arena.execute([&] {
    tbb::parallel_for(
        tbb::blocked_range<std::size_t>(0, points_m.size(), 16), [&](const tbb::blocked_range<std::size_t>& range) {
          auto& local = scratch_->per_thread.local();
          std::vector<SurveySight>& sights = local.sights;
          SurveyReach reach;
          reach.field_of_view = settings_.survey_field_of_view;
          reach.beam_pattern = settings_.survey_beam_pattern;
          reach.sample_reach_m = settings_.survey_sample_reach_m;
          reach.tops_need_a_descending_beam = settings_.survey_tops_need_a_descending_beam;
          reach.attitude_deg = settings_.survey_attitude_deg;
          for (std::size_t i = range.begin(); i != range.end(); ++i) {
            if (!ask[i]) continue;
            bool survey_epoch = true;
            const SurveyViewpoints* viewpoints = viewpoints_of(points_m[i], survey_epoch);
            if (!viewpoints) continue;  // nothing known of the survey here: judged as seen
            reach.face_normal =
                face_normals ? Eigen::Vector3d((*face_normals)[i].cast<double>()) : Eigen::Vector3d::Zero();
            viewpoints->reaching(points_m[i], max_viewpoints, sights, reach);
            const TileKey place_tile{static_cast<std::int32_t>(std::floor(points_m[i].x() / tile_size_m_)),
                                     static_cast<std::int32_t>(std::floor(points_m[i].y() / tile_size_m_))};
            bool seen = false;
            for (const SurveySight& sight : sights) {
              if (survey_epoch &&
                  segment_crosses_any_tile(sight.from_m.head<2>(), sight.to_m.head<2>(), tile_size_m_, later_tiles)) {
                continue;
              }
              if (line_of_sight(sight.from_m, sight.to_m, sight.along_beam ? 0.0 : settings_.min_incidence_cos,
                                place_tile)) {
                seen = true;
                break;
              }
            }
            hidden[i] = seen ? 0 : 1;  // no viewpoint in range: beyond what the survey kept
          }
        });
  });
}

}  // namespace fleetmap
