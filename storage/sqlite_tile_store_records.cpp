// SqliteTileStore's records beside the tiles (storage/tile_store.hpp): tile
// validity, mismatch reports, the fusion backlog and API tokens.
#include <algorithm>
#include <limits>

#include "storage/internal/sqlite_store_impl.hpp"
#include "storage/sqlite_tile_store.hpp"
#include "storage/store_validation.hpp"

namespace fleetmap {

using sqlite::collect_versions;
using sqlite::kVersionColumnCount;
using sqlite::load_version;
using sqlite::read_version_row;
using sqlite::require_map;
using sqlite::SqliteDb;
using sqlite::Statement;
using sqlite::Transaction;

// --- validity ---

namespace {

TileValidity read_validity_row(const Statement& s) {
  TileValidity v;
  v.key = {static_cast<std::int32_t>(s.column_int64(0)), static_cast<std::int32_t>(s.column_int64(1))};
  v.score = s.column_double(2);
  v.flagged = s.column_int64(3) != 0;
  v.evidence_json = s.column_text(4);
  v.updated_unix_ms = s.column_int64(5);
  return v;
}

}  // namespace

Status SqliteTileStore::put_validity(MapId map, const TileValidity& validity) {
  FLEETMAP_RETURN_IF_ERROR(validate_validity(validity));
  auto done = impl_->write<bool>([&](SqliteDb& db) -> Result<bool> {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    FLEETMAP_ASSIGN_OR_RETURN(
        Statement s, db.prepare("INSERT INTO tile_validity (map_id, ix, iy, score, flagged, evidence_json, "
                                "updated_unix_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7) ON CONFLICT (map_id, ix, iy) "
                                "DO UPDATE SET score = excluded.score, flagged = excluded.flagged, "
                                "evidence_json = excluded.evidence_json, updated_unix_ms = excluded.updated_unix_ms"));
    s.bind(1, map).bind(2, std::int64_t{validity.key.ix}).bind(3, std::int64_t{validity.key.iy});
    s.bind(4, validity.score).bind(5, std::int64_t{validity.flagged ? 1 : 0}).bind(6, validity.evidence_json);
    s.bind(7, validity.updated_unix_ms != 0 ? validity.updated_unix_ms : now_unix_ms());
    FLEETMAP_RETURN_IF_ERROR(s.run());
    return true;
  });
  return done.status();
}

Result<TileValidity> SqliteTileStore::validity(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT ix, iy, score, flagged, evidence_json, updated_unix_ms "
                                                    "FROM tile_validity WHERE map_id = ?1 AND ix = ?2 AND iy = ?3"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy});
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has never been scored");
  }
  return read_validity_row(s);
}

Result<std::vector<TileValidity>> SqliteTileStore::list_validity(MapId map, bool flagged_only) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT ix, iy, score, flagged, evidence_json, updated_unix_ms "
                                                    "FROM tile_validity WHERE map_id = ?1 AND (?2 = 0 OR flagged = 1) "
                                                    "ORDER BY ix, iy"));
  s.bind(1, map).bind(2, std::int64_t{flagged_only ? 1 : 0});
  std::vector<TileValidity> out;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    out.push_back(read_validity_row(s));
  }
  return out;
}

// --- mismatch reports ---

namespace {

#define FLEETMAP_REPORT_COLUMNS                                                                            \
  " id, report_uid, ix, iy, robot_id, observed_unix_ms, received_unix_ms, tile_version, points_in_tile,"   \
  " inlier_ratio, unexplained_ratio, free_space_violation_ratio, pose_disagreement_m, pose_std_m, author," \
  " detail_json "

MismatchReport read_report_row(const Statement& s) {
  MismatchReport r;
  r.id = s.column_int64(0);
  r.report_uid = s.column_text(1);
  r.key = {static_cast<std::int32_t>(s.column_int64(2)), static_cast<std::int32_t>(s.column_int64(3))};
  r.robot_id = s.column_text(4);
  r.observed_unix_ms = s.column_int64(5);
  r.received_unix_ms = s.column_int64(6);
  r.tile_version = s.column_int64(7);
  r.points_in_tile = static_cast<std::uint64_t>(s.column_int64(8));
  r.inlier_ratio = s.column_double(9);
  r.unexplained_ratio = s.column_double(10);
  r.free_space_violation_ratio = s.column_double(11);
  r.pose_disagreement_m = s.column_double(12);
  r.pose_std_m = s.column_double(13);
  r.author = s.column_text(14);
  r.detail_json = s.column_text(15);
  return r;
}

}  // namespace

