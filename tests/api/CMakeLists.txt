# Every test here runs a real server on a free loopback port over a temporary
# SQLite store (tests/api/api_test_support.hpp).
fleetmap_add_test(api_tests
  SOURCES
    api_server_test.cpp
    api_server_write_test.cpp
    api_concurrency_test.cpp
    access_log_test.cpp
    blob_cache_test.cpp
    api_units_test.cpp
    report_uploader_test.cpp
    tile_client_test.cpp
    api_hardening_test.cpp
    http_connection_test.cpp
    repair_confirmation_route_test.cpp
  LIBS fleetmap::api fleetmap::storage PkgConfig::HTTPLIB nlohmann_json::nlohmann_json ZLIB::ZLIB)

# A simulated dataset replayed by the localizer on the store, through a real
# server with the robot-side client, and offline on the client's disk cache:
# the same trajectory every time (issue 5).
fleetmap_add_test(api_localize_replay_tests
  SOURCES localize_replay_test.cpp
  LIBS fleetmap::api fleetmap::localizer fleetmap::sim fleetmap::dataset fleetmap::mapserver fleetmap::storage
       PkgConfig::HTTPLIB)

# The repair engine's commit path through a real server (fleetmap repair --server).
fleetmap_add_test(api_remote_repair_tests
  SOURCES remote_repair_map_test.cpp
  LIBS fleetmap::api_repair fleetmap::storage PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)

# `fleetmap repair --server` as an operator runs it: the real binary on a
# short simulated run against a server in the test process.
fleetmap_add_test(api_repair_server_cli_tests
  SOURCES repair_server_cli_test.cpp
  LIBS fleetmap::api fleetmap::sim fleetmap::storage PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
add_dependencies(api_repair_server_cli_tests fleetmap)

# `fleetmap serve`'s connection-limit flags: the real binary, refused values and a slow client.
fleetmap_add_test(api_serve_cli_tests
  SOURCES serve_cli_test.cpp
  LIBS fleetmap::api fleetmap::storage PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
add_dependencies(api_serve_cli_tests fleetmap)
