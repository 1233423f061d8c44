// StoreTransfer: full-fidelity access to a tile store's rows, for moving a
// store between backends (`fleetmap migrate`, storage/store_migration.hpp).
//
// The TileStore interface assigns what a copy must keep: version numbers,
// revisions, creation and review times, report and token ids. A transfer
// endpoint reads every row as stored (scan_*) and writes rows exactly as
// given (import_*), bypassing the version ledger's rules, which the source
// store already applied. Each endpoint also keeps its own TileStore for the
// reads the interface already offers in full (maps, blobs, reports, tokens).
//
// Idempotence: every import_* call is one transaction that also records a
// progress marker (job, stage, cursor) in the destination, so a copy killed
// at any point resumes after its last committed batch. A row that is already
// present is skipped if it equals the one given and refused with
// kFailedPrecondition if it differs (the destination holds another store's
// data), so replaying a batch never duplicates or overwrites anything.
//
// Ids are kept (maps, reports, tokens), so clients' cursors (a report feed's
// after_id) stay valid on the new store; PostgreSQL's identity sequences are
// moved past the imported ids.
//
// Thread safety: one endpoint belongs to one thread at a time.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "storage/postgres_tile_store.hpp"
#include "storage/status.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap {

// One tile version row: TileVersionInfo plus the review columns it omits.
struct VersionRecord {
  TileVersionInfo info;
  std::optional<std::string> reviewed_by;
  std::optional<std::string> review_note;
  std::optional<std::int64_t> reviewed_unix_ms;
};

// A version row with its blob, as imported.
struct VersionWithBlob {
  VersionRecord record;
  std::string blob;
};

// Where a scan of versions resumes: strictly after (key, version) in
// (ix, iy, version) order; nullopt starts at the first row.
struct VersionCursor {
  TileKey key;
  std::int64_t version = 0;
};

struct HeadRecord {
  TileKey key;
  std::int64_t version = 0;
};

// Recorded in the destination with each imported batch.
struct ProgressMark {
  std::string job;     // one copy: its source's identity
  std::string stage;   // "tokens", "map/<name>/versions", ...
  std::string cursor;  // the last row the batch holds, as text
};

class StoreTransfer {
 public:
  virtual ~StoreTransfer() = default;

  // The store behind the endpoint, for the reads TileStore offers in full.
  virtual TileStore& store() = 0;
  // "sqlite" or "postgresql", for messages.
  virtual const char* backend() const = 0;

  // --- reading ---
  // At most `limit` rows each, ordered by (ix, iy[, version]) after the cursor.
  virtual Result<std::vector<VersionRecord>> scan_versions(MapId map, std::optional<VersionCursor> after,
                                                           std::size_t limit) = 0;
  virtual Result<std::vector<HeadRecord>> scan_heads(MapId map, std::optional<TileKey> after, std::size_t limit) = 0;
  virtual Result<std::vector<TileValidity>> scan_validity(MapId map, std::optional<TileKey> after,
                                                          std::size_t limit) = 0;

  // --- writing (the destination) ---
  // Creates the progress table if missing; call once before any import.
  virtual Status prepare_destination() = 0;
  // The cursor stored for (job, stage), if a batch of that stage committed.
  virtual Result<std::optional<std::string>> progress(const std::string& job, const std::string& stage) = 0;
  virtual Status clear_progress(const std::string& job) = 0;

  // The map with `info`'s id, name and creation time (all of them kept). An
  // existing map of that name with the same georeference is returned as is.
  virtual Result<MapInfo> import_map(const MapInfo& info) = 0;
  // Inserts each version with its blob (bytes checked against content_hash
  // and blob_bytes), moves the tile's head to a published version whose
  // revision is newer than the head's, and raises the map's revision
  // counter to the highest revision imported.
  virtual Status import_versions(MapId map, const std::vector<VersionWithBlob>& versions, const ProgressMark& mark) = 0;
  virtual Status import_validity(MapId map, const std::vector<TileValidity>& rows, const ProgressMark& mark) = 0;
  virtual Status import_reports(MapId map, const std::vector<MismatchReport>& reports, const ProgressMark& mark) = 0;
  virtual Status import_tokens(const std::vector<ApiToken>& tokens, const ProgressMark& mark) = 0;
  // Sets the map's revision counter (never lowers it).
  virtual Status import_revision(MapId map, std::int64_t revision, const ProgressMark& mark) = 0;
};

// An endpoint for a store URI as open_store accepts it (a path, sqlite:PATH,
// postgresql://...). The store is created and migrated if missing.
Result<std::unique_ptr<StoreTransfer>> open_store_transfer(const std::string& uri);
Result<std::unique_ptr<StoreTransfer>> open_sqlite_transfer(const std::string& path);
// A PostgreSQL endpoint with explicit options (a schema other than the
// search_path's, as the tests use).
Result<std::unique_ptr<StoreTransfer>> open_postgres_transfer(const PostgresStoreOptions& options);

}  // namespace fleetmap
