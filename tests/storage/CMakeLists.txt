# The crash test runs this writer in a child process and SIGKILLs it.
add_executable(storage_crash_writer crash_writer_main.cpp)
fleetmap_target_options(storage_crash_writer)
target_link_libraries(storage_crash_writer PRIVATE fleetmap::storage)

fleetmap_add_test(storage_tests
  SOURCES checksum_test.cpp tile_codec_test.cpp tile_store_conformance.cpp sqlite_tile_store_test.cpp crash_test.cpp
          validity_backlog_conformance.cpp
          store_records_conformance.cpp
          concurrent_write_conformance.cpp
  LIBS fleetmap::storage fleetmap::mapserver nlohmann_json::nlohmann_json PkgConfig::ZSTD SQLite::SQLite3)
add_dependencies(storage_tests storage_crash_writer)
target_compile_definitions(storage_tests PRIVATE FLEETMAP_CRASH_WRITER="$<TARGET_FILE:storage_crash_writer>")

# The TileStore conformance suite (tile_store_conformance.cpp) runs in both
# binaries, instantiated with each backend's factory.
#
# PostgreSQL store tests against a real server. One ctest entry for the whole
# binary (not one per test case) so a single throwaway server, started by the
# binary through tools/pg_test_server.sh unless FLEETMAP_TEST_PG_URI is set,
# serves every case; each case uses its own schema.
add_executable(storage_postgres_tests tile_store_conformance.cpp postgres_tile_store_test.cpp
  store_migration_test.cpp validity_backlog_conformance.cpp read_replica_routing_test.cpp
  store_records_conformance.cpp
  concurrent_write_conformance.cpp)
fleetmap_target_options(storage_postgres_tests)
target_link_libraries(storage_postgres_tests PRIVATE fleetmap::storage fleetmap::mapserver fleetmap::api
  PkgConfig::HTTPLIB nlohmann_json::nlohmann_json
  PostgreSQL::PostgreSQL SQLite::SQLite3
  PkgConfig::ZSTD GTest::gtest)
target_compile_definitions(storage_postgres_tests PRIVATE
  FLEETMAP_PG_TEST_SERVER="${PROJECT_SOURCE_DIR}/tools/pg_test_server.sh")
add_test(NAME storage_postgres_tests COMMAND storage_postgres_tests)
set_tests_properties(storage_postgres_tests PROPERTIES TIMEOUT 300 LABELS postgres)
