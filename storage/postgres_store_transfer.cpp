// The PostgreSQL StoreTransfer endpoint (storage/store_transfer.hpp): its own
// connection for full-row scans and exact imports, beside a PostgresTileStore
// for the reads TileStore already offers.
#include <limits>
#include <memory>
#include <string>
#include <utility>

#include "storage/internal/pg_connection.hpp"
#include "storage/internal/pg_rows.hpp"
#include "storage/internal/transfer_rules.hpp"
#include "storage/postgres_tile_store.hpp"
#include "storage/store_transfer.hpp"

namespace fleetmap {
namespace {

using pg::Params;
using pg::PgConnection;
using pg::Rows;
using pg::Transaction;

constexpr std::int64_t kBeforeAnyKey = std::numeric_limits<std::int64_t>::min();

std::int64_t capped(std::size_t limit) {
  return static_cast<std::int64_t>(std::min<std::size_t>(limit, std::numeric_limits<std::int64_t>::max()));
}

std::optional<std::string> optional_text(const Rows& r, int row, int col) {
  if (r.is_null(row, col)) return std::nullopt;
  return r.text(row, col);
}

// The store's version columns, then the review columns.
Result<VersionRecord> read_record(const Rows& r, int row) {
  VersionRecord out;
  FLEETMAP_ASSIGN_OR_RETURN(out.info, pg::read_version_row(r, row));
  out.reviewed_by = optional_text(r, row, 15);
  out.review_note = optional_text(r, row, 16);
  out.reviewed_unix_ms = r.optional_int64(row, 17);
  return out;
}

Params key_after(MapId map, std::optional<TileKey> after) {
  return std::move(Params()
                       .add(map)
                       .add(after ? std::int64_t{after->ix} : kBeforeAnyKey)
                       .add(after ? std::int64_t{after->iy} : kBeforeAnyKey));
}

class PostgresStoreTransfer final : public StoreTransfer {
 public:
  PostgresStoreTransfer(std::unique_ptr<TileStore> store, std::unique_ptr<PgConnection> db)
      : store_(std::move(store)), db_(std::move(db)) {}

  TileStore& store() override { return *store_; }
  const char* backend() const override { return "postgresql"; }

  Result<std::vector<VersionRecord>> scan_versions(MapId map, std::optional<VersionCursor> after,
                                                   std::size_t limit) override {
    Params p = key_after(map, after ? std::optional<TileKey>(after->key) : std::nullopt);
    p.add(after ? after->version : kBeforeAnyKey).add(capped(limit));
    FLEETMAP_ASSIGN_OR_RETURN(
        Rows r, db_->query("SELECT ix, iy, version, parent_version, author, source, state, created_unix_ms, message, "
                           "point_count, content_hash, blob_bytes, revision, rollback_of, evidence_json, reviewed_by, "
                           "review_note, reviewed_unix_ms FROM tile_versions WHERE map_id = $1 "
                           "AND (ix, iy, version) > ($2, $3, $4) ORDER BY ix, iy, version LIMIT $5",
                           p));
    std::vector<VersionRecord> out;
    out.reserve(static_cast<std::size_t>(r.size()));
    for (int i = 0; i < r.size(); ++i) {
      FLEETMAP_ASSIGN_OR_RETURN(VersionRecord record, read_record(r, i));
      out.push_back(std::move(record));
    }
    return out;
  }

  Result<std::vector<HeadRecord>> scan_heads(MapId map, std::optional<TileKey> after, std::size_t limit) override {
    FLEETMAP_ASSIGN_OR_RETURN(Rows r, db_->query("SELECT ix, iy, version FROM tile_heads WHERE map_id = $1 "
                                                 "AND (ix, iy) > ($2, $3) ORDER BY ix, iy LIMIT $4",
                                                 key_after(map, after).add(capped(limit))));
    std::vector<HeadRecord> out;
    for (int i = 0; i < r.size(); ++i) {
      out.push_back(
          {{static_cast<std::int32_t>(r.int64(i, 0)), static_cast<std::int32_t>(r.int64(i, 1))}, r.int64(i, 2)});
    }
    return out;
  }

  Result<std::vector<TileValidity>> scan_validity(MapId map, std::optional<TileKey> after, std::size_t limit) override {
    FLEETMAP_ASSIGN_OR_RETURN(Rows r, db_->query("SELECT ix, iy, score, flagged, evidence_json, updated_unix_ms "
                                                 "FROM tile_validity WHERE map_id = $1 AND (ix, iy) > ($2, $3) "
                                                 "ORDER BY ix, iy LIMIT $4",
                                                 key_after(map, after).add(capped(limit))));
    std::vector<TileValidity> out;
    for (int i = 0; i < r.size(); ++i) {
      TileValidity v;
      v.key = {static_cast<std::int32_t>(r.int64(i, 0)), static_cast<std::int32_t>(r.int64(i, 1))};
      v.score = r.float64(i, 2);
      v.flagged = r.boolean(i, 3);
      v.evidence_json = r.text(i, 4);
      v.updated_unix_ms = r.int64(i, 5);
      out.push_back(std::move(v));
    }
    return out;
  }

