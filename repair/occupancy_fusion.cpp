#include "repair/occupancy_fusion.hpp"

#include <octomap/OcTree.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <tuple>
#include <unordered_map>

namespace fleetmap {
namespace {

// The parameter interval [t0, t1] of o + t (e - o), t in [0, 1], inside the
// box; false when the segment misses it (slab method).
bool clip_segment(const AlignedBox3d& box, const Eigen::Vector3d& o, const Eigen::Vector3d& e, double& t0, double& t1) {
  t0 = 0.0;
  t1 = 1.0;
  const Eigen::Vector3d d = e - o;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-12) {
      if (o[k] < box.min_m[k] || o[k] >= box.max_m[k]) return false;
      continue;
    }
    double a = (box.min_m[k] - o[k]) / d[k];
    double b = (box.max_m[k] - o[k]) / d[k];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
    if (t0 > t1) return false;
  }
  return true;
}

octomap::point3d to_octo(const Eigen::Vector3d& p) {
  return {static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z())};
}

constexpr std::uint64_t kNoHit = ~std::uint64_t{0};

// An OctoMap key as one integer, so a sweep's free voxels dedupe by sorting
// a flat vector instead of hashing millions of keys into a set.
std::uint64_t pack(const octomap::OcTreeKey& k) {
  return (std::uint64_t{k.k[0]} << 32) | (std::uint64_t{k.k[1]} << 16) | std::uint64_t{k.k[2]};
}
octomap::OcTreeKey unpack(std::uint64_t v) {
  return octomap::OcTreeKey(static_cast<octomap::key_type>(v >> 32), static_cast<octomap::key_type>((v >> 16) & 0xffff),
                            static_cast<octomap::key_type>(v & 0xffff));
}

struct HitSum {
  Eigen::Vector3d sum_m = Eigen::Vector3d::Zero();
  std::uint32_t count = 0;
  std::uint32_t sweeps = 0;  // sweeps that hit the voxel
};

}  // namespace

struct OccupancyFusion::Impl {
  explicit Impl(double resolution) : tree(resolution) {}
  octomap::OcTree tree;
  // OctoMap keys are relative to its own origin; the region's centre is
  // subtracted first so float keeps sub-millimetre precision far from the
  // map origin.
  Eigen::Vector3d shift_m = Eigen::Vector3d::Zero();
  std::unordered_map<octomap::OcTreeKey, HitSum, octomap::OcTreeKey::KeyHash> hits;
  // Per sweep; capacity kept across sweeps so the hot loop does not allocate.
  struct TracerScratch {
    octomap::KeyRay ray;
    std::vector<std::uint64_t> free_keys;
    std::size_t rays = 0;
  };
  tbb::enumerable_thread_specific<TracerScratch> tracers;
  std::vector<std::uint64_t> free_cells, occupied_cells;
  // The sweep's hits as support cells, dilated by one cell (sorted).
  std::vector<std::uint64_t> supported_cells;
  // Per point of the sweep: its end voxel inside the region, or kNoHit.
  std::vector<std::uint64_t> hit_of_point;
};

Status OccupancyFusionSettings::validate() const {
  if (!(resolution_m >= 0.01 && resolution_m <= 2.0)) return InvalidArgument("fusion: resolution_m outside [0.01, 2]");
  if (!(min_range_m >= 0.0 && max_range_m > min_range_m)) return InvalidArgument("fusion: bad range limits");
  if (!(prob_hit > 0.5 && prob_hit < 1.0 && prob_miss > 0.0 && prob_miss < 0.5)) {
    return InvalidArgument("fusion: prob_hit must be in (0.5, 1), prob_miss in (0, 0.5)");
  }
  if (!(clamp_min > 0.0 && clamp_min < occupied_threshold && occupied_threshold < clamp_max && clamp_max < 1.0)) {
    return InvalidArgument("fusion: need 0 < clamp_min < occupied_threshold < clamp_max < 1");
  }
  if (!(free_stop_m >= 0.0)) return InvalidArgument("fusion: free_stop_m must be >= 0");
  if (!(support_cell_m >= 0.0 && support_cell_m <= 10.0)) return InvalidArgument("fusion: support_cell_m in [0, 10]");
  return Status::Ok();
}

