// The robot-side tile caches behind api/tile_client.
//
// MemoryTileCache: decoded tiles in an LRU bounded by bytes (points dominate:
// 16 bytes each), with the time each was last confirmed by the server.
//
// DiskTileCache: blobs content-addressed by their SHA-256
// (DIR/blobs/ab/abcdef...), so identical content is stored once and a file's
// name is its checksum; plus, per map, what the server last said each tile's
// head is (DIR/maps/<map>/heads/<ix>_<iy>.json) and the map's metadata
// (DIR/maps/<map>/map.json), so that a robot restarted without network can
// still localize. Every file is written to a temporary name, fsync'ed and
// renamed: a crash leaves the old file or the new one, never a torn one. A
// blob whose bytes no longer hash to its name is deleted and reported as
// kDataLoss.
//
// Thread safety: both classes are safe to call from many threads.
#pragma once

#include <chrono>
#include <cstddef>
#include <list>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "mapserver/tile_source.hpp"
#include "storage/status.hpp"

namespace fleetmap::api {

using SteadyTime = std::chrono::steady_clock::time_point;

struct CachedTile {
  std::shared_ptr<const LoadedTile> tile;
  SteadyTime validated;  // when the server last confirmed it is the head
};

class MemoryTileCache {
 public:
  explicit MemoryTileCache(std::size_t max_bytes) : max_bytes_(max_bytes) {}

  std::optional<CachedTile> get(TileKey key);  // a hit becomes most recently used
  void put(TileKey key, std::shared_ptr<const LoadedTile> tile, SteadyTime validated);
  void mark_validated(TileKey key, SteadyTime validated);
  void erase(TileKey key);

  std::size_t bytes() const;
  std::size_t size() const;
  std::vector<TileKey> keys() const;

  static std::size_t cost_bytes(const LoadedTile& tile);

 private:
  struct Entry {
    TileKey key;
    CachedTile value;
    std::size_t bytes = 0;
  };
  void evict_locked();

  const std::size_t max_bytes_;
  mutable std::mutex mutex_;
  std::list<Entry> lru_;  // front = most recently used
  std::unordered_map<TileKey, std::list<Entry>::iterator, TileKeyHash> index_;
  std::size_t bytes_ = 0;
};

// What the server last said about a tile: its head and validity.
struct CachedHead {
  TileVersionInfo info;
  std::optional<TileValidity> validity;
};

class DiskTileCache {
 public:
  static Result<std::unique_ptr<DiskTileCache>> open(const std::string& dir);

  Status put_blob(const std::string& content_hash, const std::string& bytes);
  // kNotFound when absent; kDataLoss (and the file removed) when corrupt.
  Result<std::string> get_blob(const std::string& content_hash);
  bool has_blob(const std::string& content_hash) const;

  Status put_head(const std::string& map, const CachedHead& head);
  Result<CachedHead> get_head(const std::string& map, TileKey key);
  Status erase_head(const std::string& map, TileKey key);
  std::vector<TileKey> head_keys(const std::string& map) const;

  Status put_map(const MapInfo& info);
  Result<MapInfo> get_map(const std::string& name);

  const std::string& dir() const { return dir_; }

 private:
  explicit DiskTileCache(std::string dir) : dir_(std::move(dir)) {}
  std::string blob_path(const std::string& content_hash) const;
  std::string head_path(const std::string& map, TileKey key) const;
  Status write_atomically(const std::string& path, const std::string& bytes);

  std::string dir_;
  std::mutex tmp_mutex_;
  std::uint64_t tmp_counter_ = 0;
};

}  // namespace fleetmap::api
