#include "localizer/map_target_manager.hpp"

#include <pthread.h>

#include <algorithm>
#include <cmath>
#include <iterator>

namespace fleetmap {

Status MapWindowSettings::validate() const {
  if (!(load_radius_m > 0.0) || !(unload_radius_m >= load_radius_m) || !std::isfinite(unload_radius_m)) {
    return InvalidArgument("map window: need 0 < load_radius_m <= unload_radius_m (finite)");
  }
  if (!(replan_distance_m > 0.0) || !(recenter_distance_m > 0.0) || max_tiles == 0) {
    return InvalidArgument("map window: replan/recenter distances and max_tiles must be positive");
  }
  if (!(min_validity >= 0.0 && min_validity <= 1.0)) return InvalidArgument("map window: min_validity in [0, 1]");
  if (max_prefetched_tiles > max_tiles) return InvalidArgument("map window: max_prefetched_tiles above max_tiles");
  return Status::Ok();
}

Result<std::unique_ptr<MapTargetManager>> MapTargetManager::create(TileSource& source,
                                                                   const NdtVoxelSettings& voxel_settings,
                                                                   const MapWindowSettings& settings,
                                                                   const Eigen::Vector3d& origin_near_m) {
  FLEETMAP_RETURN_IF_ERROR(settings.validate());
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(source.map().tile_size_m));
  FLEETMAP_ASSIGN_OR_RETURN(auto voxel_map, NdtVoxelMap::create(voxel_settings, grid.tile_size_m(), origin_near_m));
  std::unique_ptr<MapTargetManager> manager(
      new MapTargetManager(source, grid, std::move(voxel_map), settings, voxel_settings));
  manager->target_origin_m_ = origin_near_m;
  manager->worker_ = std::thread([m = manager.get()] { m->worker_loop(); });
  (void)pthread_setname_np(manager->worker_.native_handle(), "fm-tiles");  // for profiles
  return manager;
}

MapTargetManager::MapTargetManager(TileSource& source, TileGrid grid, std::unique_ptr<NdtVoxelMap> voxel_map,
                                   const MapWindowSettings& settings, const NdtVoxelSettings& voxel_settings)
    : source_(source),
      grid_(grid),
      voxel_map_(std::move(voxel_map)),
      settings_(settings),
      voxel_settings_(voxel_settings) {}

MapTargetManager::~MapTargetManager() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (worker_.joinable()) worker_.join();
}

bool MapTargetManager::replan_due(const Eigen::Vector3d& position_m) const {
  if (!position_m.allFinite()) return false;
  std::lock_guard<std::mutex> lock(mutex_);
  // Failed tiles are retried on the next re-plan, i.e. after the next
  // replan_distance_m of motion, not on every scan.
  return !planned_center_ || (position_m - *planned_center_).head<2>().norm() >= settings_.replan_distance_m;
}

bool MapTargetManager::request(const Eigen::Vector3d& position_m) {
  if (!replan_due(position_m)) return false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    planned_center_ = position_m;
    pending_center_ = position_m;
    ++posted_plans_;
  }
  wake_.notify_all();
  return true;
}

void MapTargetManager::wait_target() {
  std::unique_lock<std::mutex> lock(mutex_);
  const std::uint64_t plan = posted_plans_;
  idle_.wait(lock, [&] { return published_plans_ >= plan; });
}

void MapTargetManager::wait_idle() {
  std::unique_lock<std::mutex> lock(mutex_);
  const std::uint64_t plan = posted_plans_;
  idle_.wait(lock, [&] { return finished_plans_ >= plan; });
}

void MapTargetManager::wait_loaded_ahead() {
  std::unique_lock<std::mutex> lock(mutex_);
  idle_.wait(lock, [&] { return finished_plans_ >= posted_plans_ && !loading_ahead_; });
}

std::shared_ptr<const NdtTarget> MapTargetManager::target() const {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (match_target_) return match_target_;
  }
  return voxel_map_->target();
}

void MapTargetManager::set_tile_listener(TileListener listener) {
  std::lock_guard<std::mutex> lock(mutex_);
  listener_ = std::move(listener);
}

void MapTargetManager::exclude_tile(TileKey key) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = resident_versions_.find(key);
  if (it == resident_versions_.end()) return;  // nothing of it in the target
  excluded_[key] = it->second;
  rebuild_match_target_locked();
}

