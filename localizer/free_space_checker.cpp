#include "localizer/free_space_checker.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>

#include <octomap/OcTree.h>
#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

namespace fleetmap {
namespace {

constexpr std::int32_t kKeyCenter = 32768;  // OctoMap's tree_max_val at depth 16

std::int32_t floor_div(std::int32_t a, std::int32_t b) {
  const std::int32_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

std::uint64_t pack(const octomap::OcTreeKey& k) {
  return (static_cast<std::uint64_t>(k[0]) << 32) | (static_cast<std::uint64_t>(k[1]) << 16) | k[2];
}
octomap::OcTreeKey unpack(std::uint64_t p) {
  return octomap::OcTreeKey(static_cast<octomap::key_type>(p >> 32), static_cast<octomap::key_type>(p >> 16),
                            static_cast<octomap::key_type>(p));
}

// Per-thread scratch of check(): OctoMap's KeyRay preallocates 100k keys,
// so it is made once per thread and reused scan after scan.
struct RayScratch {
  octomap::KeyRay ray;
  std::vector<TileRayCounts> counts;
};

TileRayCounts& counts_of(std::vector<TileRayCounts>& counts, TileKey key) {
  for (TileRayCounts& c : counts) {
    if (c.key == key) return c;
  }
  counts.push_back(TileRayCounts{key, 0, 0, 0});
  return counts.back();
}

}  // namespace

struct FreeSpaceChecker::Scratch {
  explicit Scratch(int num_threads) : arena(num_threads > 0 ? num_threads : tbb::task_arena::automatic) {}
  tbb::task_arena arena;
  tbb::enumerable_thread_specific<RayScratch> per_thread;
  std::mutex busy;  // check() is not reentrant: the scratch is shared
};

struct FreeSpaceChecker::TileTree {
  explicit TileTree(double resolution_m) : tree(resolution_m) {}
  octomap::OcTree tree;
  std::size_t occupied = 0;
};

Status FreeSpaceSettings::validate() const {
  if (!(resolution_m > 0.0) || !std::isfinite(resolution_m)) return InvalidArgument("free space: resolution must be > 0");
  if (min_points_per_voxel == 0) return InvalidArgument("free space: min_points_per_voxel must be >= 1");
  if (!(stop_margin_m >= 0.0) || !(surface_clearance_m >= 0.0) || !(max_ray_length_m > stop_margin_m) ||
      !std::isfinite(max_ray_length_m) || !(max_stop_margin_m >= stop_margin_m)) {
    return InvalidArgument("free space: need margins >= 0 and a finite max_ray_length_m above the stop margin");
  }
  if (max_rays == 0) return InvalidArgument("free space: max_rays must be >= 1");
  if (!(core_fraction > 0.0 && core_fraction <= 0.87)) {
    return InvalidArgument("free space: core_fraction in (0, 0.87] (0.87: the whole voxel)");
  }
  return Status::Ok();
}

Result<std::unique_ptr<FreeSpaceChecker>> FreeSpaceChecker::create(const FreeSpaceSettings& settings,
                                                                   double tile_size_m) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (!(tile_size_m > 0.0) || !std::isfinite(tile_size_m)) return InvalidArgument("free space: tile size must be > 0");
  const double ratio = tile_size_m / settings.resolution_m;
  const double rounded = std::round(ratio);
  if (rounded < 1.0 || std::abs(ratio - rounded) > 1e-9 * ratio) {
    std::ostringstream message;
    message << "free space: resolution " << settings.resolution_m << " m does not divide the tile size "
            << tile_size_m << " m";
    return InvalidArgument(message.str());
  }
  return std::unique_ptr<FreeSpaceChecker>(
      new FreeSpaceChecker(settings, tile_size_m, static_cast<std::int32_t>(rounded)));
}

FreeSpaceChecker::FreeSpaceChecker(const FreeSpaceSettings& settings, double tile_size_m,
                                   std::int32_t voxels_per_tile)
    : settings_(settings),
      tile_size_m_(tile_size_m),
      voxels_per_tile_(voxels_per_tile),
      key_space_(std::make_unique<octomap::OcTree>(settings.resolution_m)),
      scratch_(std::make_unique<Scratch>(settings.num_threads)) {}

FreeSpaceChecker::~FreeSpaceChecker() = default;

Status FreeSpaceChecker::add_tile(const TileCloud& cloud) {
  if (!cloud.key.valid()) return InvalidArgument("free space: tile key outside the valid range");
  const double ox = cloud.key.ix * tile_size_m_, oy = cloud.key.iy * tile_size_m_;
  // Voxel keys of every point, sorted, so voxels with too few points are
  // dropped and each occupied voxel is inserted once.
  std::vector<std::uint64_t> keys;
  keys.reserve(cloud.points.size());
  const std::int32_t first_x = cloud.key.ix * voxels_per_tile_, first_y = cloud.key.iy * voxels_per_tile_;
  for (const TilePoint& p : cloud.points) {
    octomap::OcTreeKey key;
    if (!key_space_->coordToKeyChecked(ox + static_cast<double>(p.x_m), oy + static_cast<double>(p.y_m), static_cast<double>(p.z_m), key)) continue;
    // A point on the far tile border (float rounding) stays in this tile.
    const std::int32_t kx = std::clamp<std::int32_t>(key[0] - kKeyCenter, first_x, first_x + voxels_per_tile_ - 1);
    const std::int32_t ky = std::clamp<std::int32_t>(key[1] - kKeyCenter, first_y, first_y + voxels_per_tile_ - 1);
    key[0] = static_cast<octomap::key_type>(kx + kKeyCenter);
    key[1] = static_cast<octomap::key_type>(ky + kKeyCenter);
    keys.push_back(pack(key));
  }
  std::sort(keys.begin(), keys.end());
  auto tile = std::make_shared<TileTree>(settings_.resolution_m);
  for (std::size_t begin = 0; begin < keys.size();) {
    std::size_t end = begin;
    while (end < keys.size() && keys[end] == keys[begin]) ++end;
    if (end - begin >= settings_.min_points_per_voxel) {
      tile->tree.updateNode(unpack(keys[begin]), true, /*lazy_eval=*/true);
      ++tile->occupied;
    }
    begin = end;
  }
  tile->tree.updateInnerOccupancy();
  std::lock_guard<std::mutex> lock(mutex_);
  tiles_[cloud.key] = std::move(tile);
  return Status::Ok();
}

void FreeSpaceChecker::remove_tile(TileKey key) {
  std::lock_guard<std::mutex> lock(mutex_);
  tiles_.erase(key);
}

bool FreeSpaceChecker::has_tile(TileKey key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return tiles_.count(key) > 0;
}

std::size_t FreeSpaceChecker::tile_count() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return tiles_.size();
}

