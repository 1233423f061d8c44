// PostgresTileStore's records beside the tiles (storage/tile_store.hpp): tile
// validity, mismatch reports, the fusion backlog and API tokens.
#include <algorithm>
#include <limits>

#include "storage/internal/pg_store_impl.hpp"
#include "storage/postgres_tile_store.hpp"
#include "storage/store_validation.hpp"

namespace fleetmap {

using pg::capped_limit;
using pg::collect_versions;
using pg::kVersionColumnCount;
using pg::load_version;
using pg::Params;
using pg::PgConnection;
using pg::read_version_row;
using pg::require_map;
using pg::Rows;
using pg::tile_params;
using pg::Transaction;

// --- validity ---

namespace {

#define FLEETMAP_PG_VALIDITY_COLUMNS " ix, iy, score, flagged, evidence_json, updated_unix_ms "

TileValidity read_validity_row(const Rows& r, int row) {
  TileValidity v;
  v.key = {static_cast<std::int32_t>(r.int64(row, 0)), static_cast<std::int32_t>(r.int64(row, 1))};
  v.score = r.float64(row, 2);
  v.flagged = r.boolean(row, 3);
  v.evidence_json = r.text(row, 4);
  v.updated_unix_ms = r.int64(row, 5);
  return v;
}

}  // namespace

Status PostgresTileStore::put_validity(MapId map, const TileValidity& validity) {
  FLEETMAP_RETURN_IF_ERROR(validate_validity(validity));
  auto done = impl_->write<bool>([&](PgConnection& db) -> Result<bool> {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    Params p = tile_params(map, validity.key);
    p.add(validity.score).add(validity.flagged).add(validity.evidence_json);
    p.add(validity.updated_unix_ms != 0 ? validity.updated_unix_ms : now_unix_ms());
    FLEETMAP_RETURN_IF_ERROR(
        db.query("INSERT INTO tile_validity (map_id, ix, iy, score, flagged, evidence_json, "
                 "updated_unix_ms) VALUES ($1, $2, $3, $4, $5, $6, $7) ON CONFLICT (map_id, ix, iy) "
                 "DO UPDATE SET score = excluded.score, flagged = excluded.flagged, "
                 "evidence_json = excluded.evidence_json, updated_unix_ms = excluded.updated_unix_ms",
                 p)
            .status());
    return true;
  });
  return done.status();
}

Result<TileValidity> PostgresTileStore::validity(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  PgConnection& db = lease.conn();
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT" FLEETMAP_PG_VALIDITY_COLUMNS "FROM tile_validity "
                                             "WHERE map_id = $1 AND ix = $2 AND iy = $3",
                                             tile_params(map, key)));
  if (r.empty()) {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    return NotFound("tile " + key_text(key) + " has never been scored");
  }
  return read_validity_row(r, 0);
}

Result<std::vector<TileValidity>> PostgresTileStore::list_validity(MapId map, bool flagged_only) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  PgConnection& db = lease.conn();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT" FLEETMAP_PG_VALIDITY_COLUMNS "FROM tile_validity "
                                             "WHERE map_id = $1 AND (NOT $2 OR flagged) ORDER BY ix, iy",
                                             Params().add(map).add(flagged_only)));
  std::vector<TileValidity> out;
  for (int i = 0; i < r.size(); ++i) out.push_back(read_validity_row(r, i));
  return out;
}

// --- mismatch reports ---

namespace {

#define FLEETMAP_PG_REPORT_COLUMNS                                                                         \
  " id, report_uid, ix, iy, robot_id, observed_unix_ms, received_unix_ms, tile_version, points_in_tile,"   \
  " inlier_ratio, unexplained_ratio, free_space_violation_ratio, pose_disagreement_m, pose_std_m, author," \
  " detail_json "

MismatchReport read_report_row(const Rows& r, int row) {
  MismatchReport m;
  m.id = r.int64(row, 0);
  m.report_uid = r.text(row, 1);
  m.key = {static_cast<std::int32_t>(r.int64(row, 2)), static_cast<std::int32_t>(r.int64(row, 3))};
  m.robot_id = r.text(row, 4);
  m.observed_unix_ms = r.int64(row, 5);
  m.received_unix_ms = r.int64(row, 6);
  m.tile_version = r.int64(row, 7);
  m.points_in_tile = static_cast<std::uint64_t>(r.int64(row, 8));
  m.inlier_ratio = r.float64(row, 9);
  m.unexplained_ratio = r.float64(row, 10);
  m.free_space_violation_ratio = r.float64(row, 11);
  m.pose_disagreement_m = r.float64(row, 12);
  m.pose_std_m = r.float64(row, 13);
  m.author = r.text(row, 14);
  m.detail_json = r.text(row, 15);
  return m;
}

}  // namespace