void MapTargetManager::include_tile(TileKey key) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (excluded_.erase(key) > 0) rebuild_match_target_locked();
}

bool MapTargetManager::any_tile_excluded() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return !excluded_.empty();
}

TileWindowState MapTargetManager::tile_state(TileKey key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  TileWindowState state;
  if (auto it = resident_versions_.find(key); it != resident_versions_.end()) {
    state.presence = TileWindowState::Presence::kResident;
    state.version = it->second;
    state.cells = resident_voxels_.at(key)->voxels.size();
    state.excluded = excluded_.count(key) > 0;
  } else if (listed_center_ && !listed_.count(key) &&
             distance_to_tile(grid_.bounds(key), listed_center_->x(), listed_center_->y()) <= settings_.load_radius_m) {
    state.presence = TileWindowState::Presence::kAbsent;
  }
  return state;
}

void MapTargetManager::rebuild_match_target_locked() {
  match_target_ = match_target_of(resident_voxels_, excluded_, voxel_map_->target()->origin_m());
}

std::shared_ptr<const NdtTarget> MapTargetManager::match_target_of(
    const std::map<TileKey, std::shared_ptr<const TileVoxels>>& voxels, const std::map<TileKey, std::int64_t>& excluded,
    const Eigen::Vector3d& origin_m) const {
  bool any = false;
  for (const auto& [key, version] : excluded) any = any || voxels.count(key) > 0;
  if (!any) return nullptr;
  std::vector<const TileVoxels*> kept;
  for (const auto& [key, tile] : voxels) {
    if (!excluded.count(key)) kept.push_back(tile.get());
  }
  // With its coarse levels, so that matching without the excluded tiles keeps
  // the pyramid's convergence basin.
  auto target = target_from_tiles(kept, voxel_settings_, origin_m);
  // Keys are unique across tiles, so this only fails on an origin outside the key range:
  // then nothing is excluded rather than everything.
  return target.ok() ? std::move(target).value() : nullptr;
}

void MapTargetManager::apply_changes(WindowTiles& tiles, const std::vector<std::shared_ptr<const TileVoxels>>& add,
                                     const std::vector<std::shared_ptr<const LoadedTile>>& add_tiles,
                                     const std::vector<TileKey>& remove) {
  for (const TileKey& key : remove) {
    tiles.versions.erase(key);
    tiles.voxels.erase(key);
  }
  for (std::size_t i = 0; i < add.size(); ++i) {
    const TileKey key = add[i]->tile;
    const std::int64_t version = add_tiles[i]->info.version;
    tiles.versions[key] = version;
    tiles.voxels[key] = add[i];
    // A new version of an excluded tile is a fresh chance.
    if (auto it = tiles.excluded.find(key); it != tiles.excluded.end() && it->second != version) {
      tiles.excluded.erase(it);
    }
  }
}

MapWindowStatus MapTargetManager::status() const {
  std::lock_guard<std::mutex> lock(mutex_);
  MapWindowStatus s = status_;
  s.target_cells = voxel_map_->target()->size();
  return s;
}

std::size_t MapTargetManager::max_resident_tiles() const {
  const double per_axis = std::ceil(2.0 * settings_.unload_radius_m / grid_.tile_size_m()) + 1.0;
  return std::min(settings_.max_tiles, static_cast<std::size_t>(per_axis * per_axis));
}

std::size_t MapTargetManager::memory_bound_bytes() const {
  // Every voxel of a tile column can be occupied up to the map's height; we
  // bound by 2 occupied voxels per column (ground + one structure layer is
  // typical, the bound is what the statistics of a full column would need
  // only for walls): stats + finished voxel + target cell per voxel.
  const double voxels_per_tile_2d = std::pow(grid_.tile_size_m() / voxel_settings_.resolution_m, 2.0);
  // Tiles loaded ahead hold their statistics too (and their decoded cloud,
  // which the resident ones no longer do: a store tile's points are a
  // fraction of its voxels' bytes).
  const std::size_t per_voxel = sizeof(VoxelStatsEntry) + sizeof(NdtVoxel) + sizeof(NdtTarget::Cell) + 32;
  const std::size_t tiles = max_resident_tiles() + settings_.max_prefetched_tiles;
  return static_cast<std::size_t>(static_cast<double>(tiles) * voxels_per_tile_2d * 8.0) * per_voxel;
}

