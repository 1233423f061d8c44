// MapTargetManager: keeps the NDT target around the robot from a TileSource,
// tile by tile (a sliding window), so memory stays bounded whatever the size
// of the map and a tile arriving or leaving costs only that tile.
//
// Window: tiles whose square intersects the disk of load_radius_m around the
// robot are loaded; resident tiles are dropped once no part of them lies
// within unload_radius_m (> load radius: hysteresis, so a robot driving
// along a tile border does not reload it every scan). The number of resident
// tiles is therefore at most the count of tiles meeting a disk of
// unload_radius_m, ⌈2r/s + 1⌉² (for 130 m and 20 m tiles: 196), and never more
// than max_tiles. `memory_bound_bytes()` states the resulting bound.
//
// Loading happens on a worker thread (fetch, decode, voxel statistics), off
// the matcher's path; `request()` only posts the robot's position. Replays
// that must be deterministic call `wait_target()` after a request that
// changed the wanted set (see `request`'s return) before matching, and
// `wait_idle()` before reading what the tile listener built.
//
// A re-plan runs in two phases: first the new target and tile states are
// published (`wait_target()` returns), then the listener sees the tiles
// that came and went (`wait_idle()` returns), so a scan can match while the
// listener builds its per-tile structures. While tiles are excluded (below)
// the full target is built in the second phase too: the scan matches
// against the target without them, only the judgement reads the full one. After a re-plan the worker loads
// ahead the tiles the next re-plan is predicted to want (the last re-plan's
// step repeated): fetched, decoded and voxelised while the robot drives the
// next replan_distance_m, so that re-plan finds them done. Ahead-loaded
// tiles are the same fetch, only earlier (as fresh as the source was one
// re-plan before); a tile the prediction missed is loaded by the re-plan as
// before, so the targets do not depend on it.
//
// Tiles whose validity score is below min_validity are left out of the
// target: their geometry is known to disagree with the world (the map repair
// flagged them), and a few wrong cells pull a match harder than many missing
// ones. Tiles that fail to load are retried on later requests and counted in
// the status, so the localizer can report a degraded map.
//
// The robot's own mismatch detection (tile_mismatch_monitor.hpp) can also
// exclude a resident tile from the matching target (exclude_tile): target()
// then leaves it out while full_target() keeps every resident tile, so the
// monitor can keep judging it and include_tile() it again once it looks
// consistent. A new version of an excluded tile ends its exclusion on load.
//
// Thread safety: all public methods may be called from any thread.
#pragma once

#include <Eigen/Core>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <thread>
#include <vector>

#include "localizer/ndt_voxel_map.hpp"
#include "mapserver/tile_grid.hpp"
#include "mapserver/tile_source.hpp"

namespace fleetmap {

struct MapWindowSettings {
  // Covers the lidar's 100 m range (ScanFilterSettings::max_range_m): the
  // far buildings are what fixes the pose along a plain street.
  double load_radius_m = 100.0;
  double unload_radius_m = 130.0;
  double replan_distance_m = 5.0;  // re-plan the window when the robot moved this far
  double min_validity = 0.0;       // 0 keeps every tile
  std::size_t max_tiles = 400;
  // Tiles loaded ahead of the next re-plan are held (decoded cloud and voxel
  // statistics) up to this many; 0 loads nothing ahead.
  std::size_t max_prefetched_tiles = 32;
  // Move the target frame's origin when the robot is this far from it, so
  // the matcher's float arithmetic stays near zero.
  double recenter_distance_m = 500.0;