std::size_t FreeSpaceChecker::occupied_voxels(TileKey key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = tiles_.find(key);
  return it == tiles_.end() ? 0 : it->second->occupied;
}

Result<std::vector<TileRayCounts>> FreeSpaceChecker::check(const Eigen::Vector3d& origin_m,
                                                           const std::vector<Eigen::Vector3d>& hits_m,
                                                           const std::vector<Eigen::Vector3f>* surface_normals) const {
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
  auto find_tree = [&](TileKey key) -> const TileTree* {
    auto it = std::lower_bound(trees.begin(), trees.end(), key,
                               [](const auto& entry, TileKey k) { return entry.first < k; });
    return it != trees.end() && it->first == key ? it->second.get() : nullptr;
  };

  const double core2 = std::pow(settings_.core_fraction * settings_.resolution_m, 2);
  const std::size_t stride = (hits_m.size() + settings_.max_rays - 1) / settings_.max_rays;
  const std::size_t rays = (hits_m.size() + stride - 1) / stride;
  const octomap::point3d origin(static_cast<float>(origin_m.x()), static_cast<float>(origin_m.y()),
                                static_cast<float>(origin_m.z()));
  std::lock_guard<std::mutex> busy(scratch_->busy);
  auto& scratch = scratch_->per_thread;
  for (RayScratch& local : scratch) local.counts.clear();
  scratch_->arena.execute([&] {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays, 32), [&](const tbb::blocked_range<std::size_t>& range) {
    RayScratch& local = scratch.local();
    for (std::size_t r = range.begin(); r != range.end(); ++r) {
      const std::size_t index = r * stride;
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
      const double margin =
          std::clamp(settings_.surface_clearance_m / std::max(incidence, 1e-6), settings_.stop_margin_m,
                     settings_.max_stop_margin_m);
      if (length - margin <= settings_.resolution_m) continue;
      const Eigen::Vector3d end_m = origin_m + d * ((length - margin) / length);
      const octomap::point3d end(static_cast<float>(end_m.x()), static_cast<float>(end_m.y()),
                                 static_cast<float>(end_m.z()));
      if (!key_space_->computeRayKeys(origin, end, local.ray)) continue;
      // A ray that only clips a voxel's corner or edge may pass beside the
      // surface in it (a pole, a building corner): only a ray through the
      // voxel's core proves it empty.
      const Eigen::Vector3d u = d / length;
      auto passes_core = [&](const octomap::OcTreeKey& key) {
        const octomap::point3d c = key_space_->keyToCoord(key);
        const Eigen::Vector3d w = Eigen::Vector3d(c.x(), c.y(), c.z()) - origin_m;
        return (w - u * w.dot(u)).squaredNorm() <= core2;
      };
      // Walk the keys; tiles change rarely along a ray, so the last tree is cached.
      TileKey current{0, 0};
      const TileTree* tree = nullptr;
      bool have_current = false;
      TileRayCounts* counts = nullptr;
      bool violated_here = false;
      for (const octomap::OcTreeKey& key : local.ray) {
        const TileKey tile{floor_div(key[0] - kKeyCenter, voxels_per_tile_),
                           floor_div(key[1] - kKeyCenter, voxels_per_tile_)};
        if (!have_current || tile != current) {
          current = tile;
          have_current = true;
          tree = find_tree(tile);
          violated_here = false;
          counts = nullptr;
          if (tree) {
            counts = &counts_of(local.counts, tile);
            ++counts->rays;  // a ray re-entering a tile (rare) counts again, with its violation flag reset
          }
        }
        if (!tree) continue;
        const octomap::OcTreeNode* node = tree->tree.search(key);
        if (node && tree->tree.isNodeOccupied(node) && passes_core(key)) {
          ++counts->violated_voxels;
          if (!violated_here) {
            ++counts->violating_rays;
            violated_here = true;
          }
        }
      }
    }
  });
  });
  for (RayScratch& local : scratch) {
    for (const TileRayCounts& c : local.counts) {
      TileRayCounts& total = counts_of(result, c.key);
      total.rays += c.rays;
      total.violating_rays += c.violating_rays;
      total.violated_voxels += c.violated_voxels;
    }
  }
  std::sort(result.begin(), result.end(), [](const TileRayCounts& a, const TileRayCounts& b) { return a.key < b.key; });
  return result;
}

}  // namespace fleetmap
