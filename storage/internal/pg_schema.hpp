// The PostgreSQL tile store's schema as an ordered list of migrations, the
// same model as the SQLite store's (storage/internal/sqlite_schema.hpp): the
// last migration applied is recorded in `schema_version`; opening applies the
// missing ones in order inside one transaction, under an advisory lock so two
// servers starting at once do not both migrate.
//
// Append new migrations at the end; never edit one that has shipped.
#pragma once

#include <vector>

#include "storage/internal/pg_connection.hpp"
#include "storage/status.hpp"

namespace fleetmap::pg {

struct Migration {
  int version;  // the schema version after it ran
  const char* description;
  const char* sql;
};

const std::vector<Migration>& tile_store_migrations();
int latest_schema_version();

// Creates `schema` if missing (when not empty) and brings it to the latest
// version. Refuses a schema written by a newer build, or one holding other
// tables but no schema_version (kFailedPrecondition).
Status migrate_to_latest(PgConnection& conn, const std::string& schema);

// The version recorded in the current schema (0 when there is none yet).
Result<int> schema_version(PgConnection& conn);

}  // namespace fleetmap::pg
