// PostgresTileStore: the TileStore for fleets, shared by several stateless
// servers (ARCHITECTURE.md: "PostgreSQL is the store for fleets that outgrow
// one host"). Same semantics, limits and error messages as SqliteTileStore
// (storage/store_validation.hpp holds the shared checks).
//
// Concurrency across servers: every transaction that writes a map's tiles
// first locks that map's revision row (SELECT ... FOR UPDATE). Writes to one
// map are therefore serialized across all servers, so (a) the head check and
// the insert of a commit are atomic: two servers committing on the same base
// get exactly one winner, the other kAborted; and (b) revisions become
// visible in order, with no gaps, so a change feed reader never skips one.
// Writes to different maps, and all reads, run in parallel. Waiting for the
// lock longer than lock_timeout_ms fails with kUnavailable, never hangs.
//
// Durability is the server's (synchronous_commit as configured). Blobs travel
// as binary bytea and are verified (size, CRCs, key, point count) on every
// read: kDataLoss if they do not match their row.
//
// Thread safety: all methods are safe to call from many threads; each call
// borrows a pooled connection. A write batch holds one connection and the
// map's lock until finished or destroyed; the store must outlive its batches.
#pragma once

#include <memory>
#include <string>

#include "storage/tile_store.hpp"

namespace fleetmap {

struct PostgresStoreOptions {
  std::string uri;             // postgresql://user@host:port/db?... (any libpq URI or key=value string)
  std::string schema;          // tables live here (created if missing); empty: the server's search_path
  int max_connections = 8;     // pool size per store handle, >= 1
  int lock_timeout_ms = 5000;  // row-lock and pool waits before kUnavailable
};

class PostgresTileStore final : public TileStore {
 public:
  // Connects, creating the schema and migrating it as needed.
  static Result<std::unique_ptr<PostgresTileStore>> open(const PostgresStoreOptions& options);
  ~PostgresTileStore() override;

  Result<int> schema_version();

  Result<MapInfo> create_map(const MapInfo& info) override;
  Result<MapInfo> map_info(const std::string& name) override;
  Result<std::vector<MapInfo>> list_maps() override;
  Result<std::int64_t> current_revision(MapId map) override;

  Result<TileVersionInfo> commit(MapId map, const CommitRequest& request) override;
  Result<std::unique_ptr<TileWriteBatch>> begin_batch(MapId map) override;
  Result<NewMapBatch> begin_batch_with_new_map(const MapInfo& info) override;
  Result<TileVersionInfo> publish_version(MapId map, TileKey key, std::int64_t version,
                                          const std::string& author) override;
  Result<TileVersionInfo> reject_version(MapId map, TileKey key, std::int64_t version, const std::string& author,
                                         const std::string& reason) override;
  Result<TileVersionInfo> rollback(MapId map, TileKey key, std::int64_t to_version, std::int64_t based_on_version,
                                   const std::string& author, const std::string& message) override;

  Result<TileVersionInfo> head(MapId map, TileKey key) override;
  Result<TileVersionInfo> version_info(MapId map, TileKey key, std::int64_t version) override;
  Result<TileBlob> read_head(MapId map, TileKey key) override;
  Result<TileBlob> read_version(MapId map, TileKey key, std::int64_t version) override;
  Result<std::vector<TileVersionInfo>> history(MapId map, TileKey key) override;
  Result<std::vector<TileVersionInfo>> list_heads(MapId map, std::optional<TileKeyRange> range) override;
  Result<std::vector<TileVersionInfo>> changes_since(MapId map, std::int64_t since_revision,
                                                     std::size_t limit) override;
  Result<std::vector<TileVersionInfo>> list_proposed(MapId map) override;

  Status put_validity(MapId map, const TileValidity& validity) override;
  Result<TileValidity> validity(MapId map, TileKey key) override;
  Result<std::vector<TileValidity>> list_validity(MapId map, bool flagged_only) override;

  Result<MismatchReport> add_report(MapId map, const MismatchReport& report) override;
  Result<std::vector<MismatchReport>> list_reports(MapId map, std::int64_t after_id, std::optional<TileKey> key,
                                                   std::size_t limit) override;

  Result<std::int64_t> fusion_backlog_generation(MapId map, TileKey key) override;
  Result<std::vector<TileKey>> list_fusion_backlog(MapId map, std::optional<TileKey> after, std::size_t limit) override;
  Status clear_fusion_backlog(MapId map, TileKey key, std::int64_t generation) override;

  Result<ApiToken> add_token(const ApiToken& token) override;
  Result<ApiToken> find_token(const std::string& secret_sha256_hex) override;
  Result<std::vector<ApiToken>> list_tokens() override;
  Status revoke_token(const std::string& name) override;

  struct Impl;

 private:
  explicit PostgresTileStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace fleetmap