Result<MismatchReport> SqliteTileStore::add_report(MapId map, const MismatchReport& report) {
  FLEETMAP_RETURN_IF_ERROR(validate_report(report));
  return impl_->write<MismatchReport>([&](SqliteDb& db) -> Result<MismatchReport> {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    MismatchReport stored = report;
    stored.received_unix_ms = now_unix_ms();
    {
      FLEETMAP_ASSIGN_OR_RETURN(
          Statement s,
          db.prepare("INSERT INTO mismatch_reports (map_id, report_uid, ix, iy, robot_id, observed_unix_ms, "
                     "received_unix_ms, tile_version, points_in_tile, inlier_ratio, unexplained_ratio, "
                     "free_space_violation_ratio, pose_disagreement_m, pose_std_m, author, detail_json) "
                     "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16) "
                     "ON CONFLICT (map_id, report_uid) DO NOTHING"));
      s.bind(1, map)
          .bind(2, stored.report_uid)
          .bind(3, std::int64_t{stored.key.ix})
          .bind(4, std::int64_t{stored.key.iy});
      s.bind(5, stored.robot_id).bind(6, stored.observed_unix_ms).bind(7, stored.received_unix_ms);
      s.bind(8, stored.tile_version).bind(9, static_cast<std::int64_t>(stored.points_in_tile));
      s.bind(10, stored.inlier_ratio).bind(11, stored.unexplained_ratio).bind(12, stored.free_space_violation_ratio);
      s.bind(13, stored.pose_disagreement_m).bind(14, stored.pose_std_m).bind(15, stored.author);
      s.bind(16, stored.detail_json);
      FLEETMAP_RETURN_IF_ERROR(s.run());
    }
    if (db.changes() == 1) {
      stored.id = db.last_insert_rowid();
      FLEETMAP_RETURN_IF_ERROR(sqlite::list_for_fusion(db, map, stored.key));
      return stored;
    }
    // A retry of a report already stored: hand back the stored one.
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT" FLEETMAP_REPORT_COLUMNS "FROM mismatch_reports "
                                                      "WHERE map_id = ?1 AND report_uid = ?2"));
    s.bind(1, map).bind(2, report.report_uid);
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) return Internal("mismatch report neither inserted nor found");
    return read_report_row(s);
  });
}

Result<std::vector<MismatchReport>> SqliteTileStore::list_reports(MapId map, std::int64_t after_id,
                                                                  std::optional<TileKey> key, std::size_t limit) {
  if (key) FLEETMAP_RETURN_IF_ERROR(validate_key(*key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  SqliteDb& db = lease.db();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  const auto capped = static_cast<std::int64_t>(std::min<std::size_t>(limit, std::numeric_limits<std::int64_t>::max()));
  auto prepared = key ? db.prepare("SELECT" FLEETMAP_REPORT_COLUMNS
                                   "FROM mismatch_reports WHERE map_id = ?1 "
                                   "AND ix = ?4 AND iy = ?5 AND id > ?2 ORDER BY id LIMIT ?3")
                      : db.prepare("SELECT" FLEETMAP_REPORT_COLUMNS
                                   "FROM mismatch_reports WHERE map_id = ?1 "
                                   "AND id > ?2 ORDER BY id LIMIT ?3");
  if (!prepared.ok()) return prepared.status();
  Statement& s = *prepared;
  s.bind(1, map).bind(2, after_id).bind(3, capped);
  if (key) s.bind(4, std::int64_t{key->ix}).bind(5, std::int64_t{key->iy});
  std::vector<MismatchReport> out;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    out.push_back(read_report_row(s));
  }
  return out;
}

// --- fusion backlog ---

Result<std::int64_t> SqliteTileStore::fusion_backlog_generation(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, lease.db().prepare("SELECT generation FROM tile_fusion_backlog "
                                                            "WHERE map_id = ?1 AND ix = ?2 AND iy = ?3"));
  s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy});
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  return row ? s.column_int64(0) : std::int64_t{0};
}

Result<std::vector<TileKey>> SqliteTileStore::list_fusion_backlog(MapId map, std::optional<TileKey> after,
                                                                  std::size_t limit) {
  constexpr std::int64_t kBeforeAnyKey = std::numeric_limits<std::int64_t>::min();
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, lease.db().prepare("SELECT ix, iy FROM tile_fusion_backlog WHERE map_id = ?1 "
                                                            "AND (ix, iy) > (?2, ?3) ORDER BY ix, iy LIMIT ?4"));
  s.bind(1, map).bind(2, after ? std::int64_t{after->ix} : kBeforeAnyKey);
  s.bind(3, after ? std::int64_t{after->iy} : kBeforeAnyKey);
  s.bind(4, static_cast<std::int64_t>(std::min<std::size_t>(limit, std::numeric_limits<std::int64_t>::max())));
  std::vector<TileKey> out;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    out.push_back({static_cast<std::int32_t>(s.column_int64(0)), static_cast<std::int32_t>(s.column_int64(1))});
  }
  return out;
}

