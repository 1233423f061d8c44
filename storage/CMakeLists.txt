fleetmap_add_library(storage
  status.cpp
)
target_link_libraries(fleetmap_storage
  PUBLIC Threads::Threads
  PRIVATE SQLite::SQLite3 PkgConfig::ZSTD OpenSSL::Crypto)
