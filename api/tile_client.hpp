// TileClient: the robot side of the map server, a TileSource the localizer
// uses exactly like the store-backed one.
//
// - Memory LRU (bytes-bounded) of decoded tiles, and an optional on-disk cache
//   (api/tile_cache.hpp) that survives restarts.
// - A cached head is trusted for `revalidate_after_s` (the server's
//   Cache-Control max-age), then revalidated with If-None-Match: a 304 costs
//   no body, a 200 brings the new version.
// - prefetch_along(position, velocity, horizon) fetches the tiles the robot
//   is about to enter on a background thread, so the localizer's fetch() is a
//   memory hit when it gets there.
// - Retries with exponential backoff and timeouts (api/http_transport.hpp).
// - Offline mode: when the server cannot be reached the client keeps serving
//   what it has cached (memory, then disk), reports degraded() and probes the
//   server again every `offline_probe_interval_s`, without blocking fetch()
//   on network timeouts in between.
//
// Thread safety: every method may be called from many threads.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>

#include <Eigen/Core>

#include "api/http_transport.hpp"
#include "api/tile_cache.hpp"
#include "mapserver/tile_grid.hpp"
#include "mapserver/tile_source.hpp"

namespace fleetmap::api {

struct TileClientSettings {
  std::string server_url;  // http://HOST:PORT
  std::string map_name;
  std::string token;  // bearer secret (reader role or above); empty for open reads
  std::size_t memory_cache_bytes = 512u << 20;
  std::string disk_cache_dir;  // empty: memory only
  double revalidate_after_s = 5.0;
  double connect_timeout_s = 1.0;
  double request_timeout_s = 5.0;
  int max_attempts = 3;
  double backoff_initial_s = 0.05;
  double backoff_max_s = 1.0;
  double offline_probe_interval_s = 2.0;
  // Longest answer accepted from the server (a tile blob, a tile list).
  std::size_t max_response_bytes = 64u << 20;
  // Prefetch covers the tiles within this distance of the predicted path.
  double prefetch_corridor_m = 10.0;
};

struct TileClientStats {
  std::uint64_t memory_hits = 0;     // served without asking the server
  std::uint64_t revalidated = 0;     // 304 Not Modified
  std::uint64_t downloads = 0;       // 200 with a body
  std::uint64_t disk_hits = 0;       // decoded from the disk cache
  std::uint64_t offline_served = 0;  // served from cache while the server was away
  std::uint64_t failures = 0;        // requests that got no usable answer
  std::uint64_t prefetched = 0;      // tiles fetched by prefetch_along
  std::uint64_t bytes_downloaded = 0;
};

struct TileClientHealth {
  bool online = true;
  std::string last_error;  // why the client went offline, when it is
};

class TileClient final : public TileSource {
 public:
  // Fetches the map's metadata (or, when the server is unreachable, the copy
  // kept in the disk cache) and starts the prefetch thread.
  static Result<std::unique_ptr<TileClient>> connect(TileClientSettings settings);
  ~TileClient() override;

  const MapInfo& map() const override { return map_; }
  Result<std::shared_ptr<const LoadedTile>> fetch(TileKey key) override;
  Result<std::vector<TileKey>> keys_in(const TileKeyRange& range) override;

  // Queues a prefetch of the tiles along position + velocity * t for t in
  // [0, horizon_s] (map frame, metres and m/s). Returns at once; a newer call
  // replaces a queued older one.
  void prefetch_along(const Eigen::Vector2d& position_map, const Eigen::Vector2d& velocity_map_mps, double horizon_s);
  // Blocks until the prefetch queue is empty (tests, tools).
  void wait_prefetch_idle();

  bool degraded() const { return !online_.load(); }
  TileClientHealth health() const;
  TileClientStats stats() const;

 private:
  TileClient(TileClientSettings settings, MapInfo map, TileGrid grid, std::unique_ptr<HttpTransport> transport,
             std::unique_ptr<DiskTileCache> disk);

  // Whether a network call may be tried now (online, or offline and due a probe).
  bool network_allowed(int& attempts);
  void mark_online();
  void mark_offline(const std::string& why);
  Result<std::shared_ptr<const LoadedTile>> serve_cached(TileKey key, const std::optional<CachedTile>& memory,
                                                         const Status& why);
  Result<std::shared_ptr<const LoadedTile>> load_from_disk(TileKey key);
  void prefetch_loop();

  const TileClientSettings settings_;
  const MapInfo map_;
  const TileGrid grid_;
  const std::string tile_prefix_;  // /api/v1/maps/<map>/tiles/
  std::unique_ptr<HttpTransport> transport_;
  std::unique_ptr<DiskTileCache> disk_;  // null without a cache dir
  MemoryTileCache memory_;

  std::atomic<bool> online_{true};
  mutable std::mutex state_mutex_;
  SteadyTime next_probe_{};
  std::string last_error_;
  std::unordered_map<TileKey, SteadyTime, TileKeyHash> missing_;  // tiles the server said do not exist

  struct Counters {
    std::atomic<std::uint64_t> memory_hits{0}, revalidated{0}, downloads{0}, disk_hits{0}, offline_served{0},
        failures{0}, prefetched{0}, bytes_downloaded{0};
  } counters_;

  struct PrefetchRequest {
    Eigen::Vector2d position;
    Eigen::Vector2d velocity;
    double horizon_s;
  };
  std::mutex prefetch_mutex_;
  std::condition_variable prefetch_cv_;
  std::optional<PrefetchRequest> prefetch_pending_;
  bool prefetch_busy_ = false;
  bool stopping_ = false;
  std::thread prefetch_thread_;
};

// The keys a prefetch along a straight path covers, nearest first: every tile
// within `corridor_m` of the segment position -> position + velocity * horizon.
std::vector<TileKey> keys_along_path(const TileGrid& grid, const Eigen::Vector2d& position,
                                     const Eigen::Vector2d& velocity, double horizon_s, double corridor_m,
                                     std::size_t max_tiles);

}  // namespace fleetmap::api