  Status prepare_destination() override { return db_->exec(transfer::kProgressTableSql); }

  Result<std::optional<std::string>> progress(const std::string& job, const std::string& stage) override {
    FLEETMAP_ASSIGN_OR_RETURN(Rows r, db_->query("SELECT cursor FROM migration_progress WHERE job = $1 AND stage = $2",
                                                 Params().add(job).add(stage)));
    if (r.empty()) return std::optional<std::string>();
    return std::optional<std::string>(r.text(0, 0));
  }

  Status clear_progress(const std::string& job) override {
    return db_->query("DELETE FROM migration_progress WHERE job = $1", Params().add(job)).status();
  }

  Result<MapInfo> import_map(const MapInfo& info) override {
    FLEETMAP_RETURN_IF_ERROR(validate_map_info(info));
    auto existing = store_->map_info(info.name);
    if (existing.ok()) {
      if (!transfer::same_map(*existing, info)) return transfer::different_row("map named '" + info.name + "'");
      return *existing;
    }
    if (existing.status().code() != StatusCode::kNotFound) return existing.status();
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    FLEETMAP_ASSIGN_OR_RETURN(Rows taken, db_->query("SELECT name FROM maps WHERE id = $1", Params().add(info.id)));
    if (!taken.empty()) {
      return transfer::different_row("map with id " + std::to_string(info.id) + " ('" + taken.text(0, 0) + "')");
    }
    Params p;
    p.add(info.id).add(info.name).add(info.frame).add(info.origin.lat_deg).add(info.origin.lon_deg);
    p.add(info.origin.alt_m).add(info.tile_size_m).add(info.quantization_m).add(info.created_unix_ms);
    p.add(info.description);
    FLEETMAP_RETURN_IF_ERROR(db_->query("INSERT INTO maps (id, name, frame, origin_lat_deg, origin_lon_deg, "
                                        "origin_alt_m, tile_size_m, quantization_m, created_unix_ms, description) "
                                        "OVERRIDING SYSTEM VALUE VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)",
                                        p)
                                 .status());
    FLEETMAP_RETURN_IF_ERROR(
        db_->query("INSERT INTO map_revisions (map_id, revision) VALUES ($1, 0)", Params().add(info.id)).status());
    FLEETMAP_RETURN_IF_ERROR(advance_identity(kAdvanceMaps));
    FLEETMAP_RETURN_IF_ERROR(txn.commit());
    return info;
  }

  Status import_versions(MapId map, const std::vector<VersionWithBlob>& versions, const ProgressMark& mark) override {
    for (const VersionWithBlob& v : versions) FLEETMAP_RETURN_IF_ERROR(transfer::check_version_blob(v));
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    // The map's write lock (storage/postgres_tile_store.hpp): no server's
    // commit interleaves with an imported batch.
    FLEETMAP_ASSIGN_OR_RETURN(
        Rows lock, db_->query("SELECT revision FROM map_revisions WHERE map_id = $1 FOR UPDATE", Params().add(map)));
    if (lock.empty()) return NotFound("map id " + std::to_string(map) + " does not exist in the destination");
    std::int64_t max_revision = 0;
    for (const VersionWithBlob& v : versions) {
      FLEETMAP_RETURN_IF_ERROR(insert_version(map, v));
      const TileVersionInfo& info = v.record.info;
      if (!info.revision) continue;
      max_revision = std::max(max_revision, *info.revision);
      // The head is the published version with the newest revision.
      FLEETMAP_RETURN_IF_ERROR(
          db_->query("INSERT INTO tile_heads (map_id, ix, iy, version) VALUES ($1, $2, $3, $4) "
                     "ON CONFLICT (map_id, ix, iy) DO UPDATE SET version = excluded.version "
                     "WHERE (SELECT t.revision FROM tile_versions t WHERE t.map_id = tile_heads.map_id "
                     "AND t.ix = tile_heads.ix AND t.iy = tile_heads.iy AND t.version = tile_heads.version) < $5",
                     Params().add(map).add(info.key.ix).add(info.key.iy).add(info.version).add(*info.revision))
              .status());
    }
    FLEETMAP_RETURN_IF_ERROR(raise_revision(map, max_revision));
    FLEETMAP_RETURN_IF_ERROR(write_progress(mark));
    return txn.commit();
  }

