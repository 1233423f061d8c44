// A real fleetmap server for tests: a temporary SQLite store with a small map
// (a 4 x 3 block of 20 m tiles), one token per role, and an ApiServer on a
// free loopback port, listening in a thread. The guard stops and joins it.
#pragma once

#include <stdlib.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <thread>

#include <Eigen/Core>  // before httplib.h (its <resolv.h> defines _res, which breaks Eigen)
#include <gtest/gtest.h>
#include <httplib.h>

#include "api/api_server.hpp"
#include "api/auth.hpp"
#include "storage/open_store.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap::api::testing {

class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "fleetmap_api_XXXXXX").string();
    path_ = ::mkdtemp(pattern.data());
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }
  std::string file(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

// `n` points spread over the tile, deterministic per (key, seed).
inline TileCloud make_cloud(TileKey key, std::size_t n, unsigned seed) {
  std::mt19937 rng(seed * 7919u + static_cast<unsigned>(key.ix * 31 + key.iy));
  std::uniform_real_distribution<float> xy(0.0f, 19.99f), z(-1.0f, 4.0f), in(0.0f, 255.0f);
  TileCloud cloud;
  cloud.key = key;
  cloud.has_intensity = true;
  for (std::size_t i = 0; i < n; ++i) cloud.points.push_back({xy(rng), xy(rng), z(rng), std::floor(in(rng))});
  return cloud;
}

inline std::string make_blob(TileKey key, std::size_t n, unsigned seed) {
  auto blob = encode_tile(make_cloud(key, n, seed));
  EXPECT_TRUE(blob.ok()) << blob.status();
  return blob.ok() ? *blob : std::string();
}

struct TestMap {
  std::shared_ptr<TileStore> store;
  MapInfo map;
  std::string reader, robot, op, admin;  // token secrets
};

// Creates the store, map "demo" (origin near Shanghai, 20 m tiles) with tiles
// ix in [0, 3], iy in [0, 2], each 200 points, and the four tokens.
inline TestMap make_test_map(const std::string& db_path) {
  TestMap t;
  auto store = open_store(db_path);
  EXPECT_TRUE(store.ok()) << store.status();
  t.store = std::shared_ptr<TileStore>(std::move(*store));
  MapInfo info;
  info.name = "demo";
  info.origin = {31.0251, 121.4335, 10.0};
  info.tile_size_m = 20.0;
  auto created = t.store->create_map(info);
  EXPECT_TRUE(created.ok()) << created.status();
  t.map = *created;
  for (int ix = 0; ix < 4; ++ix) {
    for (int iy = 0; iy < 3; ++iy) {
      CommitRequest c;
      c.key = {ix, iy};
      c.blob = make_blob(c.key, 200, 1);
      c.point_count = 200;
      c.author = "survey";
      auto v = t.store->commit(t.map.id, c);
      EXPECT_TRUE(v.ok()) << v.status();
    }
  }
  const auto add = [&](const char* name, Role role) {
    auto secret = generate_token_secret();
    EXPECT_TRUE(secret.ok());
    ApiToken token;
    token.name = name;
    token.role = role;
    token.secret_sha256_hex = hash_token_secret(*secret);
    auto stored = t.store->add_token(token);
    EXPECT_TRUE(stored.ok()) << stored.status();
    return *secret;
  };
  t.reader = add("reader-1", Role::kReader);
  t.robot = add("robot-7", Role::kRobot);
  t.op = add("alice", Role::kOperator);
  t.admin = add("root", Role::kAdmin);
  return t;
}

// An ApiServer listening in a thread; stop() (or the destructor) stops and joins.
class RunningServer {
 public:
  // `read_replica`: served as the server's read replica (api/read_router.hpp).
  RunningServer(std::shared_ptr<TileStore> store, ApiServerSettings settings,
                std::shared_ptr<TileStore> read_replica = nullptr) {
    settings.access_log = "off";
    settings.keep_alive_timeout_s = 1;  // stop() waits at most this for idle keep-alive connections
    if (settings.host.empty()) settings.host = "127.0.0.1";
    server_ = std::make_unique<ApiServer>(std::move(store), std::move(read_replica), settings);
    const Status bound = server_->bind();
    EXPECT_TRUE(bound.ok()) << bound;
    if (!bound.ok()) return;
    thread_ = std::thread([this] { run_status_ = server_->run(); });
    // Ready when /readyz answers 200.
    httplib::Client probe("127.0.0.1", server_->port());
    probe.set_connection_timeout(std::chrono::milliseconds(200));
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (std::chrono::steady_clock::now() < deadline) {
      auto res = probe.Get("/readyz");
      if (res && res->status == 200) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    ADD_FAILURE() << "server did not become ready";
  }
  ~RunningServer() { stop(); }
  RunningServer(const RunningServer&) = delete;
  RunningServer& operator=(const RunningServer&) = delete;

  void stop() {
    if (server_) server_->stop();
    if (thread_.joinable()) thread_.join();
  }
  int port() const { return server_->port(); }
  std::string url() const { return "http://127.0.0.1:" + std::to_string(port()); }
  ApiServer& server() { return *server_; }
  const Status& run_status() const { return run_status_; }

  httplib::Client client(const std::string& token = {}) const {
    httplib::Client c("127.0.0.1", port());
    c.set_connection_timeout(std::chrono::seconds(2));
    c.set_read_timeout(std::chrono::seconds(10));
    if (!token.empty()) c.set_bearer_token_auth(token.c_str());
    return c;
  }

 private:
  std::unique_ptr<ApiServer> server_;
  std::thread thread_;
  Status run_status_;
};

}  // namespace fleetmap::api::testing