double MapTargetManager::distance_to_tile(const Box2d& box, double x, double y) {
  const double dx = std::max({box.min_x - x, 0.0, x - box.max_x});
  const double dy = std::max({box.min_y - y, 0.0, y - box.max_y});
  return std::hypot(dx, dy);
}

void MapTargetManager::worker_loop() {
  // A jump of the pose (a relocalization) is no motion to extrapolate.
  constexpr double kMaxPredictedStepPlans = 4.0;
  std::optional<Eigen::Vector3d> load_ahead_of;  // predicted center of the next plan
  while (true) {
    Eigen::Vector3d center;
    std::uint64_t plan = 0;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] { return stop_ || pending_center_.has_value() || load_ahead_of.has_value(); });
      if (stop_) return;
      if (pending_center_) {
        center = *pending_center_;
        pending_center_.reset();
        plan = posted_plans_;
      }
    }
    if (plan == 0) {  // nothing posted: load ahead
      prefetch_next(*load_ahead_of);
      load_ahead_of.reset();
      {
        std::lock_guard<std::mutex> lock(mutex_);
        loading_ahead_ = false;
      }
      idle_.notify_all();
      continue;
    }
    execute_plan(center, plan);
    load_ahead_of.reset();
    if (last_plan_center_ && settings_.max_prefetched_tiles > 0) {
      const Eigen::Vector3d step = center - *last_plan_center_;
      if (step.head<2>().norm() <= kMaxPredictedStepPlans * settings_.replan_distance_m) load_ahead_of = center + step;
    }
    if (!load_ahead_of) {  // nothing predicted: hold nothing stale
      while (!prefetched_.empty()) drop_prefetched(prefetched_.begin());
    }
    last_plan_center_ = center;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      finished_plans_ = plan;
      loading_ahead_ = load_ahead_of.has_value();
    }
    idle_.notify_all();
  }
}

std::optional<std::vector<TileKey>> MapTargetManager::wanted_tiles(const Eigen::Vector3d& center_m) {
  const double r = settings_.load_radius_m;
  const Box2d box{center_m.x() - r, center_m.y() - r, center_m.x() + r, center_m.y() + r};
  auto range = grid_.key_range(box);
  if (!range.ok()) return std::nullopt;
  auto keys = source_.keys_in(*range);
  if (!keys.ok()) return std::nullopt;
  std::vector<TileKey> wanted;
  for (const TileKey& key : *keys) {
    if (distance_to_tile(grid_.bounds(key), center_m.x(), center_m.y()) <= r) wanted.push_back(key);
  }
  // Nearest first, so a capped window keeps the tiles that matter.
  std::sort(wanted.begin(), wanted.end(), [&](TileKey a, TileKey b) {
    return distance_to_tile(grid_.bounds(a), center_m.x(), center_m.y()) <
           distance_to_tile(grid_.bounds(b), center_m.x(), center_m.y());
  });
  if (wanted.size() > settings_.max_tiles) wanted.resize(settings_.max_tiles);
  return wanted;
}

Result<MapTargetManager::PreparedTile> MapTargetManager::prepare_tile(TileKey key) const {
  PreparedTile prepared;
  FLEETMAP_ASSIGN_OR_RETURN(prepared.tile, source_.fetch(key));
  const LoadedTile& loaded = *prepared.tile;
  if (settings_.min_validity > 0.0 && loaded.validity && loaded.validity->score < settings_.min_validity) {
    return prepared;
  }
  FLEETMAP_ASSIGN_OR_RETURN(prepared.voxels, compute_tile_voxels(loaded.cloud, grid_.tile_size_m(), voxel_settings_));
  return prepared;
}

