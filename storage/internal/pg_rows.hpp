// Row decoders and writes of the PostgreSQL tile store shared with its
// transfer endpoint (storage/postgres_store_transfer.cpp), so each exists once.
#pragma once

#include "storage/internal/pg_connection.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::pg {

// A TileVersionInfo from columns 0..14 of `row` (the order of the SQLite
// store's storage/internal/sqlite_rows.hpp).
Result<TileVersionInfo> read_version_row(const Rows& r, int row);

// Lists the tile on the fusion backlog (storage/tile_store.hpp), raising its
// generation; inside the transaction that stored its reports.
Status list_for_fusion(PgConnection& db, MapId map, TileKey key);

}  // namespace fleetmap::pg