  Status import_validity(MapId map, const std::vector<TileValidity>& rows, const ProgressMark& mark) override {
    for (const TileValidity& v : rows) FLEETMAP_RETURN_IF_ERROR(validate_validity(v));
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    for (const TileValidity& v : rows) {
      Params p;
      p.add(map).add(v.key.ix).add(v.key.iy).add(v.score).add(v.flagged).add(v.evidence_json).add(v.updated_unix_ms);
      FLEETMAP_RETURN_IF_ERROR(
          db_->query("INSERT INTO tile_validity (map_id, ix, iy, score, flagged, evidence_json, updated_unix_ms) "
                     "VALUES ($1, $2, $3, $4, $5, $6, $7) ON CONFLICT (map_id, ix, iy) DO UPDATE SET "
                     "score = excluded.score, flagged = excluded.flagged, evidence_json = excluded.evidence_json, "
                     "updated_unix_ms = excluded.updated_unix_ms",
                     p)
              .status());
    }
    FLEETMAP_RETURN_IF_ERROR(write_progress(mark));
    return txn.commit();
  }

  Status import_reports(MapId map, const std::vector<MismatchReport>& reports, const ProgressMark& mark) override {
    for (const MismatchReport& r : reports) FLEETMAP_RETURN_IF_ERROR(validate_report(r));
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    for (const MismatchReport& r : reports) {
      Params p;
      p.add(r.id).add(map).add(r.report_uid).add(r.key.ix).add(r.key.iy).add(r.robot_id).add(r.observed_unix_ms);
      p.add(r.received_unix_ms).add(r.tile_version).add(static_cast<std::int64_t>(r.points_in_tile));
      p.add(r.inlier_ratio).add(r.unexplained_ratio).add(r.free_space_violation_ratio).add(r.pose_disagreement_m);
      p.add(r.pose_std_m).add(r.author).add(r.detail_json);
      FLEETMAP_ASSIGN_OR_RETURN(
          Rows ins,
          db_->query("INSERT INTO mismatch_reports (id, map_id, report_uid, ix, iy, robot_id, observed_unix_ms, "
                     "received_unix_ms, tile_version, points_in_tile, inlier_ratio, unexplained_ratio, "
                     "free_space_violation_ratio, pose_disagreement_m, pose_std_m, author, detail_json) "
                     "OVERRIDING SYSTEM VALUE VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, "
                     "$15, $16, $17) ON CONFLICT DO NOTHING",
                     p));
      if (ins.affected() == 1) {
        // The copied validity may predate some of these reports: the
        // destination's first server fuses them again (an idempotent rule).
        FLEETMAP_RETURN_IF_ERROR(pg::list_for_fusion(*db_, map, r.key));
        continue;
      }
      FLEETMAP_ASSIGN_OR_RETURN(Rows same, db_->query("SELECT 1 FROM mismatch_reports WHERE id = $1 AND map_id = $2 "
                                                      "AND report_uid = $3",
                                                      Params().add(r.id).add(map).add(r.report_uid)));
      if (same.empty()) {
        return transfer::different_row("mismatch report " + std::to_string(r.id) + " ('" + r.report_uid + "')");
      }
    }
    FLEETMAP_RETURN_IF_ERROR(advance_identity(kAdvanceReports));
    FLEETMAP_RETURN_IF_ERROR(write_progress(mark));
    return txn.commit();
  }

  Status import_tokens(const std::vector<ApiToken>& tokens, const ProgressMark& mark) override {
    for (const ApiToken& t : tokens) FLEETMAP_RETURN_IF_ERROR(validate_token(t));
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    for (const ApiToken& t : tokens) {
      Params p;
      p.add(t.id).add(t.name).add(to_string(t.role)).add(t.secret_sha256_hex).add(t.created_unix_ms);
      p.add(t.revoked_unix_ms);
      FLEETMAP_ASSIGN_OR_RETURN(
          Rows ins, db_->query("INSERT INTO api_tokens (id, name, role, secret_sha256_hex, created_unix_ms, "
                               "revoked_unix_ms) OVERRIDING SYSTEM VALUE VALUES ($1, $2, $3, $4, $5, $6) "
                               "ON CONFLICT DO NOTHING",
                               p));
      if (ins.affected() == 1) continue;
      FLEETMAP_ASSIGN_OR_RETURN(Rows same, db_->query("SELECT 1 FROM api_tokens WHERE id = $1 AND name = $2 "
                                                      "AND secret_sha256_hex = $3",
                                                      Params().add(t.id).add(t.name).add(t.secret_sha256_hex)));
      if (same.empty()) return transfer::different_row("API token " + std::to_string(t.id) + " ('" + t.name + "')");
    }
    FLEETMAP_RETURN_IF_ERROR(advance_identity(kAdvanceTokens));
    FLEETMAP_RETURN_IF_ERROR(write_progress(mark));
    return txn.commit();
  }