void MapTargetManager::prefetch_next(const Eigen::Vector3d& predicted_center_m) {
  const auto wanted = wanted_tiles(predicted_center_m);
  if (!wanted) return;
  std::vector<TileKey> ahead;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const TileKey& key : *wanted) {
      if (!resident_.count(key) && !low_validity_.count(key)) ahead.push_back(key);
    }
  }
  // Hold only what this prediction wants.
  for (auto it = prefetched_.begin(); it != prefetched_.end();) {
    const auto next = std::next(it);
    if (std::find(ahead.begin(), ahead.end(), it->first) == ahead.end()) drop_prefetched(it);
    it = next;
  }
  TileListener listener;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    listener = listener_;
  }
  for (const TileKey& key : ahead) {  // nearest first
    if (prefetched_.size() >= settings_.max_prefetched_tiles) return;
    if (prefetched_.count(key)) continue;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stop_ || pending_center_) return;  // a plan comes first
    }
    // A failed one is not held: the plan tries it again and counts it.
    auto prepared = prepare_tile(key);
    if (!prepared.ok()) continue;
    PreparedTile& held = prefetched_.emplace(key, std::move(prepared).value()).first->second;
    bool plan_waiting = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++status_.prefetched;
      plan_waiting = stop_ || pending_center_.has_value();
    }
    // The listener's part of the tile too, unless a plan waits for the
    // worker (it then does it when the tile loads, as without loading ahead).
    if (held.voxels && listener.loaded_ahead && !plan_waiting) {
      listener.loaded_ahead(*held.tile);
      held.announced = true;
    }
  }
}

void MapTargetManager::drop_prefetched(std::map<TileKey, PreparedTile>::iterator it) {
  if (it->second.announced) {
    std::function<void(TileKey)> dropped;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      dropped = listener_.dropped_ahead;
    }
    if (dropped) dropped(it->first);
  }
  prefetched_.erase(it);
}

