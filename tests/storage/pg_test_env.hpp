// The throwaway PostgreSQL server of the storage_postgres_tests binary
// (started once in postgres_tile_store_test.cpp), for the other test files
// linked into it.
#pragma once

#include <string>

namespace fleetmap::testing {

// The server's URI; empty when it could not be started (then pg_test_error says why).
const std::string& pg_test_uri();
const std::string& pg_test_error();
// A schema name no other test case uses, and its removal with everything in it.
std::string fresh_pg_schema();
void drop_pg_schema(const std::string& schema);

}  // namespace fleetmap::testing
