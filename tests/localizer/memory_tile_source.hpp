// MemoryTileSource: a TileSource over tiles held in memory, cut from a
// map-frame cloud with the real grid, for localizer tests that need a map
// without a database. It counts fetches so tests can check the window.
#pragma once

#include <atomic>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <vector>

#include <Eigen/Core>

#include "mapserver/tile_grid.hpp"
#include "mapserver/tile_source.hpp"

namespace fleetmap::testing {

class MemoryTileSource final : public TileSource {
 public:
  MemoryTileSource(const std::vector<Eigen::Vector3d>& points_map, double tile_size_m) {
    map_.name = "memory";
    map_.tile_size_m = tile_size_m;
    for (const auto& p : points_map) {
      const TileKey key{static_cast<std::int32_t>(std::floor(p.x() / tile_size_m)),
                        static_cast<std::int32_t>(std::floor(p.y() / tile_size_m))};
      auto& tile = tiles_[key];
      if (!tile) {
        tile = std::make_shared<LoadedTile>();
        tile->cloud.key = key;
        tile->info.key = key;
        tile->info.version = 1;
      }
      tile->cloud.points.push_back({static_cast<float>(p.x() - key.ix * tile_size_m),
                                    static_cast<float>(p.y() - key.iy * tile_size_m), static_cast<float>(p.z()), 0.f});
    }
  }

  void set_validity(TileKey key, double score) {
    std::lock_guard<std::mutex> lock(mutex_);
    TileValidity v;
    v.key = key;
    v.score = score;
    tiles_.at(key)->validity = v;
  }
  void set_unavailable(bool unavailable) { unavailable_ = unavailable; }

  const MapInfo& map() const override { return map_; }
  Result<std::shared_ptr<const LoadedTile>> fetch(TileKey key) override {
    ++fetches;
    if (unavailable_) return Unavailable("memory source switched off");
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = tiles_.find(key);
    if (it == tiles_.end()) return NotFound("no tile");
    return std::shared_ptr<const LoadedTile>(std::make_shared<LoadedTile>(*it->second));
  }
  Result<std::vector<TileKey>> keys_in(const TileKeyRange& range) override {
    if (unavailable_) return Unavailable("memory source switched off");
    std::lock_guard<std::mutex> lock(mutex_);
    std::vector<TileKey> out;
    for (const auto& [k, t] : tiles_) {
      if (k.ix >= range.min.ix && k.ix <= range.max.ix && k.iy >= range.min.iy && k.iy <= range.max.iy) {
        out.push_back(k);
      }
    }
    return out;
  }
  std::size_t tile_count() const { return tiles_.size(); }

  std::atomic<int> fetches{0};

 private:
  MapInfo map_;
  std::mutex mutex_;
  std::map<TileKey, std::shared_ptr<LoadedTile>> tiles_;
  std::atomic<bool> unavailable_{false};
};

}  // namespace fleetmap::testing
