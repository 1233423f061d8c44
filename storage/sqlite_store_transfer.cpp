// The SQLite StoreTransfer endpoint (storage/store_transfer.hpp): its own
// connection to the store's file for full-row scans and exact imports, beside
// a SqliteTileStore for the reads TileStore already offers.
#include <limits>
#include <memory>
#include <string>
#include <utility>

#include "storage/internal/sqlite_db.hpp"
#include "storage/internal/sqlite_rows.hpp"
#include "storage/internal/transfer_rules.hpp"
#include "storage/sqlite_tile_store.hpp"
#include "storage/store_transfer.hpp"

namespace fleetmap {
namespace {

using sqlite::SqliteDb;
using sqlite::Statement;
using sqlite::Transaction;

constexpr std::int64_t kBeforeAnyKey = std::numeric_limits<std::int64_t>::min();

std::int64_t capped(std::size_t limit) {
  return static_cast<std::int64_t>(std::min<std::size_t>(limit, std::numeric_limits<std::int64_t>::max()));
}

std::optional<std::string> optional_text(const Statement& s, int col) {
  if (s.column_is_null(col)) return std::nullopt;
  return s.column_text(col);
}

Statement& bind_optional_text(Statement& s, int index, const std::optional<std::string>& text) {
  return text ? s.bind(index, *text) : s.bind_null(index);
}

// The store's version columns, then the review columns.
Result<VersionRecord> read_record(const Statement& s) {
  VersionRecord r;
  FLEETMAP_ASSIGN_OR_RETURN(r.info, sqlite::read_version_row(s));
  r.reviewed_by = optional_text(s, 15);
  r.review_note = optional_text(s, 16);
  r.reviewed_unix_ms = s.column_optional_int64(17);
  return r;
}

class SqliteStoreTransfer final : public StoreTransfer {
 public:
  SqliteStoreTransfer(std::unique_ptr<TileStore> store, std::unique_ptr<SqliteDb> db)
      : store_(std::move(store)), db_(std::move(db)) {}

  TileStore& store() override { return *store_; }
  const char* backend() const override { return "sqlite"; }

  Result<std::vector<VersionRecord>> scan_versions(MapId map, std::optional<VersionCursor> after,
                                                   std::size_t limit) override {
    FLEETMAP_ASSIGN_OR_RETURN(
        Statement s,
        db_->prepare("SELECT ix, iy, version, parent_version, author, source, state, created_unix_ms, message, "
                     "point_count, content_hash, blob_bytes, revision, rollback_of, evidence_json, reviewed_by, "
                     "review_note, reviewed_unix_ms FROM tile_versions WHERE map_id = ?1 "
                     "AND (ix, iy, version) > (?2, ?3, ?4) ORDER BY ix, iy, version LIMIT ?5"));
    s.bind(1, map);
    s.bind(2, after ? std::int64_t{after->key.ix} : kBeforeAnyKey);
    s.bind(3, after ? std::int64_t{after->key.iy} : kBeforeAnyKey);
    s.bind(4, after ? after->version : kBeforeAnyKey);
    s.bind(5, capped(limit));
    std::vector<VersionRecord> out;
    while (true) {
      FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
      if (!row) break;
      FLEETMAP_ASSIGN_OR_RETURN(VersionRecord record, read_record(s));
      out.push_back(std::move(record));
    }
    return out;
  }

  Result<std::vector<HeadRecord>> scan_heads(MapId map, std::optional<TileKey> after, std::size_t limit) override {
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db_->prepare("SELECT ix, iy, version FROM tile_heads WHERE map_id = ?1 "
                                                        "AND (ix, iy) > (?2, ?3) ORDER BY ix, iy LIMIT ?4"));
    s.bind(1, map).bind(2, after ? std::int64_t{after->ix} : kBeforeAnyKey);
    s.bind(3, after ? std::int64_t{after->iy} : kBeforeAnyKey).bind(4, capped(limit));
    std::vector<HeadRecord> out;
    while (true) {
      FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
      if (!row) break;
      out.push_back({{static_cast<std::int32_t>(s.column_int64(0)), static_cast<std::int32_t>(s.column_int64(1))},
                     s.column_int64(2)});
    }
    return out;
  }