Status SqliteTileStore::clear_fusion_backlog(MapId map, TileKey key, std::int64_t generation) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  auto done = impl_->write<bool>([&](SqliteDb& db) -> Result<bool> {
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("DELETE FROM tile_fusion_backlog WHERE map_id = ?1 "
                                                      "AND ix = ?2 AND iy = ?3 AND generation = ?4"));
    FLEETMAP_RETURN_IF_ERROR(
        s.bind(1, map).bind(2, std::int64_t{key.ix}).bind(3, std::int64_t{key.iy}).bind(4, generation).run());
    return true;
  });
  return done.status();
}

// --- tokens ---

namespace {

#define FLEETMAP_TOKEN_COLUMNS " id, name, role, secret_sha256_hex, created_unix_ms, revoked_unix_ms "

Result<ApiToken> read_token_row(const Statement& s) {
  ApiToken t;
  t.id = s.column_int64(0);
  t.name = s.column_text(1);
  const auto role = parse_role(s.column_text(2));
  if (!role) return DataLoss("stored token '" + t.name + "' has an unknown role");
  t.role = *role;
  t.secret_sha256_hex = s.column_text(3);
  t.created_unix_ms = s.column_int64(4);
  t.revoked_unix_ms = s.column_optional_int64(5);
  return t;
}

}  // namespace

Result<ApiToken> SqliteTileStore::add_token(const ApiToken& token) {
  FLEETMAP_RETURN_IF_ERROR(validate_token(token));
  return impl_->write<ApiToken>([&](SqliteDb& db) -> Result<ApiToken> {
    {
      FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT name = ?1 FROM api_tokens "
                                                        "WHERE name = ?1 OR secret_sha256_hex = ?2"));
      s.bind(1, token.name).bind(2, token.secret_sha256_hex);
      FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
      if (row) {
        return AlreadyExists(s.column_int64(0) != 0 ? "a token named '" + token.name + "' already exists"
                                                    : std::string("a token with this secret already exists"));
      }
    }
    ApiToken stored = token;
    if (stored.created_unix_ms == 0) stored.created_unix_ms = now_unix_ms();
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("INSERT INTO api_tokens (name, role, secret_sha256_hex, "
                                                      "created_unix_ms, revoked_unix_ms) VALUES (?1, ?2, ?3, ?4, ?5)"));
    s.bind(1, stored.name).bind(2, to_string(stored.role)).bind(3, stored.secret_sha256_hex);
    FLEETMAP_RETURN_IF_ERROR(s.bind(4, stored.created_unix_ms).bind(5, stored.revoked_unix_ms).run());
    stored.id = db.last_insert_rowid();
    return stored;
  });
}

Result<ApiToken> SqliteTileStore::find_token(const std::string& secret_sha256_hex) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s, lease.db().prepare("SELECT" FLEETMAP_TOKEN_COLUMNS "FROM api_tokens "
                                                            "WHERE secret_sha256_hex = ?1"));
  s.bind(1, secret_sha256_hex);
  FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
  if (!row) return NotFound("no such API token");
  FLEETMAP_ASSIGN_OR_RETURN(ApiToken token, read_token_row(s));
  if (token.revoked_unix_ms) return NotFound("API token '" + token.name + "' has been revoked");
  return token;
}

Result<std::vector<ApiToken>> SqliteTileStore::list_tokens() {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->reader());
  FLEETMAP_ASSIGN_OR_RETURN(Statement s,
                            lease.db().prepare("SELECT" FLEETMAP_TOKEN_COLUMNS "FROM api_tokens ORDER BY id"));
  std::vector<ApiToken> out;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const bool row, s.step());
    if (!row) break;
    FLEETMAP_ASSIGN_OR_RETURN(ApiToken token, read_token_row(s));
    out.push_back(std::move(token));
  }
  return out;
}

Status SqliteTileStore::revoke_token(const std::string& name) {
  auto done = impl_->write<bool>([&](SqliteDb& db) -> Result<bool> {
    // Revoking twice keeps the first revocation time.
    FLEETMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("UPDATE api_tokens SET revoked_unix_ms = "
                                                      "COALESCE(revoked_unix_ms, ?2) WHERE name = ?1"));
    FLEETMAP_RETURN_IF_ERROR(s.bind(1, name).bind(2, now_unix_ms()).run());
    if (db.changes() == 0) return NotFound("no API token named '" + name + "'");
    return true;
  });
  return done.status();
}
}  // namespace fleetmap
