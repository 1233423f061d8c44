#include "storage/internal/pg_schema.hpp"

#include <string>

namespace fleetmap::pg {
namespace {

// Version 1: maps, append-only tile versions, heads and the revision counter.
// Column meanings match the SQLite schema; comments there.
constexpr const char* kSchemaV1 = R"sql(
CREATE TABLE maps (
  id              BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  name            TEXT             NOT NULL UNIQUE,
  frame           TEXT             NOT NULL,
  origin_lat_deg  DOUBLE PRECISION NOT NULL,
  origin_lon_deg  DOUBLE PRECISION NOT NULL,
  origin_alt_m    DOUBLE PRECISION NOT NULL,
  tile_size_m     DOUBLE PRECISION NOT NULL CHECK (tile_size_m > 0),
  quantization_m  DOUBLE PRECISION NOT NULL CHECK (quantization_m > 0),
  created_unix_ms BIGINT           NOT NULL,
  description     TEXT             NOT NULL DEFAULT ''
);

-- The map revision counter. Its row is also the map's write lock: every
-- transaction that changes a map's tiles takes it FOR UPDATE first, so the
-- revisions of one map become visible in order with no gaps, which is what
-- lets changes_since(R) never miss a publication.
CREATE TABLE map_revisions (
  map_id   BIGINT PRIMARY KEY REFERENCES maps (id),
  revision BIGINT NOT NULL CHECK (revision >= 0)
);

-- Blob bytes, deduplicated by content hash (a rollback copies no bytes).
-- STORAGE EXTERNAL: tile blobs are zstd-compressed already; TOAST's own
-- compression would only cost CPU.
CREATE TABLE tile_blobs (
  id           BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  content_hash TEXT  NOT NULL UNIQUE,
  bytes        BYTEA NOT NULL
);
ALTER TABLE tile_blobs ALTER COLUMN bytes SET STORAGE EXTERNAL;

CREATE TABLE tile_versions (
  map_id           BIGINT  NOT NULL REFERENCES maps (id),
  ix               INTEGER NOT NULL,
  iy               INTEGER NOT NULL,
  version          BIGINT  NOT NULL CHECK (version >= 1),
  parent_version   BIGINT,
  author           TEXT    NOT NULL,
  source           TEXT    NOT NULL CHECK (source IN ('survey', 'repair', 'manual')),
  state            TEXT    NOT NULL CHECK (state IN ('proposed', 'published', 'rejected')),
  created_unix_ms  BIGINT  NOT NULL,
  message          TEXT    NOT NULL,
  point_count      BIGINT  NOT NULL CHECK (point_count >= 0),
  content_hash     TEXT    NOT NULL,
  blob_bytes       BIGINT  NOT NULL CHECK (blob_bytes >= 0),
  revision         BIGINT,
  rollback_of      BIGINT,
  evidence_json    TEXT    NOT NULL,
  blob_id          BIGINT  NOT NULL REFERENCES tile_blobs (id),
  reviewed_by      TEXT,
  review_note      TEXT,
  reviewed_unix_ms BIGINT,
  PRIMARY KEY (map_id, ix, iy, version),
  CHECK ((state = 'published') = (revision IS NOT NULL))
);
CREATE UNIQUE INDEX tile_versions_by_revision ON tile_versions (map_id, revision) WHERE revision IS NOT NULL;
CREATE INDEX tile_versions_proposed ON tile_versions (map_id, ix, iy, version) WHERE state = 'proposed';

-- The published head per tile; its primary key is the index box queries use.
CREATE TABLE tile_heads (
  map_id  BIGINT  NOT NULL,
  ix      INTEGER NOT NULL,
  iy      INTEGER NOT NULL,
  version BIGINT  NOT NULL,
  PRIMARY KEY (map_id, ix, iy),
  FOREIGN KEY (map_id, ix, iy, version) REFERENCES tile_versions (map_id, ix, iy, version)
);
)sql";

// Version 2: validity beside the geometry, mismatch reports, API tokens.
constexpr const char* kSchemaV2 = R"sql(
CREATE TABLE tile_validity (
  map_id          BIGINT           NOT NULL REFERENCES maps (id),
  ix              INTEGER          NOT NULL,
  iy              INTEGER          NOT NULL,
  score           DOUBLE PRECISION NOT NULL CHECK (score >= 0.0 AND score <= 1.0),
  flagged         BOOLEAN          NOT NULL,
  evidence_json   TEXT             NOT NULL,
  updated_unix_ms BIGINT           NOT NULL,
  PRIMARY KEY (map_id, ix, iy)
);
CREATE INDEX tile_validity_flagged ON tile_validity (map_id, ix, iy) WHERE flagged;

CREATE TABLE mismatch_reports (
  id                         BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  map_id                     BIGINT           NOT NULL REFERENCES maps (id),
  report_uid                 TEXT             NOT NULL,
  ix                         INTEGER          NOT NULL,
  iy                         INTEGER          NOT NULL,
  robot_id                   TEXT             NOT NULL,
  observed_unix_ms           BIGINT           NOT NULL,
  received_unix_ms           BIGINT           NOT NULL,
  tile_version               BIGINT           NOT NULL,
  points_in_tile             BIGINT           NOT NULL,
  inlier_ratio               DOUBLE PRECISION NOT NULL,
  unexplained_ratio          DOUBLE PRECISION NOT NULL,
  free_space_violation_ratio DOUBLE PRECISION NOT NULL,
  pose_disagreement_m        DOUBLE PRECISION NOT NULL,
  pose_std_m                 DOUBLE PRECISION NOT NULL,
  author                     TEXT             NOT NULL,
  detail_json                TEXT             NOT NULL,
  UNIQUE (map_id, report_uid)
);
CREATE INDEX mismatch_reports_by_tile ON mismatch_reports (map_id, ix, iy, id);

CREATE TABLE api_tokens (
  id                BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  name              TEXT   NOT NULL UNIQUE,
  role              TEXT   NOT NULL CHECK (role IN ('reader', 'robot', 'operator', 'admin')),
  secret_sha256_hex TEXT   NOT NULL UNIQUE,
  created_unix_ms   BIGINT NOT NULL,
  revoked_unix_ms   BIGINT
);
)sql";

