#include "storage/internal/sqlite_schema.hpp"

#include <string>

namespace fleetmap::sqlite {
namespace {

// Version 1: maps, append-only tile versions, heads and the revision counter.
constexpr const char* kSchemaV1 = R"sql(
CREATE TABLE maps (
  id              INTEGER PRIMARY KEY,
  name            TEXT    NOT NULL UNIQUE,
  frame           TEXT    NOT NULL,
  origin_lat_deg  REAL    NOT NULL,
  origin_lon_deg  REAL    NOT NULL,
  origin_alt_m    REAL    NOT NULL,
  tile_size_m     REAL    NOT NULL CHECK (tile_size_m > 0),
  quantization_m  REAL    NOT NULL CHECK (quantization_m > 0),
  created_unix_ms INTEGER NOT NULL,
  description     TEXT    NOT NULL DEFAULT ''
);

-- The map revision counter: how many publications the map has seen.
CREATE TABLE map_revisions (
  map_id   INTEGER PRIMARY KEY REFERENCES maps (id),
  revision INTEGER NOT NULL CHECK (revision >= 0)
);

-- Blob bytes, deduplicated by content hash: a rollback (or re-import of an
-- identical tile) points at the existing row instead of copying megabytes.
CREATE TABLE tile_blobs (
  id           INTEGER PRIMARY KEY,
  content_hash TEXT    NOT NULL UNIQUE,
  bytes        BLOB    NOT NULL
);

-- Append-only: rows are inserted, and only state/revision/review columns of a
-- proposed version ever change (when it is published or rejected).
CREATE TABLE tile_versions (
  map_id           INTEGER NOT NULL REFERENCES maps (id),
  ix               INTEGER NOT NULL,
  iy               INTEGER NOT NULL,
  version          INTEGER NOT NULL CHECK (version >= 1),
  parent_version   INTEGER,
  author           TEXT    NOT NULL,
  source           TEXT    NOT NULL CHECK (source IN ('survey', 'repair', 'manual')),
  state            TEXT    NOT NULL CHECK (state IN ('proposed', 'published', 'rejected')),
  created_unix_ms  INTEGER NOT NULL,
  message          TEXT    NOT NULL,
  point_count      INTEGER NOT NULL CHECK (point_count >= 0),
  content_hash     TEXT    NOT NULL,
  blob_bytes       INTEGER NOT NULL CHECK (blob_bytes >= 0),
  revision         INTEGER,
  rollback_of      INTEGER,
  evidence_json    TEXT    NOT NULL,
  blob_id          INTEGER NOT NULL REFERENCES tile_blobs (id),
  reviewed_by      TEXT,
  review_note      TEXT,
  reviewed_unix_ms INTEGER,
  PRIMARY KEY (map_id, ix, iy, version),
  CHECK ((state = 'published') = (revision IS NOT NULL))
) WITHOUT ROWID;

-- "What changed since revision R" is a range scan of this index.
CREATE UNIQUE INDEX tile_versions_by_revision ON tile_versions (map_id, revision)
  WHERE revision IS NOT NULL;
CREATE INDEX tile_versions_proposed ON tile_versions (map_id, ix, iy, version)
  WHERE state = 'proposed';

-- The published head per tile. Its primary key (map_id, ix, iy) is the index
-- box queries use: a range on ix, filtered on iy.
CREATE TABLE tile_heads (
  map_id  INTEGER NOT NULL,
  ix      INTEGER NOT NULL,
  iy      INTEGER NOT NULL,
  version INTEGER NOT NULL,
  PRIMARY KEY (map_id, ix, iy),
  FOREIGN KEY (map_id, ix, iy, version) REFERENCES tile_versions (map_id, ix, iy, version)
) WITHOUT ROWID;
)sql";

// Version 2: validity beside the geometry, mismatch reports, API tokens.
constexpr const char* kSchemaV2 = R"sql(
CREATE TABLE tile_validity (
  map_id          INTEGER NOT NULL REFERENCES maps (id),
  ix              INTEGER NOT NULL,
  iy              INTEGER NOT NULL,
  score           REAL    NOT NULL CHECK (score >= 0.0 AND score <= 1.0),
  flagged         INTEGER NOT NULL CHECK (flagged IN (0, 1)),
  evidence_json   TEXT    NOT NULL,
  updated_unix_ms INTEGER NOT NULL,
  PRIMARY KEY (map_id, ix, iy)
) WITHOUT ROWID;
CREATE INDEX tile_validity_flagged ON tile_validity (map_id, ix, iy) WHERE flagged = 1;

CREATE TABLE mismatch_reports (
  id                         INTEGER PRIMARY KEY,
  map_id                     INTEGER NOT NULL REFERENCES maps (id),
  report_uid                 TEXT    NOT NULL,
  ix                         INTEGER NOT NULL,
  iy                         INTEGER NOT NULL,
  robot_id                   TEXT    NOT NULL,
  observed_unix_ms           INTEGER NOT NULL,
  received_unix_ms           INTEGER NOT NULL,
  tile_version               INTEGER NOT NULL,
  points_in_tile             INTEGER NOT NULL,
  inlier_ratio               REAL    NOT NULL,
  unexplained_ratio          REAL    NOT NULL,
  free_space_violation_ratio REAL    NOT NULL,
  pose_disagreement_m        REAL    NOT NULL,
  pose_std_m                 REAL    NOT NULL,
  author                     TEXT    NOT NULL,
  detail_json                TEXT    NOT NULL,
  UNIQUE (map_id, report_uid)
);
CREATE INDEX mismatch_reports_by_tile ON mismatch_reports (map_id, ix, iy, id);

CREATE TABLE api_tokens (
  id                INTEGER PRIMARY KEY,
  name              TEXT    NOT NULL UNIQUE,
  role              TEXT    NOT NULL CHECK (role IN ('reader', 'robot', 'operator', 'admin')),
  secret_sha256_hex TEXT    NOT NULL UNIQUE,
  created_unix_ms   INTEGER NOT NULL,
  revoked_unix_ms   INTEGER
);
)sql";

