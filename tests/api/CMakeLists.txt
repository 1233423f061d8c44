# Every test here runs a real server on a free loopback port over a temporary
# SQLite store (tests/api/api_test_support.hpp).
fleetmap_add_test(api_tests
  SOURCES
    api_server_test.cpp
    api_concurrency_test.cpp
    api_units_test.cpp
    report_uploader_test.cpp
    tile_client_test.cpp
  LIBS fleetmap::api fleetmap::storage PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
