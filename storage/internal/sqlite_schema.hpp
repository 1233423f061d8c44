// The SQLite tile store's schema as an ordered list of migrations. A database
// records the last migration applied in `schema_version`; opening applies the
// missing ones in order, each inside the same transaction as its version bump,
// so a crash mid-migration leaves the previous version intact.
//
// Append new migrations at the end; never edit one that has shipped.
#pragma once

#include <vector>

#include "storage/internal/sqlite_db.hpp"
#include "storage/status.hpp"

namespace fleetmap::sqlite {

struct Migration {
  int version;              // 1, 2, 3 ... (the schema version after it ran)
  const char* description;
  const char* sql;
};

const std::vector<Migration>& tile_store_migrations();
int latest_schema_version();

// Brings the database to the latest version (creating it when empty). Refuses
// a database written by a newer build (kFailedPrecondition) and an SQLite file
// that is not a fleetmap store.
Status migrate_to_latest(SqliteDb& db);

// The version recorded in the database (0 when there is none yet).
Result<int> schema_version(SqliteDb& db);

}  // namespace fleetmap::sqlite