  Status import_revision(MapId map, std::int64_t revision, const ProgressMark& mark) override {
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    FLEETMAP_RETURN_IF_ERROR(raise_revision(map, revision));
    FLEETMAP_RETURN_IF_ERROR(write_progress(mark));
    return txn.commit();
  }

 private:
  Status insert_version(MapId map, const VersionWithBlob& v) {
    const TileVersionInfo& info = v.record.info;
    FLEETMAP_ASSIGN_OR_RETURN(Rows present,
                              db_->query("SELECT content_hash, state, revision FROM tile_versions "
                                         "WHERE map_id = $1 AND ix = $2 AND iy = $3 AND version = $4",
                                         Params().add(map).add(info.key.ix).add(info.key.iy).add(info.version)));
    if (!present.empty()) {
      return transfer::check_same_version(v.record, present.text(0, 0), present.text(0, 1),
                                          present.optional_int64(0, 2));
    }
    FLEETMAP_RETURN_IF_ERROR(db_->query("INSERT INTO tile_blobs (content_hash, bytes) VALUES ($1, $2) "
                                        "ON CONFLICT (content_hash) DO NOTHING",
                                        Params().add(info.content_hash).add_bytea(v.blob))
                                 .status());
    Params p;
    p.add(map).add(info.key.ix).add(info.key.iy).add(info.version).add(info.parent_version).add(info.author);
    p.add(to_string(info.source)).add(to_string(info.state)).add(info.created_unix_ms).add(info.message);
    p.add(static_cast<std::int64_t>(info.point_count)).add(info.content_hash);
    p.add(static_cast<std::int64_t>(info.blob_bytes)).add(info.revision).add(info.rollback_of).add(info.evidence_json);
    p.add(v.record.reviewed_by).add(v.record.review_note).add(v.record.reviewed_unix_ms);
    return db_
        ->query(
            "INSERT INTO tile_versions (map_id, ix, iy, version, parent_version, author, source, state, "
            "created_unix_ms, message, point_count, content_hash, blob_bytes, revision, rollback_of, "
            "evidence_json, blob_id, reviewed_by, review_note, reviewed_unix_ms) VALUES ($1, $2, $3, $4, "
            "$5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, "
            "(SELECT id FROM tile_blobs WHERE content_hash = $12), $17, $18, $19)",
            p)
        .status();
  }

  // Moves an identity sequence past the imported ids, so a server's next
  // insert never collides with one.
  Status advance_identity(const char* sql) { return db_->query(sql).status(); }
  static constexpr const char* kAdvanceMaps =
      "SELECT setval(pg_get_serial_sequence('maps', 'id'), (SELECT COALESCE(MAX(id), 0) + 1 FROM maps), false)";
  static constexpr const char* kAdvanceReports =
      "SELECT setval(pg_get_serial_sequence('mismatch_reports', 'id'), "
      "(SELECT COALESCE(MAX(id), 0) + 1 FROM mismatch_reports), false)";
  static constexpr const char* kAdvanceTokens =
      "SELECT setval(pg_get_serial_sequence('api_tokens', 'id'), (SELECT COALESCE(MAX(id), 0) + 1 FROM api_tokens), "
      "false)";

  Status raise_revision(MapId map, std::int64_t revision) {
    FLEETMAP_ASSIGN_OR_RETURN(Rows r, db_->query("UPDATE map_revisions SET revision = GREATEST(revision, $2) "
                                                 "WHERE map_id = $1",
                                                 Params().add(map).add(revision)));
    if (r.affected() != 1) return NotFound("map id " + std::to_string(map) + " does not exist in the destination");
    return Status::Ok();
  }

  Status write_progress(const ProgressMark& mark) {
    return db_
        ->query(
            "INSERT INTO migration_progress (job, stage, cursor) VALUES ($1, $2, $3) "
            "ON CONFLICT (job, stage) DO UPDATE SET cursor = excluded.cursor",
            Params().add(mark.job).add(mark.stage).add(mark.cursor))
        .status();
  }

  std::unique_ptr<TileStore> store_;
  std::unique_ptr<PgConnection> db_;
};

}  // namespace

Result<std::unique_ptr<StoreTransfer>> open_postgres_transfer(const PostgresStoreOptions& options) {
  PostgresStoreOptions store_options = options;
  store_options.max_connections = 2;
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<PostgresTileStore> store, PostgresTileStore::open(store_options));
  pg::ConnectOptions connect;
  connect.uri = options.uri;
  connect.schema = options.schema;
  connect.lock_timeout_ms = options.lock_timeout_ms;
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<PgConnection> db, PgConnection::connect(connect));
  return std::unique_ptr<StoreTransfer>(new PostgresStoreTransfer(std::move(store), std::move(db)));
}

}  // namespace fleetmap
