// Row decoders of the PostgreSQL tile store shared with its transfer endpoint
// (storage/postgres_store_transfer.cpp), so one reading of a row exists.
#pragma once

#include "storage/internal/pg_connection.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::pg {

// A TileVersionInfo from columns 0..14 of `row` (the order of the SQLite
// store's storage/internal/sqlite_rows.hpp).
Result<TileVersionInfo> read_version_row(const Rows& r, int row);

}  // namespace fleetmap::pg
