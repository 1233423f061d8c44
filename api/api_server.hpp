// ApiServer: fleetmap's HTTP API (cpp-httplib) over a TileStore.
//
// Routes live under /api/v1 and are described by the OpenAPI 3 document at
// /api/v1/openapi.json (api/openapi.cpp); /healthz, /readyz and /metrics sit
// at the root. Handlers stay thin: parse, call the store, map the Status
// (api/http_error.hpp). See api/routes_*.cpp for the endpoints.
//
// Lifecycle: bind() (port 0 picks a free port), then run() blocks the calling
// thread until stop() is called from any thread (or a signal handler thread).
// stop() refuses new connections, lets requests in flight finish, then run()
// returns once every worker has joined. /readyz answers 503 while draining.
//
// Thread safety: stop(), port() and is_ready() may be called from any thread.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::api {

struct ApiServerSettings {
  std::string host = "127.0.0.1";
  int port = 0;  // 0: any free port (see ApiServer::port())
  // Worker threads. cpp-httplib serves one connection per worker for its
  // keep-alive life, so this bounds the concurrent connections served.
  std::size_t threads = 64;
  // Reads without a token: for every map, or for the maps named here.
  bool open_reads = false;
  std::set<std::string> open_read_maps;
  // Bodies are bounded as they stream in, after any Content-Encoding is
  // decoded (chunked and gzip bodies too): past the limit the request gets
  // 413 and its connection is closed. Tile blobs may use max_body_bytes, JSON
  // bodies the smaller of both. Limits and why: docs/operations.md.
  std::size_t max_body_bytes = 64u << 20;
  std::size_t max_json_body_bytes = 8u << 20;
  // Points a committed tile blob may decode to (16 bytes each in memory):
  // identical points compress to almost nothing, so the body size alone
  // does not bound what decoding it costs.
  std::uint32_t max_commit_points = 8'000'000;
  // A JSON body is refused (400) before its document is built when it nests
  // deeper than this or holds more values (scalars, arrays, objects) than this.
  std::size_t max_json_depth = 64;
  std::size_t max_json_values = 200'000;
  // A report observed further ahead of the server's clock than this is
  // refused (400): a robot's clock error must not outweigh the fleet's
  // evidence (mapserver/validity_fusion.hpp, docs/validity.md).
  double max_report_clock_ahead_s = 300.0;
  double max_radius_m = 2000.0;  // tile queries by position
  std::size_t max_tiles_per_query = 2500;
  std::size_t max_page = 1000;  // changes, reports, history pages
  std::size_t max_reports_per_batch = 1000;
  int read_timeout_s = 10;   // one silent read
  int write_timeout_s = 10;  // one blocked write
  // Whole-request bounds (api/internal/bounded_http_server.hpp): the request
  // line and headers must arrive within header_timeout_s (pressured_... while
  // fewer than reserved_workers workers are free; 0: threads / 8, at least 1),
  // the body within body_timeout_s after them; at most max_header_bytes.
  double header_timeout_s = 10.0;
  double pressured_header_timeout_s = 1.0;
  double body_timeout_s = 120.0;
  std::size_t reserved_workers = 0;
  std::size_t max_header_bytes = 64u << 10;
  // Idle wait for a connection's next request (the short header timeout
  // under pressure); an idle connection notices stop() within 20 ms.
  int keep_alive_timeout_s = 2;
  // High on purpose: cpp-httplib 0.11's listen backlog is 5, so connections
  // recycled under load can have their SYN dropped and wait a 1 s retransmit.
  std::size_t keep_alive_max_requests = 100000;
  int head_max_age_s = 5;          // Cache-Control max-age of head (unversioned) URLs
  double token_cache_ttl_s = 2.0;  // how long a token lookup is trusted
  // Server-side tile cache in front of the store (api/blob_cache.hpp).
  std::size_t blob_cache_bytes = 256u << 20;  // blob bytes held; 0: always read blobs from the store
  // A commit by another process (or another store handle) is seen by the blob
  // routes within about this; commits through this server are seen at once.
  int cache_revision_poll_ms = 100;
  // Longest a cached head, version state or validity is trusted (bounds
  // changes by others that do not move the map revision); <= head_max_age_s.
  int cache_metadata_ttl_ms = 1000;
  // Fusions that failed after their reports were stored are retried while
  // the server runs: at start, after a failure, and every this many seconds
  // (api/validity_backlog_sweeper.hpp; 0: no timer).
  double validity_sweep_interval_s = 5.0;
  // With a read replica: how long a read that states a revision the replica
  // has not replayed waits for it before going to the primary (api/read_router.hpp).
  int replica_max_wait_ms = 0;
  std::string access_log = "-";  // "-" stdout, "off", or a file path
  std::string assets_dir;        // served at / when set (the dashboard)
};

class ApiServer {
 public:
  // The store must outlive the server.
  ApiServer(std::shared_ptr<TileStore> store, ApiServerSettings settings);
  // Reads from `read_replica` (a hot standby of `store`) with read-your-writes
  // by map revision (api/read_router.hpp); writes, blobs and auth use `store`.
  ApiServer(std::shared_ptr<TileStore> store, std::shared_ptr<TileStore> read_replica, ApiServerSettings settings);
  ~ApiServer();
  ApiServer(const ApiServer&) = delete;
  ApiServer& operator=(const ApiServer&) = delete;

  // Binds the listening socket; kUnavailable if the address is taken.
  Status bind();
  // Serves until stop(); returns after in-flight requests have finished.
  Status run();
  void stop();

  int port() const;
  bool is_ready() const;
  // Every route's OpenAPI operationId (also its metrics label).
  std::vector<std::string> operation_ids() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fleetmap::api