void MapTargetManager::execute_plan(const Eigen::Vector3d& center_m, std::uint64_t plan) {
  auto listed = wanted_tiles(center_m);
  const bool listing_failed = !listed.has_value();
  const std::vector<TileKey> wanted = listed ? std::move(*listed) : std::vector<TileKey>{};

  std::set<TileKey> resident, low_validity;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    resident = resident_;
    low_validity = low_validity_;
  }
  std::vector<TileKey> remove;
  for (const TileKey& key : resident) {
    if (distance_to_tile(grid_.bounds(key), center_m.x(), center_m.y()) > settings_.unload_radius_m) {
      remove.push_back(key);
    }
  }
  for (auto it = low_validity.begin(); it != low_validity.end();) {
    if (distance_to_tile(grid_.bounds(*it), center_m.x(), center_m.y()) > settings_.unload_radius_m) {
      it = low_validity.erase(it);
    } else {
      ++it;
    }
  }
  // Keep the resident set within max_tiles after adding the wanted ones.
  std::vector<std::shared_ptr<const TileVoxels>> add;
  std::vector<std::shared_ptr<const LoadedTile>> add_tiles;  // parallel to add
  std::size_t failed = 0, hits = 0;
  std::vector<TileKey> announced;  // taken from the tiles loaded ahead that the listener saw
  for (const TileKey& key : wanted) {
    if (resident.count(key) || low_validity.count(key)) continue;
    PreparedTile prepared;
    if (auto ahead = prefetched_.find(key); ahead != prefetched_.end()) {
      prepared = std::move(ahead->second);
      prefetched_.erase(ahead);
      if (prepared.announced) announced.push_back(key);
      ++hits;
    } else {
      auto fetched = prepare_tile(key);
      if (!fetched.ok()) {
        ++failed;
        continue;
      }
      prepared = std::move(fetched).value();
    }
    if (!prepared.voxels) {
      low_validity.insert(key);
      continue;
    }
    add.push_back(prepared.voxels);
    add_tiles.push_back(prepared.tile);
  }
  for (const TileKey& key : remove) resident.erase(key);
  for (const auto& tile : add) resident.insert(tile->tile);
  while (resident.size() > settings_.max_tiles) {  // evict the farthest
    auto farthest = std::max_element(resident.begin(), resident.end(), [&](TileKey a, TileKey b) {
      return distance_to_tile(grid_.bounds(a), center_m.x(), center_m.y()) <
             distance_to_tile(grid_.bounds(b), center_m.x(), center_m.y());
    });
    remove.push_back(*farthest);
    resident.erase(farthest);
  }
  const bool changed = !add.empty() || !remove.empty();
  const bool recenter = (center_m - target_origin_m_).head<2>().norm() > settings_.recenter_distance_m;
  TileListener listener;
  WindowTiles before;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    listener = listener_;
    before = WindowTiles{resident_versions_, resident_voxels_, excluded_};
  }
  WindowTiles after = before;
  apply_changes(after, add, add_tiles, remove);

  // Publishes `tiles` as the window with the plan's listing and counts;
  // `match`: the match target built for them, or null to rebuild it here
  // (when `rebuild_match`) or keep the current one.
  auto publish = [&](const WindowTiles& tiles, bool applied, std::shared_ptr<const NdtTarget> match,
                     bool rebuild_match) {
    std::lock_guard<std::mutex> lock(mutex_);
    const std::size_t failed_now = applied ? failed : failed + add.size();
    if (applied) {
      status_.loads += add.size();
      status_.unloads += remove.size();
      status_.prefetch_hits += hits;
    }
    // An exclusion changed meanwhile (on another thread) is kept, and the match target built with it.
    const bool excluded_moved = excluded_ != before.excluded;
    resident_versions_ = tiles.versions;
    resident_voxels_ = tiles.voxels;
    resident_.clear();
    for (const auto& entry : tiles.voxels) resident_.insert(resident_.end(), entry.first);
    if (!excluded_moved) {
      excluded_ = tiles.excluded;
    } else if (applied) {
      for (std::size_t i = 0; i < add.size(); ++i) {  // as apply_changes
        auto it = excluded_.find(add[i]->tile);
        if (it != excluded_.end() && it->second != add_tiles[i]->info.version) excluded_.erase(it);
      }
    }
    if (match && !excluded_moved) {
      match_target_ = std::move(match);
    } else if (rebuild_match || excluded_moved) {
      rebuild_match_target_locked();
    }
    if (!listing_failed) {
      listed_.clear();
      for (const TileKey& key : wanted) listed_.insert(key);
      listed_center_ = center_m;
    }
    low_validity_ = low_validity;
    status_.resident_tiles = resident_.size();
    status_.low_validity_tiles = low_validity_.size();
    status_.wanted_tiles = wanted.size();
    status_.failed_tiles = failed_now;
    status_.pending_tiles = failed_now;
    status_.listing_failed = listing_failed;
    published_plans_ = plan;
  };

  // With tiles left out of the match the scan waits only for the match
  // target (of the tiles it trusts): it is built and published first, the
  // full target (the judgement's: wait_idle) after it. Same frame: only a
  // recentering moves the origin, and such a plan builds the full one first.
  std::shared_ptr<const NdtTarget> match_first;
  // (A tile both added and evicted, at the max_tiles cap, takes the plain
  // path: the listener hears of it in the order the voxel map applies it.)
  const bool add_evicted = std::any_of(add.begin(), add.end(), [&](const auto& tile) {
    return std::find(remove.begin(), remove.end(), tile->tile) != remove.end();
  });
  if (changed && !recenter && !add_evicted) {
    match_first = match_target_of(after.voxels, after.excluded, voxel_map_->target()->origin_m());
  }
  bool applied = true;
  if (match_first) {
    publish(after, true, std::move(match_first), false);
    idle_.notify_all();
    // The scan matches against the published match target meanwhile. The
    // listener hears of the tiles that left only once the full target
    // without them stands, so a failed build can still go back.
    if (listener.loaded) {
      for (const auto& tile : add_tiles) listener.loaded(*tile);
    }
    if (voxel_map_->update(add, remove).ok()) {
      if (listener.unloaded) {
        for (const TileKey& key : remove) listener.unloaded(key);
      }
      return;
    }
    // Not expected (the match target of the same tiles was built): back to
    // the window before this plan rather than judge against another one.
    {
      std::lock_guard<std::mutex> lock(mutex_);
      status_.loads -= add.size();
      status_.unloads -= remove.size();
      status_.prefetch_hits -= hits;
    }
    publish(before, false, nullptr, true);
    if (listener.unloaded) {
      for (const auto& tile : add) listener.unloaded(tile->tile);
    }
    return;
  }
  if (changed) applied = voxel_map_->update(add, remove).ok();
  bool recentered = false;
  if (recenter && voxel_map_->set_origin(center_m).ok()) {
    target_origin_m_ = center_m;
    recentered = true;
  }
  // The match target follows the full target's tiles and frame; unchanged
  // when neither changed.
  publish(applied ? after : before, applied, nullptr, recentered || (applied && changed));
  idle_.notify_all();
  // The scan matches against the published target meanwhile.
  if (!applied && listener.dropped_ahead) {
    for (const TileKey& key : announced) listener.dropped_ahead(key);
  }
  if (applied) {
    if (listener.unloaded) {
      for (const TileKey& key : remove) listener.unloaded(key);
    }
    if (listener.loaded) {
      for (const auto& tile : add_tiles) listener.loaded(*tile);
    }
  }
}

}  // namespace fleetmap
