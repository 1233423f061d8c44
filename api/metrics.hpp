// Server metrics in the Prometheus text exposition format (version 0.0.4),
// written here rather than through a client library: the set is small and
// fixed, and every hot-path update is one relaxed atomic add, no lock.
//
// Routes are known up front (their OpenAPI operationId is the `route` label),
// so every per-route counter and histogram bucket is preallocated.
//
// Thread safety: every method may be called from any thread.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace fleetmap::api {

// The server's tile cache (api/blob_cache.hpp), as the exposition reports it.
struct TileCacheCounters {
  std::uint64_t metadata_hits = 0, metadata_misses = 0;
  std::uint64_t blob_hits = 0, blob_misses = 0, blob_evictions = 0;
  std::uint64_t blob_bytes = 0, blob_entries = 0;
  std::uint64_t invalidations = 0;
};

class ServerMetrics {
 public:
  // Upper bounds (seconds) of the latency histogram buckets; +Inf is implicit.
  static constexpr std::array<double, 14> kLatencyBucketsS = {0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01,
                                                              0.025,  0.05,    0.1,    0.25,  0.5,    1.0,   5.0};

  // `routes` are the label values; index i in observe_request refers to routes[i].
  explicit ServerMetrics(std::vector<std::string> routes);
  ~ServerMetrics();

  std::size_t route_count() const { return routes_.size(); }
  // The index of a route label, or the "unmatched" route (always last).
  std::size_t route_index(const std::string& route) const;
  std::size_t unmatched_route() const { return routes_.size() - 1; }

  void observe_request(std::size_t route, int http_status, double seconds);
  void add_tile_bytes(std::uint64_t bytes) { tile_bytes_.fetch_add(bytes, std::memory_order_relaxed); }
  void add_not_modified() { not_modified_.fetch_add(1, std::memory_order_relaxed); }
  void add_reports(std::uint64_t stored, std::uint64_t duplicates);
  void add_commit_ok() { commits_ok_.fetch_add(1, std::memory_order_relaxed); }
  void add_commit_conflict() { commits_conflict_.fetch_add(1, std::memory_order_relaxed); }
  void add_commit_error() { commits_error_.fetch_add(1, std::memory_order_relaxed); }
  void add_auth_failure() { auth_failures_.fetch_add(1, std::memory_order_relaxed); }
  void in_flight_delta(int delta) { in_flight_.fetch_add(delta, std::memory_order_relaxed); }

  // Read at exposition time (the cache keeps its own counters); set once, before serving.
  void set_tile_cache_source(std::function<TileCacheCounters()> source) { tile_cache_source_ = std::move(source); }

  // The whole exposition, ready to serve as text/plain; version=0.0.4.
  std::string exposition() const;

 private:
  static constexpr int kMinStatus = 100;
  static constexpr int kMaxStatus = 599;
  struct RouteCounters;

  std::vector<std::string> routes_;
  std::unique_ptr<RouteCounters[]> counters_;
  std::atomic<std::uint64_t> tile_bytes_{0};
  std::atomic<std::uint64_t> not_modified_{0};
  std::atomic<std::uint64_t> reports_stored_{0};
  std::atomic<std::uint64_t> reports_duplicate_{0};
  std::atomic<std::uint64_t> commits_ok_{0};
  std::atomic<std::uint64_t> commits_conflict_{0};
  std::atomic<std::uint64_t> commits_error_{0};
  std::atomic<std::uint64_t> auth_failures_{0};
  std::atomic<std::int64_t> in_flight_{0};
  std::function<TileCacheCounters()> tile_cache_source_;
};

}  // namespace fleetmap::api