// Version 3: the fusion backlog; comments in the SQLite schema.
constexpr const char* kSchemaV3 = R"sql(
CREATE TABLE tile_fusion_backlog (
  map_id     BIGINT  NOT NULL REFERENCES maps (id),
  ix         INTEGER NOT NULL,
  iy         INTEGER NOT NULL,
  generation BIGINT  NOT NULL CHECK (generation >= 1),
  PRIMARY KEY (map_id, ix, iy)
);
INSERT INTO tile_fusion_backlog (map_id, ix, iy, generation)
  SELECT DISTINCT map_id, ix, iy, 1 FROM mismatch_reports;
)sql";

// Any constant fits; it only has to be the same in every fleetmap server.
constexpr std::int64_t kMigrationLockKey = 0x666c6565746d6170;  // "fleetmap"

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

Result<int> schema_version(PgConnection& conn) {
  FLEETMAP_ASSIGN_OR_RETURN(Rows has, conn.query("SELECT to_regclass('schema_version') IS NOT NULL"));
  if (!has.boolean(0, 0)) return 0;
  FLEETMAP_ASSIGN_OR_RETURN(Rows v, conn.query("SELECT version::int8 FROM schema_version"));
  if (v.empty()) return DataLoss("postgresql: schema_version table is empty");
  return static_cast<int>(v.int64(0, 0));
}

Status migrate_to_latest(PgConnection& conn, const std::string& schema) {
  FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(conn));
  FLEETMAP_RETURN_IF_ERROR(conn.query("SELECT pg_advisory_xact_lock($1)", Params().add(kMigrationLockKey)).status());
  if (!schema.empty()) {
    // CREATE SCHEMA takes no parameters: format() quotes the identifier.
    FLEETMAP_ASSIGN_OR_RETURN(Rows exists,
                              conn.query("SELECT count(*) FROM pg_namespace WHERE nspname = $1", Params().add(schema)));
    if (exists.int64(0, 0) == 0) {
      FLEETMAP_ASSIGN_OR_RETURN(Rows ddl,
                                conn.query("SELECT format('CREATE SCHEMA %I', $1::text)", Params().add(schema)));
      const std::string create = ddl.text(0, 0);
      FLEETMAP_RETURN_IF_ERROR(conn.exec(create.c_str()));
    }
  }
  FLEETMAP_ASSIGN_OR_RETURN(const int current, schema_version(conn));
  if (current == 0) {
    FLEETMAP_ASSIGN_OR_RETURN(Rows tables,
                              conn.query("SELECT count(*) FROM pg_tables WHERE schemaname = current_schema()"));
    if (tables.int64(0, 0) > 0) {
      return FailedPrecondition("postgresql: schema " + (schema.empty() ? std::string("(default)") : schema) +
                                " holds tables but is not a fleetmap tile store (no schema_version)");
    }
    FLEETMAP_RETURN_IF_ERROR(
        conn.exec("CREATE TABLE schema_version (version INTEGER NOT NULL);"
                  "INSERT INTO schema_version (version) VALUES (0)"));
  }
  if (current > latest_schema_version()) {
    return FailedPrecondition("postgresql: the store has schema version " + std::to_string(current) +
                              ", newer than this build understands (" + std::to_string(latest_schema_version()) +
                              "); upgrade fleetmap");
  }
  for (const Migration& m : tile_store_migrations()) {
    if (m.version <= current) continue;
    Status status = conn.exec(m.sql);
    if (!status.ok()) {
      return status.with_context("schema migration " + std::to_string(m.version) + " (" + m.description + ")");
    }
    FLEETMAP_RETURN_IF_ERROR(
        conn.query("UPDATE schema_version SET version = $1", Params().add(std::int64_t{m.version})).status());
  }
  return txn.commit();
}

}  // namespace fleetmap::pg
