// SqliteTileStore: the embedded TileStore, one SQLite 3 file.
//
// Durability: WAL journal with synchronous=FULL, so a call that returned OK
// survives a process kill or power cut. Every write runs in one IMMEDIATE
// transaction (a batch: one for all of its commits); conflicts and bad input
// are detected inside it and roll it back, so a refused call writes nothing.
//
// Concurrency: one write connection behind a mutex (SQLite has one writer at a
// time anyway) and a pool of read connections, so readers never queue behind
// the writer: WAL gives each read a consistent snapshot while a write is in
// progress. Several processes may open the same file; their writers take
// turns through SQLite's lock (busy_timeout_ms), readers are unaffected.
//
// Corruption: a blob read back is checked (size, header and payload CRC, key
// and point count against its row) before it is returned: kDataLoss if not.
//
// Thread safety: all methods are safe to call from many threads. A write
// batch holds the write connection until finished or destroyed; other writers
// wait for it (up to busy_timeout_ms, then kUnavailable), so the thread that
// holds a batch must write through the batch, not through the store. The
// store must outlive its batches.
#pragma once

#include <memory>
#include <string>

#include "storage/tile_store.hpp"

namespace fleetmap {

struct SqliteStoreOptions {
  std::string path;             // the database file; created if missing
  int read_connections = 4;     // size of the reader pool, >= 1
  int busy_timeout_ms = 5000;   // how long a call waits for a lock before kUnavailable
  int reader_cache_kib = 8192;  // SQLite page cache of each read connection
};

class SqliteTileStore final : public TileStore {
 public:
  // Opens (creating and migrating as needed) the database at options.path.
  static Result<std::unique_ptr<SqliteTileStore>> open(const SqliteStoreOptions& options);
  ~SqliteTileStore() override;

  // The schema version of the open database (after migration: the latest).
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
  // Every version of the tile, oldest first; empty if the tile was never written.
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

  struct Impl;  // public only so the batch in the .cpp can name it

 private:
  explicit SqliteTileStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace fleetmap
