// What `fleetmap serve` runs with: its command-line flags, and the [serve]
// table of a settings file (tools/config/settings_schema.hpp).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace fleetmap::tools {

struct ServeOptions {
  std::string db;
  std::string listen = "127.0.0.1:8080";
  std::size_t threads = 64;
  bool open_reads = false;
  std::vector<std::string> open_maps;
  std::string access_log = "-";
  std::string assets;
  double max_body_mb = 64.0;
  double max_radius_m = 2000.0;
  std::size_t max_tiles = 2500;
  int timeout_s = 10;
  // Whole-request bounds (api/internal/bounded_http_server.hpp); defaults are ApiServerSettings'.
  double header_timeout_s = 10.0;
  double pressured_header_timeout_s = 1.0;
  double body_timeout_s = 120.0;
  int keep_alive_timeout_s = 2;
  std::size_t reserved_workers = 0;
  std::size_t max_header_kb = 64;
  double blob_cache_mb = 256.0;
  int cache_ttl_ms = 1000;
  std::string read_replica;  // a hot standby's URI; empty: reads go to --db
  int replica_max_wait_ms = 0;
  double validity_sweep_s = 5.0;
};

}  // namespace fleetmap::tools
