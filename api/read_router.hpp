// ReadRouter: which store a read is served from when the server has a read
// replica (a PostgreSQL hot standby; `fleetmap serve --read-replica`).
//
// Policy (docs/scale.md, "Reads from the standby"): reads go to the replica
// unless the client states the map revision it has seen (request header
// X-Fleetmap-Min-Revision: R, which commit responses return as
// X-Fleetmap-Revision) and the replica has not replayed R yet; then the read
// waits up to max_wait for the replica and otherwise goes to the primary. So
// a client that committed revision R and sends it is never served a state
// older than R. Reads without the header may see the replica's lag. A replica
// that fails a revision probe is left alone for replica_retry (reads go to the
// primary meanwhile).
//
// The replica's revision per map is cached for revision_ttl; a cached value is
// never ahead of the replica (revisions only grow), so trusting it for R is safe.
//
// Thread safety: choose() and stats() may be called from many threads.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <unordered_map>

#include "storage/tile_store.hpp"

namespace fleetmap::api {

struct ReadRouterSettings {
  std::chrono::milliseconds revision_ttl{20};
  std::chrono::milliseconds max_wait{0};
  std::chrono::milliseconds replica_retry{1000};
};

struct ReadTarget {
  TileStore* store = nullptr;
  bool replica = false;
};

struct ReadRouterStats {
  std::uint64_t replica_reads = 0;
  std::uint64_t primary_reads = 0;
  std::uint64_t behind = 0;          // reads sent to the primary because the replica lacked their revision
  std::uint64_t replica_errors = 0;  // failed revision probes
};

class ReadRouter {
 public:
  // `replica` may be null: every read goes to the primary.
  ReadRouter(TileStore& primary, std::shared_ptr<TileStore> replica, ReadRouterSettings settings);

  bool has_replica() const { return replica_ != nullptr; }
  ReadTarget choose(MapId map, std::optional<std::int64_t> min_revision);
  ReadRouterStats stats() const;

 private:
  using Clock = std::chrono::steady_clock;
  struct Probe {
    std::int64_t revision = -1;
    Clock::time_point at;
  };
  // The replica's revision of `map`, probed again when older than revision_ttl
  // or below `want`; nullopt when the replica failed.
  std::optional<std::int64_t> replica_revision(MapId map, std::int64_t want);
  ReadTarget primary();

  TileStore& primary_;
  std::shared_ptr<TileStore> replica_;
  const ReadRouterSettings settings_;
  std::mutex mutex_;
  std::unordered_map<MapId, Probe> probes_;
  Clock::time_point replica_down_until_{};
  std::atomic<std::uint64_t> replica_reads_{0}, primary_reads_{0}, behind_{0}, replica_errors_{0};
};

}  // namespace fleetmap::api