Result<MismatchReport> PostgresTileStore::add_report(MapId map, const MismatchReport& report) {
  FLEETMAP_RETURN_IF_ERROR(validate_report(report));
  return impl_->write<MismatchReport>([&](PgConnection& db) -> Result<MismatchReport> {
    FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
    MismatchReport stored = report;
    stored.received_unix_ms = now_unix_ms();
    Params p;
    p.add(map).add(stored.report_uid).add(stored.key.ix).add(stored.key.iy).add(stored.robot_id);
    p.add(stored.observed_unix_ms).add(stored.received_unix_ms).add(stored.tile_version);
    p.add(static_cast<std::int64_t>(stored.points_in_tile)).add(stored.inlier_ratio).add(stored.unexplained_ratio);
    p.add(stored.free_space_violation_ratio).add(stored.pose_disagreement_m).add(stored.pose_std_m);
    p.add(stored.author).add(stored.detail_json);
    // ON CONFLICT DO NOTHING: a retry (even one racing the first upload on
    // another server) inserts nothing and reads back the stored report.
    FLEETMAP_ASSIGN_OR_RETURN(
        Rows ins, db.query("INSERT INTO mismatch_reports (map_id, report_uid, ix, iy, robot_id, observed_unix_ms, "
                           "received_unix_ms, tile_version, points_in_tile, inlier_ratio, unexplained_ratio, "
                           "free_space_violation_ratio, pose_disagreement_m, pose_std_m, author, detail_json) "
                           "VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16) "
                           "ON CONFLICT (map_id, report_uid) DO NOTHING RETURNING id",
                           p));
    if (!ins.empty()) {
      stored.id = ins.int64(0, 0);
      FLEETMAP_RETURN_IF_ERROR(pg::list_for_fusion(db, map, stored.key));
      return stored;
    }
    FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT" FLEETMAP_PG_REPORT_COLUMNS "FROM mismatch_reports "
                                               "WHERE map_id = $1 AND report_uid = $2",
                                               Params().add(map).add(report.report_uid)));
    if (r.empty()) return Internal("mismatch report neither inserted nor found");
    return read_report_row(r, 0);
  });
}

Result<std::vector<MismatchReport>> PostgresTileStore::list_reports(MapId map, std::int64_t after_id,
                                                                    std::optional<TileKey> key, std::size_t limit) {
  if (key) FLEETMAP_RETURN_IF_ERROR(validate_key(*key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  PgConnection& db = lease.conn();
  FLEETMAP_RETURN_IF_ERROR(require_map(db, map));
  Params p;
  p.add(map).add(after_id).add(capped_limit(limit));
  if (key) p.add(key->ix).add(key->iy);
  auto rows = key ? db.query("SELECT" FLEETMAP_PG_REPORT_COLUMNS
                             "FROM mismatch_reports WHERE map_id = $1 "
                             "AND ix = $4 AND iy = $5 AND id > $2 ORDER BY id LIMIT $3",
                             p)
                  : db.query("SELECT" FLEETMAP_PG_REPORT_COLUMNS
                             "FROM mismatch_reports WHERE map_id = $1 "
                             "AND id > $2 ORDER BY id LIMIT $3",
                             p);
  if (!rows.ok()) return rows.status();
  std::vector<MismatchReport> out;
  for (int i = 0; i < rows->size(); ++i) out.push_back(read_report_row(*rows, i));
  return out;
}

// --- fusion backlog ---

Result<std::int64_t> PostgresTileStore::fusion_backlog_generation(MapId map, TileKey key) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, lease.conn().query("SELECT generation FROM tile_fusion_backlog "
                                                       "WHERE map_id = $1 AND ix = $2 AND iy = $3",
                                                       tile_params(map, key)));
  return r.empty() ? std::int64_t{0} : r.int64(0, 0);
}

Result<std::vector<TileKey>> PostgresTileStore::list_fusion_backlog(MapId map, std::optional<TileKey> after,
                                                                    std::size_t limit) {
  constexpr std::int64_t kBeforeAnyKey = std::numeric_limits<std::int64_t>::min();
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  Params p;
  p.add(map).add(after ? std::int64_t{after->ix} : kBeforeAnyKey).add(after ? std::int64_t{after->iy} : kBeforeAnyKey);
  p.add(capped_limit(limit));
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, lease.conn().query("SELECT ix, iy FROM tile_fusion_backlog WHERE map_id = $1 "
                                                       "AND (ix::int8, iy::int8) > ($2::int8, $3::int8) "
                                                       "ORDER BY ix, iy LIMIT $4",
                                                       p));
  std::vector<TileKey> out;
  out.reserve(static_cast<std::size_t>(r.size()));
  for (int i = 0; i < r.size(); ++i) {
    out.push_back({static_cast<std::int32_t>(r.int64(i, 0)), static_cast<std::int32_t>(r.int64(i, 1))});
  }
  return out;
}