  Result<std::vector<TileValidity>> scan_validity(MapId map, std::optional<TileKey> after, std::size_t limit) override {
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db_->prepare("SELECT ix, iy, score, flagged, evidence_json, updated_unix_ms "
                                                        "FROM tile_validity WHERE map_id = ?1 AND (ix, iy) > (?2, ?3) "
                                                        "ORDER BY ix, iy LIMIT ?4"));
    s.bind(1, map).bind(2, after ? std::int64_t{after->ix} : kBeforeAnyKey);
    s.bind(3, after ? std::int64_t{after->iy} : kBeforeAnyKey).bind(4, capped(limit));
    std::vector<TileValidity> out;
    while (true) {
      FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
      if (!row) break;
      TileValidity v;
      v.key = {static_cast<std::int32_t>(s.column_int64(0)), static_cast<std::int32_t>(s.column_int64(1))};
      v.score = s.column_double(2);
      v.flagged = s.column_int64(3) != 0;
      v.evidence_json = s.column_text(4);
      v.updated_unix_ms = s.column_int64(5);
      out.push_back(std::move(v));
    }
    return out;
  }

  Status prepare_destination() override { return db_->exec(transfer::kProgressTableSql); }

  Result<std::optional<std::string>> progress(const std::string& job, const std::string& stage) override {
    FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                              db_->prepare("SELECT cursor FROM migration_progress WHERE job = ?1 AND stage = ?2"));
    s.bind(1, job).bind(2, stage);
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) return std::optional<std::string>();
    return std::optional<std::string>(s.column_text(0));
  }

  Status clear_progress(const std::string& job) override {
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db_->prepare("DELETE FROM migration_progress WHERE job = ?1"));
    return s.bind(1, job).run();
  }

  Result<MapInfo> import_map(const MapInfo& info) override {
    FLEETMAP_RETURN_IF_ERROR(validate_map_info(info));
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    auto existing = store_->map_info(info.name);
    if (existing.ok()) {
      if (!transfer::same_map(*existing, info)) return transfer::different_row("map named '" + info.name + "'");
      return *existing;
    }
    if (existing.status().code() != StatusCode::kNotFound) return existing.status();
    {
      FLEETMAP_ASSIGN_OR_RETURN(Statement s, db_->prepare("SELECT name FROM maps WHERE id = ?1"));
      s.bind(1, info.id);
      FLEETMAP_ASSIGN_OR_RETURN(const bool taken, s.step());
      if (taken)
        return transfer::different_row("map with id " + std::to_string(info.id) + " ('" + s.column_text(0) + "')");
    }
    {
      FLEETMAP_ASSIGN_OR_RETURN(
          Statement s,
          db_->prepare(
              "INSERT INTO maps (id, name, frame, origin_lat_deg, origin_lon_deg, origin_alt_m, tile_size_m, "
              "quantization_m, created_unix_ms, description) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)"));
      s.bind(1, info.id).bind(2, info.name).bind(3, info.frame).bind(4, info.origin.lat_deg);
      s.bind(5, info.origin.lon_deg).bind(6, info.origin.alt_m).bind(7, info.tile_size_m);
      s.bind(8, info.quantization_m).bind(9, info.created_unix_ms).bind(10, info.description);
      FLEETMAP_RETURN_IF_ERROR(s.run());
    }
    {
      FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                                db_->prepare("INSERT INTO map_revisions (map_id, revision) VALUES (?1, 0)"));
      FLEETMAP_RETURN_IF_ERROR(s.bind(1, info.id).run());
    }
    FLEETMAP_RETURN_IF_ERROR(txn.commit());
    return info;
  }

  Status import_versions(MapId map, const std::vector<VersionWithBlob>& versions, const ProgressMark& mark) override {
    for (const VersionWithBlob& v : versions) FLEETMAP_RETURN_IF_ERROR(transfer::check_version_blob(v));
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    std::int64_t max_revision = 0;
    for (const VersionWithBlob& v : versions) {
      FLEETMAP_ASSIGN_OR_RETURN(const bool inserted, insert_version(map, v));
      (void)inserted;
      const TileVersionInfo& info = v.record.info;
      if (!info.revision) continue;
      max_revision = std::max(max_revision, *info.revision);
      // The head is the published version with the newest revision.
      FLEETMAP_ASSIGN_OR_RETURN(
          Statement s,
          db_->prepare("INSERT INTO tile_heads (map_id, ix, iy, version) VALUES (?1, ?2, ?3, ?4) "
                       "ON CONFLICT (map_id, ix, iy) DO UPDATE SET version = excluded.version "
                       "WHERE (SELECT t.revision FROM tile_versions t WHERE t.map_id = tile_heads.map_id "
                       "AND t.ix = tile_heads.ix AND t.iy = tile_heads.iy AND t.version = tile_heads.version) < ?5"));
      s.bind(1, map).bind(2, std::int64_t{info.key.ix}).bind(3, std::int64_t{info.key.iy}).bind(4, info.version);
      FLEETMAP_RETURN_IF_ERROR(s.bind(5, *info.revision).run());
    }
    FLEETMAP_RETURN_IF_ERROR(raise_revision(map, max_revision));
    FLEETMAP_RETURN_IF_ERROR(write_progress(mark));
    return txn.commit();
  }

  Status import_validity(MapId map, const std::vector<TileValidity>& rows, const ProgressMark& mark) override {
    for (const TileValidity& v : rows) FLEETMAP_RETURN_IF_ERROR(validate_validity(v));
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    for (const TileValidity& v : rows) {
      FLEETMAP_ASSIGN_OR_RETURN(
          Statement s,
          db_->prepare("INSERT INTO tile_validity (map_id, ix, iy, score, flagged, evidence_json, updated_unix_ms) "
                       "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7) ON CONFLICT (map_id, ix, iy) DO UPDATE SET "
                       "score = excluded.score, flagged = excluded.flagged, evidence_json = excluded.evidence_json, "
                       "updated_unix_ms = excluded.updated_unix_ms"));
      s.bind(1, map).bind(2, std::int64_t{v.key.ix}).bind(3, std::int64_t{v.key.iy}).bind(4, v.score);
      s.bind(5, std::int64_t{v.flagged ? 1 : 0}).bind(6, v.evidence_json).bind(7, v.updated_unix_ms);
      FLEETMAP_RETURN_IF_ERROR(s.run());
    }
    FLEETMAP_RETURN_IF_ERROR(write_progress(mark));
    return txn.commit();
  }

  Status import_reports(MapId map, const std::vector<MismatchReport>& reports, const ProgressMark& mark) override {
    for (const MismatchReport& r : reports) FLEETMAP_RETURN_IF_ERROR(validate_report(r));
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    for (const MismatchReport& r : reports) {
      {
        FLEETMAP_ASSIGN_OR_RETURN(
            Statement s,
            db_->prepare("INSERT INTO mismatch_reports (id, map_id, report_uid, ix, iy, robot_id, observed_unix_ms, "
                         "received_unix_ms, tile_version, points_in_tile, inlier_ratio, unexplained_ratio, "
                         "free_space_violation_ratio, pose_disagreement_m, pose_std_m, author, detail_json) "
                         "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17) "
                         "ON CONFLICT DO NOTHING"));
        s.bind(1, r.id).bind(2, map).bind(3, r.report_uid).bind(4, std::int64_t{r.key.ix});
        s.bind(5, std::int64_t{r.key.iy}).bind(6, r.robot_id).bind(7, r.observed_unix_ms);
        s.bind(8, r.received_unix_ms).bind(9, r.tile_version).bind(10, static_cast<std::int64_t>(r.points_in_tile));
        s.bind(11, r.inlier_ratio).bind(12, r.unexplained_ratio).bind(13, r.free_space_violation_ratio);
        s.bind(14, r.pose_disagreement_m).bind(15, r.pose_std_m).bind(16, r.author).bind(17, r.detail_json);
        FLEETMAP_RETURN_IF_ERROR(s.run());
      }
      if (db_->changes() == 1) {
        // The copied validity may predate some of these reports: the
        // destination's first server fuses them again (an idempotent rule).
        FLEETMAP_RETURN_IF_ERROR(sqlite::list_for_fusion(*db_, map, r.key));
        continue;
      }
      FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                                db_->prepare("SELECT 1 FROM mismatch_reports WHERE id = ?1 AND map_id = ?2 "
                                             "AND report_uid = ?3"));
      s.bind(1, r.id).bind(2, map).bind(3, r.report_uid);
      FLEETMAP_ASSIGN_OR_RETURN(const bool same, s.step());
      if (!same)
        return transfer::different_row("mismatch report " + std::to_string(r.id) + " ('" + r.report_uid + "')");
    }
    FLEETMAP_RETURN_IF_ERROR(write_progress(mark));
    return txn.commit();
  }

  Status import_tokens(const std::vector<ApiToken>& tokens, const ProgressMark& mark) override {
    for (const ApiToken& t : tokens) FLEETMAP_RETURN_IF_ERROR(validate_token(t));
    FLEETMAP_ASSIGN_OR_RETURN(Transaction txn, Transaction::begin(*db_));
    for (const ApiToken& t : tokens) {
      {
        FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                                  db_->prepare("INSERT INTO api_tokens (id, name, role, secret_sha256_hex, "
                                               "created_unix_ms, revoked_unix_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6) "
                                               "ON CONFLICT DO NOTHING"));
        s.bind(1, t.id).bind(2, t.name).bind(3, to_string(t.role)).bind(4, t.secret_sha256_hex);
        FLEETMAP_RETURN_IF_ERROR(s.bind(5, t.created_unix_ms).bind(6, t.revoked_unix_ms).run());
      }
      if (db_->changes() == 1) continue;
      FLEETMAP_ASSIGN_OR_RETURN(Statement s, db_->prepare("SELECT 1 FROM api_tokens WHERE id = ?1 AND name = ?2 "
                                                          "AND secret_sha256_hex = ?3"));
      s.bind(1, t.id).bind(2, t.name).bind(3, t.secret_sha256_hex);
      FLEETMAP_ASSIGN_OR_RETURN(const bool same, s.step());
      if (!same) return transfer::different_row("API token " + std::to_string(t.id) + " ('" + t.name + "')");
    }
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
  // True if inserted, false if the same row was already there.
  Result<bool> insert_version(MapId map, const VersionWithBlob& v) {
    const TileVersionInfo& info = v.record.info;
    {
      FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                                db_->prepare("SELECT content_hash, state, revision FROM tile_versions "
                                             "WHERE map_id = ?1 AND ix = ?2 AND iy = ?3 AND version = ?4"));
      s.bind(1, map).bind(2, std::int64_t{info.key.ix}).bind(3, std::int64_t{info.key.iy}).bind(4, info.version);
      FLEETMAP_ASSIGN_OR_RETURN(const bool present, s.step());
      if (present) {
        FLEETMAP_RETURN_IF_ERROR(
            transfer::check_same_version(v.record, s.column_text(0), s.column_text(1), s.column_optional_int64(2)));
        return false;
      }
    }
    {
      FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                                db_->prepare("INSERT INTO tile_blobs (content_hash, bytes) VALUES (?1, ?2) "
                                             "ON CONFLICT (content_hash) DO NOTHING"));
      FLEETMAP_RETURN_IF_ERROR(s.bind(1, info.content_hash).bind_blob(2, v.blob).run());
    }
    FLEETMAP_ASSIGN_OR_RETURN(
        Statement s,
        db_->prepare("INSERT INTO tile_versions (map_id, ix, iy, version, parent_version, author, source, state, "
                     "created_unix_ms, message, point_count, content_hash, blob_bytes, revision, rollback_of, "
                     "evidence_json, blob_id, reviewed_by, review_note, reviewed_unix_ms) VALUES (?1, ?2, ?3, ?4, ?5, "
                     "?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, "
                     "(SELECT id FROM tile_blobs WHERE content_hash = ?12), ?17, ?18, ?19)"));
    s.bind(1, map).bind(2, std::int64_t{info.key.ix}).bind(3, std::int64_t{info.key.iy}).bind(4, info.version);
    s.bind(5, info.parent_version).bind(6, info.author).bind(7, to_string(info.source));
    s.bind(8, to_string(info.state)).bind(9, info.created_unix_ms).bind(10, info.message);
    s.bind(11, static_cast<std::int64_t>(info.point_count)).bind(12, info.content_hash);
    s.bind(13, static_cast<std::int64_t>(info.blob_bytes)).bind(14, info.revision).bind(15, info.rollback_of);
    s.bind(16, info.evidence_json);
    bind_optional_text(s, 17, v.record.reviewed_by);
    bind_optional_text(s, 18, v.record.review_note);
    s.bind(19, v.record.reviewed_unix_ms);
    FLEETMAP_RETURN_IF_ERROR(s.run());
    return true;
  }

  Status raise_revision(MapId map, std::int64_t revision) {
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db_->prepare("UPDATE map_revisions SET revision = max(revision, ?2) "
                                                        "WHERE map_id = ?1"));
    FLEETMAP_RETURN_IF_ERROR(s.bind(1, map).bind(2, revision).run());
    if (db_->changes() != 1) return NotFound("map id " + std::to_string(map) + " does not exist in the destination");
    return Status::Ok();
  }

  Status write_progress(const ProgressMark& mark) {
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db_->prepare("INSERT INTO migration_progress (job, stage, cursor) "
                                                        "VALUES (?1, ?2, ?3) ON CONFLICT (job, stage) "
                                                        "DO UPDATE SET cursor = excluded.cursor"));
    return s.bind(1, mark.job).bind(2, mark.stage).bind(3, mark.cursor).run();
  }

  std::unique_ptr<TileStore> store_;
  std::unique_ptr<SqliteDb> db_;
};

}  // namespace

Result<std::unique_ptr<StoreTransfer>> open_sqlite_transfer(const std::string& path) {
  SqliteStoreOptions options;
  options.path = path;
  options.read_connections = 2;
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<SqliteTileStore> store, SqliteTileStore::open(options));
  sqlite::OpenOptions open;
  open.create = false;
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<SqliteDb> db, SqliteDb::open(path, open));
  // Each imported batch and its progress marker must survive a kill together.
  FLEETMAP_RETURN_IF_ERROR(db->exec("PRAGMA synchronous = FULL"));
  return std::unique_ptr<StoreTransfer>(new SqliteStoreTransfer(std::move(store), std::move(db)));
}

}  // namespace fleetmap
