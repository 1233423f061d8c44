fleetmap_add_library(storage
  status.cpp
  crc32c.cpp
  sha256.cpp
  tile_encoder.cpp
  tile_decoder.cpp
  tile_store.cpp
  store_validation.cpp
  sqlite_tile_store.cpp
  sqlite_tile_store_reads.cpp
  sqlite_tile_store_records.cpp
  open_store.cpp
  internal/sqlite_db.cpp
  internal/sqlite_schema.cpp
  postgres_tile_store.cpp
  postgres_tile_store_reads.cpp
  postgres_tile_store_records.cpp
  internal/pg_connection.cpp
  internal/pg_pool.cpp
  internal/pg_schema.cpp
  store_transfer.cpp
  sqlite_store_transfer.cpp
  postgres_store_transfer.cpp
  store_migration.cpp
)
target_link_libraries(fleetmap_storage
  PUBLIC Threads::Threads
  PRIVATE SQLite::SQLite3 PostgreSQL::PostgreSQL PkgConfig::ZSTD OpenSSL::Crypto)
