// BlobCache: the server-side memory cache in front of the store for the blob
// routes, so that a hot tile is answered without touching SQLite.
//
// Two tables with different freshness rules:
//
// - Bytes, keyed by content hash (the SHA-256 the store computed at commit).
//   Content-addressed bytes never go stale, so an entry is only ever evicted
//   for room. Bounded by `max_bytes` of blob data; replacement is CLOCK
//   (second chance, Corbato 1968): a hit only sets a flag under a shared lock,
//   so concurrent hits never serialise on an LRU list.
// - Metadata (a version's row and the tile's validity), keyed by
//   (map, tile, version) or (map, tile, head). Version state, the head and the
//   validity do change, so an entry is trusted only while both hold:
//     * the cache's generation is the one it was filled under. The server
//       bumps it (invalidate_metadata) after every write request it handles,
//       before the response is sent, so a client that saw its commit answered
//       never reads the old head back. A poll of the maps' revision counters,
//       at most every `revision_poll`, bumps it too: a commit by another
//       process or another store handle is seen within about that interval;
//     * it is younger than `metadata_ttl`: bounds how stale a change that does
//       not move the revision (validity scored by another process) can be.
//   Both bounds are well below the head URLs' Cache-Control max-age, which
//   already allows any HTTP cache to serve a head that old.
//
// Fill races are safe: the generation is read before the store is, so a row
// read before a write and stored after the write's bump is never served.
//
// Thread safety: every method may be called from any thread.
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <shared_mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::api {

struct BlobCacheSettings {
  std::size_t max_bytes = 256u << 20;  // blob bytes held; 0 disables the bytes table
  std::size_t max_metadata_entries = 1u << 17;
  std::chrono::milliseconds revision_poll{100};
  std::chrono::milliseconds metadata_ttl{1000};
};

// What the blob routes need to answer for one tile version, besides the bytes.
struct TileMetadata {
  TileVersionInfo info;
  std::optional<TileValidity> validity;  // nullopt: never scored
};

struct BlobCacheStats {
  std::uint64_t metadata_hits = 0;
  std::uint64_t metadata_misses = 0;
  std::uint64_t blob_hits = 0;
  std::uint64_t blob_misses = 0;
  std::uint64_t blob_evictions = 0;
  std::uint64_t blob_bytes = 0;    // held now
  std::uint64_t blob_entries = 0;  // held now
  std::uint64_t generation = 0;    // metadata invalidations so far
};

class BlobCache {
 public:
  // The store must outlive the cache.
  BlobCache(TileStore& store, BlobCacheSettings settings);
  ~BlobCache();
  BlobCache(const BlobCache&) = delete;
  BlobCache& operator=(const BlobCache&) = delete;

  // The published head of a tile (kNotFound when it has none), or one version.
  Result<std::shared_ptr<const TileMetadata>> head(MapId map, TileKey key);
  Result<std::shared_ptr<const TileMetadata>> version(MapId map, TileKey key, std::int64_t version);

  // The bytes of the version `info` describes (from head() or version()).
  Result<std::shared_ptr<const std::string>> bytes(MapId map, const TileVersionInfo& info);

  // Drops every metadata entry's trust: call after a write to the store.
  void invalidate_metadata();

  BlobCacheStats stats() const;
  const BlobCacheSettings& settings() const { return settings_; }

 private:
  struct MetaKey {
    MapId map;
    TileKey key;
    std::int64_t version;  // 0: the head
    bool operator==(const MetaKey& o) const {
      return map == o.map && key.ix == o.key.ix && key.iy == o.key.iy && version == o.version;
    }
  };
  struct MetaKeyHash {
    std::size_t operator()(const MetaKey& k) const;
  };
  struct MetaEntry {
    std::shared_ptr<const TileMetadata> value;
    std::uint64_t generation = 0;
    std::int64_t filled_ns = 0;
  };
  struct BlobEntry {
    std::shared_ptr<const std::string> bytes;
    mutable std::atomic<bool> referenced{false};  // CLOCK's second-chance bit
  };

  Result<std::shared_ptr<const TileMetadata>> metadata(MapId map, TileKey key, std::int64_t version);
  // Polls the revision of every map seen, when `revision_poll` has passed.
  void maybe_poll_revisions(std::int64_t now_ns);
  void insert_bytes(const std::string& hash, std::shared_ptr<const std::string> bytes);

  TileStore& store_;
  const BlobCacheSettings settings_;
  std::atomic<std::uint64_t> generation_{0};

  mutable std::shared_mutex meta_mutex_;
  std::unordered_map<MetaKey, MetaEntry, MetaKeyHash> meta_;

  std::mutex poll_mutex_;  // guards revisions_; held by the one thread polling
  std::unordered_map<MapId, std::int64_t> revisions_;
  std::atomic<std::int64_t> next_poll_ns_{0};

  mutable std::shared_mutex blob_mutex_;
  std::unordered_map<std::string, BlobEntry> blobs_;
  std::deque<std::string> clock_;  // insertion order; the front is CLOCK's hand
  std::size_t blob_bytes_ = 0;     // guarded by blob_mutex_

  mutable std::atomic<std::uint64_t> metadata_hits_{0}, metadata_misses_{0}, blob_hits_{0}, blob_misses_{0},
      blob_evictions_{0};
};

}  // namespace fleetmap::api