OccupancyFusion::OccupancyFusion(const OccupancyFusionSettings& settings, const AlignedBox3d& region)
    : settings_(settings), region_(region), impl_(std::make_unique<Impl>(settings.resolution_m)) {
  auto& t = impl_->tree;
  t.setProbHit(settings.prob_hit);
  t.setProbMiss(settings.prob_miss);
  t.setClampingThresMin(settings.clamp_min);
  t.setClampingThresMax(settings.clamp_max);
  t.setOccupancyThres(settings.occupied_threshold);
  // Snap the shift to the voxel grid so voxels stay aligned with the map's.
  const Eigen::Vector3d c = 0.5 * (region.min_m + region.max_m);
  impl_->shift_m = (c / settings.resolution_m).array().floor().matrix() * settings.resolution_m;
}

OccupancyFusion::~OccupancyFusion() = default;

Result<std::unique_ptr<OccupancyFusion>> OccupancyFusion::create(const OccupancyFusionSettings& settings,
                                                                 const AlignedBox3d& region) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  if (!region.min_m.allFinite() || !region.max_m.allFinite() || !(region.max_m.array() > region.min_m.array()).all()) {
    return InvalidArgument("fusion: the region box is empty or not finite");
  }
  // OctoMap's 16-bit keys reach +-32768 voxels from its origin.
  if (((region.max_m - region.min_m).array() / settings.resolution_m).maxCoeff() > 60000.0) {
    return InvalidArgument("fusion: region too large for the octree at this resolution");
  }
  return std::unique_ptr<OccupancyFusion>(new OccupancyFusion(settings, region));
}

