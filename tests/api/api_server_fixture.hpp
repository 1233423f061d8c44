// The fixture of the HTTP API's end-to-end tests (api_server_test.cpp,
// api_server_write_test.cpp): a real server with 8 threads and small limits
// over a fresh SQLite store.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/api/api_test_support.hpp"

namespace fleetmap::api::testing {

using nlohmann::json;

class ApiServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    map_ = testing::make_test_map(dir_.file("map.db"));
    server_ = std::make_unique<RunningServer>(map_.store, settings());
  }
  virtual ApiServerSettings settings() {
    ApiServerSettings s;
    s.threads = 8;
    s.max_body_bytes = 1 << 20;
    s.max_radius_m = 500.0;
    s.max_tiles_per_query = 400;
    return s;
  }
  static json body(const httplib::Result& res) { return json::parse(res->body); }
  static std::string error_code(const httplib::Result& res) { return json::parse(res->body)["error"]["code"]; }

  TempDir dir_;
  testing::TestMap map_;
  std::unique_ptr<RunningServer> server_;
};

}  // namespace fleetmap::api::testing