  Status validate() const;
};

struct MapWindowStatus {
  std::size_t resident_tiles = 0;
  std::size_t wanted_tiles = 0;        // existing tiles the window asks for
  std::size_t pending_tiles = 0;       // wanted, not yet loaded
  std::size_t failed_tiles = 0;        // wanted, fetch or decode failed on the last try
  std::size_t low_validity_tiles = 0;  // resident but left out of the target
  std::size_t target_cells = 0;
  std::size_t loads = 0, unloads = 0;  // totals since creation
  std::size_t prefetched = 0;          // tiles loaded ahead of a re-plan (total)
  std::size_t prefetch_hits = 0;       // of the loads, those a re-plan found loaded ahead
  bool listing_failed = false;         // the source could not list keys (unreachable)
};

// Called on the loader thread as tiles enter and leave the window (after
// the target with their voxel statistics is published), e.g. to build
// per-tile structures off the matcher's path.
struct TileListener {
  std::function<void(const LoadedTile&)> loaded;
  std::function<void(TileKey)> unloaded;
  // Optional. A tile loaded ahead of the re-plan predicted to want it, so
  // the listener can build its structures before that re-plan: `loaded`
  // follows with the same LoadedTile object if a re-plan takes it,
  // `dropped_ahead` if none does. Not called while a re-plan is waiting.
  std::function<void(const LoadedTile&)> loaded_ahead;
  std::function<void(TileKey)> dropped_ahead;
};

// What the window knows about one tile key.
struct TileWindowState {
  enum class Presence { kUnknown, kResident, kAbsent };  // absent: inside the window, the map has no such tile
  Presence presence = Presence::kUnknown;
  std::int64_t version = 0;  // resident version
  std::size_t cells = 0;     // its NDT cells
  bool excluded = false;     // left out of target()
};

class MapTargetManager {
 public:
  static Result<std::unique_ptr<MapTargetManager>> create(TileSource& source, const NdtVoxelSettings& voxel_settings,
                                                          const MapWindowSettings& settings,
                                                          const Eigen::Vector3d& origin_near_m);
  ~MapTargetManager();
  MapTargetManager(const MapTargetManager&) = delete;
  MapTargetManager& operator=(const MapTargetManager&) = delete;

  // Posts the robot's map-frame position. Returns true when this re-planned
  // the window (the robot moved replan_distance_m or this is the first call),
  // i.e. when wait_idle() may have something to wait for.
  bool request(const Eigen::Vector3d& position_m);
  // Whether request(position_m) would re-plan now (and so, once the plan
  // ran, change what tile_state() answers and load or drop tiles).
  bool replan_due(const Eigen::Vector3d& position_m) const;
  // Blocks until the latest plan's target and tile states are published.
  void wait_target();
  // Blocks until the worker has finished the latest plan, its listener
  // calls included (not the loading ahead that follows it).
  void wait_idle();
  // Blocks until the worker has nothing left to do: the latest plan and the
  // loading ahead after it (tests, benchmarks).
  void wait_loaded_ahead();

  // The target to match against: every resident tile but the excluded ones.
  std::shared_ptr<const NdtTarget> target() const;
  // Every resident tile, excluded ones included (same origin as target()).
  // While tiles are excluded a re-plan publishes target() first and this
  // one after it: it is the latest plan's once wait_idle() returned.
  std::shared_ptr<const NdtTarget> full_target() const { return voxel_map_->target(); }
  MapWindowStatus status() const;

  // Set before the first request(); not changed afterwards.
  void set_tile_listener(TileListener listener);
  // Leaves a tile out of target() (its current version, also across unload
  // and reload) until include_tile() or a new version of it loads. Rebuilds
  // the matching target on this thread (O(resident cells)).
  void exclude_tile(TileKey key);
  void include_tile(TileKey key);
  TileWindowState tile_state(TileKey key) const;
  bool any_tile_excluded() const;
  // Upper bound on the voxel statistics held, from the window geometry.
  std::size_t max_resident_tiles() const;
  std::size_t memory_bound_bytes() const;