void OccupancyFusion::insert_sweep(const Eigen::Vector3d& origin_m, const std::vector<Eigen::Vector3d>& points_m) {
  Impl& im = *impl_;
  const Eigen::Vector3d o = origin_m - im.shift_m;
  const AlignedBox3d box{region_.min_m - im.shift_m, region_.max_m - im.shift_m};
  const double min2 = settings_.min_range_m * settings_.min_range_m;
  const double max2 = settings_.max_range_m * settings_.max_range_m;
  // The ray inside the region, or false; t_free_end is where carving stops.
  const auto clip = [&](const Eigen::Vector3d& e, double& t0, double& t1, double& t_free_end) {
    if (!e.allFinite()) return false;
    const double r2 = (e - o).squaredNorm();
    if (r2 < min2 || r2 > max2) return false;
    if (!clip_segment(box, o, e, t0, t1)) return false;
    const double t_stop = std::max(0.0, 1.0 - settings_.free_stop_m / std::sqrt(r2));
    t_free_end = std::min(t1, t_stop);
    return true;
  };

  // Tracing the rays is most of the work and each ray is independent
  // (computeRayKeys only reads the tree's geometry), so threads trace into
  // their own key lists; each point's end voxel is noted by its index so the
  // hits are summed below in point order, the same whatever the threads.
  for (auto& t : im.tracers) {
    t.free_keys.clear();
    t.rays = 0;
  }
  im.hit_of_point.assign(points_m.size(), kNoHit);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points_m.size(), 512),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      Impl::TracerScratch& scratch = im.tracers.local();
                      octomap::OcTreeKey key;
                      for (std::size_t i = r.begin(); i != r.end(); ++i) {
                        const Eigen::Vector3d e = points_m[i] - im.shift_m;
                        double t0 = 0.0, t1 = 1.0, t_free_end = 0.0;
                        if (!clip(e, t0, t1, t_free_end)) continue;
                        ++scratch.rays;
                        if (t1 >= 1.0 && box.contains(e) && im.tree.coordToKeyChecked(to_octo(e), key)) {
                          im.hit_of_point[i] = pack(key);
                        }
                        if (!(t_free_end > t0)) continue;
                        const Eigen::Vector3d a = o + t0 * (e - o);
                        const Eigen::Vector3d b = o + t_free_end * (e - o);
                        if (!im.tree.computeRayKeys(to_octo(a), to_octo(b), scratch.ray)) continue;
                        for (const octomap::OcTreeKey& k : scratch.ray) scratch.free_keys.push_back(pack(k));
                      }
                    });
  im.free_cells.clear();
  for (const auto& t : im.tracers) {
    im.free_cells.insert(im.free_cells.end(), t.free_keys.begin(), t.free_keys.end());
    stats_.rays += t.rays;
  }
  tbb::parallel_sort(im.free_cells.begin(), im.free_cells.end());
  im.free_cells.erase(std::unique(im.free_cells.begin(), im.free_cells.end()), im.free_cells.end());

  im.occupied_cells.clear();
  for (std::size_t i = 0; i < points_m.size(); ++i) {
    const std::uint64_t k = im.hit_of_point[i];
    if (k == kNoHit) continue;
    ++stats_.hits_in_region;
    im.occupied_cells.push_back(k);
    HitSum& h = im.hits[unpack(k)];
    h.sum_m += points_m[i] - im.shift_m;
    ++h.count;
  }
  std::sort(im.occupied_cells.begin(), im.occupied_cells.end());
  im.occupied_cells.erase(std::unique(im.occupied_cells.begin(), im.occupied_cells.end()), im.occupied_cells.end());

  // Support cells of this sweep's hits (see the header), in octree keys
  // divided by the cells' size in voxels.
  const int cell = support_cells();
  const auto cell_of = [cell](const octomap::OcTreeKey& k) {
    return std::array<int, 3>{k.k[0] / cell, k.k[1] / cell, k.k[2] / cell};
  };
  const auto pack_cell = [](int x, int y, int z) {
    return (std::uint64_t(std::uint32_t(x) & 0xffff) << 32) | (std::uint64_t(std::uint32_t(y) & 0xffff) << 16) |
           std::uint64_t(std::uint32_t(z) & 0xffff);
  };
  im.supported_cells.clear();
  if (cell > 0) {
    for (const std::uint64_t k : im.occupied_cells) {
      const auto c = cell_of(unpack(k));
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) im.supported_cells.push_back(pack_cell(c[0] + dx, c[1] + dy, c[2] + dz));
    }
    std::sort(im.supported_cells.begin(), im.supported_cells.end());
    im.supported_cells.erase(std::unique(im.supported_cells.begin(), im.supported_cells.end()),
                             im.supported_cells.end());
  }

  // One update per voxel per sweep; a voxel hit in this sweep is not freed by
  // it, nor one it hit near. Both lists are sorted, so the order (and the
  // tree) is deterministic.
  auto hit = im.occupied_cells.begin();
  for (const std::uint64_t k : im.free_cells) {
    while (hit != im.occupied_cells.end() && *hit < k) ++hit;
    if (hit != im.occupied_cells.end() && *hit == k) continue;
    if (cell > 0) {
      const auto c = cell_of(unpack(k));
      if (std::binary_search(im.supported_cells.begin(), im.supported_cells.end(), pack_cell(c[0], c[1], c[2]))) {
        ++stats_.supported_free_skipped;
        continue;
      }
    }
    im.tree.updateNode(unpack(k), false, /*lazy_eval=*/true);
    ++stats_.free_updates;
  }
  for (const std::uint64_t k : im.occupied_cells) {
    im.tree.updateNode(unpack(k), true, /*lazy_eval=*/true);
    ++im.hits[unpack(k)].sweeps;
    ++stats_.occupied_updates;
  }
  ++stats_.sweeps;
}

int OccupancyFusion::support_cells() const {
  return settings_.support_cell_m > 0.0
             ? std::max(1, static_cast<int>(std::lround(settings_.support_cell_m / settings_.resolution_m)))
             : 0;
}

