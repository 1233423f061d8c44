// Test helpers shared by the repair tests: the synthetic street of
// repair_test_scene.hpp placed in tile row iy = 0, cut into tiles, and an
// in-memory TileSource holding such tiles.
#pragma once

#include <map>
#include <memory>
#include <vector>

#include <Eigen/Geometry>

#include "mapserver/tile_source.hpp"
#include "storage/tile_cloud.hpp"
#include "tests/repair/repair_test_scene.hpp"

namespace fleetmap::repair_test {

// The street of street_scene() moved to run along y = 10, inside row iy = 0.
inline std::vector<SceneBox> street_in_row0(double length_m = 60.0) {
  auto s = street_scene(length_m);
  for (SceneBox& b : s) {
    b.min_m.y() += 10.0;
    b.max_m.y() += 10.0;
  }
  return s;
}

// The points of one tile (tile frame), each first moved by `distortion`.
inline TileCloud tile_from(const std::vector<Eigen::Vector3d>& pts_map, TileKey key, const Eigen::Isometry3d& distortion,
                           double tile_m) {
  TileCloud c;
  c.key = key;
  for (const Eigen::Vector3d& p : pts_map) {
    const Eigen::Vector3d q = distortion * p - Eigen::Vector3d(key.ix * tile_m, key.iy * tile_m, 0.0);
    if (q.x() < 0 || q.y() < 0 || q.x() >= tile_m || q.y() >= tile_m) continue;
    c.points.push_back({static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z()), 0.0f});
  }
  return c;
}

class MemoryTileSource final : public TileSource {
 public:
  explicit MemoryTileSource(double tile_m) { map_.tile_size_m = tile_m; }
  void put(const TileCloud& c) {
    auto t = std::make_shared<LoadedTile>();
    t->cloud = c;
    t->info.key = c.key;
    t->info.version = 1;
    tiles_[c.key] = t;
  }
  const MapInfo& map() const override { return map_; }
  Result<std::shared_ptr<const LoadedTile>> fetch(TileKey key) override {
    auto it = tiles_.find(key);
    if (it == tiles_.end()) return NotFound("no tile");
    return std::shared_ptr<const LoadedTile>(it->second);
  }
  Result<std::vector<TileKey>> keys_in(const TileKeyRange& r) override {
    std::vector<TileKey> out;
    for (const auto& [k, t] : tiles_) {
      if (k.ix >= r.min.ix && k.ix <= r.max.ix && k.iy >= r.min.iy && k.iy <= r.max.iy) out.push_back(k);
    }
    return out;
  }

 private:
  MapInfo map_;
  std::map<TileKey, std::shared_ptr<LoadedTile>> tiles_;
};

}  // namespace fleetmap::repair_test