// Version 3: the fusion backlog (mapserver/validity_updater.hpp). A tile is
// listed while stored reports, or a new head, may not be fused into its
// validity yet; the write that lists it raises `generation` in its own
// transaction, so a fusion clears the row only when nothing arrived since it
// began. Stores from before may hold reports whose fusion failed: every
// reported tile is listed once, to be fused by the next server that opens it.
constexpr const char* kSchemaV3 = R"sql(
CREATE TABLE tile_fusion_backlog (
  map_id     INTEGER NOT NULL REFERENCES maps (id),
  ix         INTEGER NOT NULL,
  iy         INTEGER NOT NULL,
  generation INTEGER NOT NULL CHECK (generation >= 1),
  PRIMARY KEY (map_id, ix, iy)
) WITHOUT ROWID;
INSERT INTO tile_fusion_backlog (map_id, ix, iy, generation)
  SELECT DISTINCT map_id, ix, iy, 1 FROM mismatch_reports;
)sql";

}  // namespace

const std::vector<Migration>& tile_store_migrations() {
  static const std::vector<Migration> migrations = {
      {1, "maps, tile versions, heads, revisions", kSchemaV1},
      {2, "tile validity, mismatch reports, API tokens", kSchemaV2},
      {3, "fusion backlog", kSchemaV3},
  };
  return migrations;
}

int latest_schema_version() { return tile_store_migrations().back().version; }

Result<int> schema_version(SqliteDb& db) {
  FLEETMAP_ASSIGN_OR_RETURN(
      Statement has_table,
      db.prepare("SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'schema_version'"));
  FLEETMAP_ASSIGN_OR_RETURN(bool row, has_table.step());
  if (!row || has_table.column_int64(0) == 0) return 0;
  FLEETMAP_ASSIGN_OR_RETURN(Statement read, db.prepare("SELECT version FROM schema_version"));
  FLEETMAP_ASSIGN_OR_RETURN(row, read.step());
  if (!row) return DataLoss("schema_version table is empty");
  return static_cast<int>(read.column_int64(0));
}

Status migrate_to_latest(SqliteDb& db) {
  FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(db));
  FLEETMAP_ASSIGN_OR_RETURN(const int current, schema_version(db));
  if (current == 0) {
    FLEETMAP_ASSIGN_OR_RETURN(Statement tables, db.prepare("SELECT count(*) FROM sqlite_master WHERE type = 'table' "
                                                           "AND name NOT LIKE 'sqlite\\_%' ESCAPE '\\'"));
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, tables.step());
    if (row && tables.column_int64(0) > 0) {
      return FailedPrecondition(db.path() + " is an SQLite database but not a fleetmap tile store (no schema_version)");
    }
    FLEETMAP_RETURN_IF_ERROR(
        db.exec("CREATE TABLE schema_version (version INTEGER NOT NULL);"
                "INSERT INTO schema_version (version) VALUES (0);"));
  }
  if (current > latest_schema_version()) {
    return FailedPrecondition(db.path() + " has schema version " + std::to_string(current) +
                              ", newer than this build understands (" + std::to_string(latest_schema_version()) +
                              "); upgrade fleetmap");
  }
  for (const Migration& m : tile_store_migrations()) {
    if (m.version <= current) continue;
    Status status = db.exec(m.sql);
    if (!status.ok())
      return status.with_context("schema migration " + std::to_string(m.version) + " (" + m.description + ")");
    FLEETMAP_ASSIGN_OR_RETURN(Statement bump, db.prepare("UPDATE schema_version SET version = ?1"));
    FLEETMAP_RETURN_IF_ERROR(bump.bind(1, static_cast<std::int64_t>(m.version)).run());
  }
  return txn.commit();
}

}  // namespace fleetmap::sqlite