std::vector<FusedPoint> OccupancyFusion::occupied(const AlignedBox3d& box) const {
  Impl& im = *impl_;
  im.tree.updateInnerOccupancy();
  std::vector<std::pair<octomap::OcTreeKey, FusedPoint>> found;
  for (const auto& [k, h] : im.hits) {
    if (h.count < settings_.min_hits) continue;
    const octomap::point3d c = im.tree.keyToCoord(k);
    const Eigen::Vector3d centre = Eigen::Vector3d(c.x(), c.y(), c.z()) + im.shift_m;
    if (!box.contains(centre)) continue;
    const octomap::OcTreeNode* node = im.tree.search(k);
    if (node == nullptr || !im.tree.isNodeOccupied(node)) continue;
    FusedPoint fp;
    fp.position_m = h.sum_m / static_cast<double>(h.count) + im.shift_m;
    fp.hits = h.count;
    fp.occupancy = static_cast<float>(node->getOccupancy());
    found.emplace_back(k, fp);
  }
  std::sort(found.begin(), found.end(), [](const auto& a, const auto& b) {
    return std::tie(a.first.k[0], a.first.k[1], a.first.k[2]) < std::tie(b.first.k[0], b.first.k[1], b.first.k[2]);
  });
  std::vector<FusedPoint> out;
  out.reserve(found.size());
  for (auto& f : found) out.push_back(f.second);
  return out;
}

VoxelEvidence OccupancyFusion::evidence_at(const Eigen::Vector3d& p_m) const {
  Impl& im = *impl_;
  VoxelEvidence e;
  octomap::OcTreeKey key;
  if (!im.tree.coordToKeyChecked(to_octo(p_m - im.shift_m), key)) return e;
  if (auto it = im.hits.find(key); it != im.hits.end()) {
    e.hits = it->second.count;
    e.sweeps = it->second.sweeps;
  }
  // Leaves are exact without updateInnerOccupancy (updates are lazy, never pruned).
  if (const octomap::OcTreeNode* node = im.tree.search(key)) {
    e.touched = true;
    e.occupancy = static_cast<float>(node->getOccupancy());
    e.occupied = im.tree.isNodeOccupied(node) && e.hits >= settings_.min_hits;
  }
  return e;
}

void OccupancyFusion::unobserved(const std::vector<Eigen::Vector3d>& points_m, double cell_m,
                                 std::vector<bool>& unobserved) const {
  Impl& im = *impl_;
  unobserved.assign(points_m.size(), true);
  if (points_m.empty() || !(cell_m > 0.0)) return;
  const auto index = [&](double v) { return static_cast<std::int64_t>(std::floor(v / cell_m)); };
  const auto pack_cell = [](std::int64_t x, std::int64_t y, std::int64_t z) {
    return static_cast<std::uint64_t>((x & 0x1fffff) << 42 | (y & 0x1fffff) << 21 | (z & 0x1fffff));
  };
  // Every leaf the sweeps touched (free or occupied), as coarse cells; a
  // pruned leaf (eight equal children merged) covers all the cells of its cube.
  std::vector<std::uint64_t> touched;
  for (auto it = im.tree.begin_leafs(), end = im.tree.end_leafs(); it != end; ++it) {
    const octomap::point3d c = it.getCoordinate();
    const double half = 0.5 * it.getSize() - 1e-6;
    const Eigen::Vector3d lo = Eigen::Vector3d(c.x(), c.y(), c.z()) - Eigen::Vector3d::Constant(half);
    const Eigen::Vector3d hi = Eigen::Vector3d(c.x(), c.y(), c.z()) + Eigen::Vector3d::Constant(half);
    for (std::int64_t x = index(lo.x()); x <= index(hi.x()); ++x) {
      for (std::int64_t y = index(lo.y()); y <= index(hi.y()); ++y) {
        for (std::int64_t z = index(lo.z()); z <= index(hi.z()); ++z) touched.push_back(pack_cell(x, y, z));
      }
    }
  }
  std::sort(touched.begin(), touched.end());
  touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
  for (std::size_t i = 0; i < points_m.size(); ++i) {
    if (!points_m[i].allFinite()) continue;
    const Eigen::Vector3d p = points_m[i] - im.shift_m;
    unobserved[i] =
        !std::binary_search(touched.begin(), touched.end(), pack_cell(index(p.x()), index(p.y()), index(p.z())));
  }
}

}  // namespace fleetmap