 private:
  MapTargetManager(TileSource& source, TileGrid grid, std::unique_ptr<NdtVoxelMap> voxel_map,
                   const MapWindowSettings& settings, const NdtVoxelSettings& voxel_settings);
  // A tile fetched and, when its validity lets it in, voxelised.
  struct PreparedTile {
    std::shared_ptr<const LoadedTile> tile;
    std::shared_ptr<const TileVoxels> voxels;  // null: below min_validity
    bool announced = false;                    // the listener's loaded_ahead saw it
  };
  // Forgets a tile loaded ahead (worker thread), telling the listener if it saw it.
  void drop_prefetched(std::map<TileKey, PreparedTile>::iterator it);
  void worker_loop();
  // Publishes the new window (`published_plans_ = plan`), then calls the listener.
  void execute_plan(const Eigen::Vector3d& center_m, std::uint64_t plan);
  // Fetches and voxelises `key`: kNotFound and the like from the source, or
  // the voxel statistics' error.
  Result<PreparedTile> prepare_tile(TileKey key) const;
  // Keys of the existing tiles within the load radius of center_m, nearest
  // first, at most max_tiles; nullopt when the source could not list them.
  std::optional<std::vector<TileKey>> wanted_tiles(const Eigen::Vector3d& center_m);
  // Loads ahead the tiles the next plan is predicted to want; returns early
  // when a plan is posted or the manager stops.
  void prefetch_next(const Eigen::Vector3d& predicted_center_m);
  static double distance_to_tile(const Box2d& box, double x, double y);
  // The resident tiles (version and voxels) and the exclusions, as a plan
  // changes them before publishing.
  struct WindowTiles {
    std::map<TileKey, std::int64_t> versions;
    std::map<TileKey, std::shared_ptr<const TileVoxels>> voxels;
    std::map<TileKey, std::int64_t> excluded;  // key -> the version excluded
  };
  static void apply_changes(WindowTiles& tiles, const std::vector<std::shared_ptr<const TileVoxels>>& add,
                            const std::vector<std::shared_ptr<const LoadedTile>>& add_tiles,
                            const std::vector<TileKey>& remove);
  // The target of `voxels` without the `excluded` tiles, in the frame at
  // origin_m; null when none of them is excluded (or it cannot be built).
  std::shared_ptr<const NdtTarget> match_target_of(const std::map<TileKey, std::shared_ptr<const TileVoxels>>& voxels,
                                                   const std::map<TileKey, std::int64_t>& excluded,
                                                   const Eigen::Vector3d& origin_m) const;
  // Requires mutex_ held.
  void rebuild_match_target_locked();

  TileSource& source_;
  const TileGrid grid_;
  std::unique_ptr<NdtVoxelMap> voxel_map_;
  const MapWindowSettings settings_;
  const NdtVoxelSettings voxel_settings_;

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::condition_variable idle_;
  std::optional<Eigen::Vector3d> planned_center_;  // last center a plan was made for
  std::optional<Eigen::Vector3d> pending_center_;  // posted, not yet executed
  // Plans posted, published (target and tile states) and finished (listener
  // called), counted since creation; a newer post replaces a pending one.
  std::uint64_t posted_plans_ = 0, published_plans_ = 0, finished_plans_ = 0;
  bool loading_ahead_ = false;
  bool stop_ = false;
  Eigen::Vector3d target_origin_m_;
  std::set<TileKey> resident_;      // in the voxel map (target)
  std::set<TileKey> low_validity_;  // loaded but excluded
  MapWindowStatus status_;
  TileListener listener_;
  std::map<TileKey, std::int64_t> resident_versions_;
  std::map<TileKey, std::shared_ptr<const TileVoxels>> resident_voxels_;
  std::map<TileKey, std::int64_t> excluded_;       // key -> the version excluded
  std::shared_ptr<const NdtTarget> match_target_;  // null: no resident tile is excluded
  std::set<TileKey> listed_;                       // existing keys of the last plan's window
  std::optional<Eigen::Vector3d> listed_center_;   // the last plan's center (listing succeeded)
  // Worker thread only: tiles loaded ahead, and the centers of the last two plans.
  std::map<TileKey, PreparedTile> prefetched_;
  std::optional<Eigen::Vector3d> last_plan_center_;
  std::thread worker_;
};

}  // namespace fleetmap
