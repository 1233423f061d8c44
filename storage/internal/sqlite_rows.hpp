// Row decoders and writes of the SQLite tile store shared with its transfer
// endpoint (storage/sqlite_store_transfer.cpp), so each exists once.
#pragma once

#include "storage/internal/sqlite_db.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::sqlite {

// A TileVersionInfo from columns 0..14: ix, iy, version, parent_version,
// author, source, state, created_unix_ms, message, point_count, content_hash,
// blob_bytes, revision, rollback_of, evidence_json.
Result<TileVersionInfo> read_version_row(const Statement& s);

// Lists the tile on the fusion backlog (storage/tile_store.hpp), raising its
// generation; inside the transaction that stored its reports.
Status list_for_fusion(SqliteDb& db, MapId map, TileKey key);

}  // namespace fleetmap::sqlite