Status PostgresTileStore::clear_fusion_backlog(MapId map, TileKey key, std::int64_t generation) {
  FLEETMAP_RETURN_IF_ERROR(validate_key(key));
  // Under READ COMMITTED a concurrent add_report that raised the generation
  // makes this DELETE re-check the updated row and match nothing.
  auto done = impl_->write<bool>([&](PgConnection& db) -> Result<bool> {
    FLEETMAP_RETURN_IF_ERROR(db.query("DELETE FROM tile_fusion_backlog WHERE map_id = $1 AND ix = $2 AND iy = $3 "
                                      "AND generation = $4",
                                      tile_params(map, key).add(generation))
                                 .status());
    return true;
  });
  return done.status();
}

// --- tokens ---

namespace {

#define FLEETMAP_PG_TOKEN_COLUMNS " id, name, role, secret_sha256_hex, created_unix_ms, revoked_unix_ms "

Result<ApiToken> read_token_row(const Rows& r, int row) {
  ApiToken t;
  t.id = r.int64(row, 0);
  t.name = r.text(row, 1);
  const auto role = parse_role(r.text(row, 2));
  if (!role) return DataLoss("stored token '" + t.name + "' has an unknown role");
  t.role = *role;
  t.secret_sha256_hex = r.text(row, 3);
  t.created_unix_ms = r.int64(row, 4);
  t.revoked_unix_ms = r.optional_int64(row, 5);
  return t;
}

}  // namespace

Result<ApiToken> PostgresTileStore::add_token(const ApiToken& token) {
  FLEETMAP_RETURN_IF_ERROR(validate_token(token));
  return impl_->write<ApiToken>([&](PgConnection& db) -> Result<ApiToken> {
    {
      FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("SELECT name = $1 FROM api_tokens WHERE name = $1 OR "
                                                 "secret_sha256_hex = $2",
                                                 Params().add(token.name).add(token.secret_sha256_hex)));
      if (!r.empty()) {
        return AlreadyExists(r.boolean(0, 0) ? "a token named '" + token.name + "' already exists"
                                             : std::string("a token with this secret already exists"));
      }
    }
    ApiToken stored = token;
    if (stored.created_unix_ms == 0) stored.created_unix_ms = now_unix_ms();
    // A concurrent add of the same name fails on the unique index with
    // 23505, which arrives as kAlreadyExists.
    FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("INSERT INTO api_tokens (name, role, secret_sha256_hex, "
                                               "created_unix_ms, revoked_unix_ms) VALUES ($1, $2, $3, $4, $5) "
                                               "RETURNING id",
                                               Params()
                                                   .add(stored.name)
                                                   .add(to_string(stored.role))
                                                   .add(stored.secret_sha256_hex)
                                                   .add(stored.created_unix_ms)
                                                   .add(stored.revoked_unix_ms)));
    stored.id = r.int64(0, 0);
    return stored;
  });
}

Result<ApiToken> PostgresTileStore::find_token(const std::string& secret_sha256_hex) {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  FLEETMAP_ASSIGN_OR_RETURN(Rows r, lease.conn().query("SELECT" FLEETMAP_PG_TOKEN_COLUMNS "FROM api_tokens "
                                                       "WHERE secret_sha256_hex = $1",
                                                       Params().add(secret_sha256_hex)));
  if (r.empty()) return NotFound("no such API token");
  FLEETMAP_ASSIGN_OR_RETURN(ApiToken token, read_token_row(r, 0));
  if (token.revoked_unix_ms) return NotFound("API token '" + token.name + "' has been revoked");
  return token;
}

Result<std::vector<ApiToken>> PostgresTileStore::list_tokens() {
  FLEETMAP_ASSIGN_OR_RETURN(auto lease, impl_->pool.acquire());
  FLEETMAP_ASSIGN_OR_RETURN(Rows r,
                            lease.conn().query("SELECT" FLEETMAP_PG_TOKEN_COLUMNS "FROM api_tokens ORDER BY id"));
  std::vector<ApiToken> out;
  for (int i = 0; i < r.size(); ++i) {
    FLEETMAP_ASSIGN_OR_RETURN(ApiToken token, read_token_row(r, i));
    out.push_back(std::move(token));
  }
  return out;
}

Status PostgresTileStore::revoke_token(const std::string& name) {
  auto done = impl_->write<bool>([&](PgConnection& db) -> Result<bool> {
    // Revoking twice keeps the first revocation time.
    FLEETMAP_ASSIGN_OR_RETURN(Rows r, db.query("UPDATE api_tokens SET revoked_unix_ms = COALESCE(revoked_unix_ms, $2) "
                                               "WHERE name = $1",
                                               Params().add(name).add(now_unix_ms())));
    if (r.affected() == 0) return NotFound("no API token named '" + name + "'");
    return true;
  });
  return done.status();
}
}  // namespace fleetmap
