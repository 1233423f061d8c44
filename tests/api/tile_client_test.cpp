// The robot-side client against a real server: caches, revalidation,
// prefetch, offline mode.
#include <filesystem>

#include "api/tile_client.hpp"
#include "api_test_support.hpp"

namespace fleetmap::api {
namespace {

using testing::RunningServer;
using testing::TempDir;

class TileClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    map_ = testing::make_test_map(dir_.file("map.db"));
    ApiServerSettings s;
    s.threads = 8;
    // These tests write into the store behind the server's back and expect the
    // next request to see it; the server cache's staleness bound for such
    // writes is tested on its own (blob_cache_test.cpp).
    s.cache_metadata_ttl_ms = 0;
    server_ = std::make_unique<RunningServer>(map_.store, s);
  }
  TileClientSettings client_settings() const {
    TileClientSettings s;
    s.server_url = server_->url();
    s.map_name = "demo";
    s.token = map_.reader;
    s.connect_timeout_s = 0.3;
    s.request_timeout_s = 2.0;
    s.backoff_initial_s = 0.01;
    s.backoff_max_s = 0.05;
    s.offline_probe_interval_s = 0.2;
    return s;
  }
  Result<TileVersionInfo> commit_new_version(TileKey key, std::size_t points, unsigned seed) {
    auto head = map_.store->head(map_.map.id, key);
    EXPECT_TRUE(head.ok());
    CommitRequest c;
    c.key = key;
    c.based_on_version = head->version;
    c.blob = testing::make_blob(key, points, seed);
    c.point_count = points;
    c.author = "test";
    return map_.store->commit(map_.map.id, c);
  }

  TempDir dir_;
  testing::TestMap map_;
  std::unique_ptr<RunningServer> server_;
};

TEST_F(TileClientTest, FetchDecodesTheHeadAndServesRepeatsFromMemory) {
  auto client = TileClient::connect(client_settings());
  ASSERT_TRUE(client.ok()) << client.status();
  EXPECT_EQ((*client)->map().name, "demo");
  EXPECT_EQ((*client)->map().tile_size_m, 20.0);
  auto tile = (*client)->fetch({2, 1});
  ASSERT_TRUE(tile.ok()) << tile.status();
  EXPECT_EQ((*tile)->cloud.points.size(), 200u);
  EXPECT_EQ((*tile)->info.version, 1);
  EXPECT_EQ((*tile)->info.author, "survey");
  auto stored = map_.store->head(map_.map.id, {2, 1});
  ASSERT_TRUE(stored.ok());
  EXPECT_EQ((*tile)->info.content_hash, stored->content_hash);
  EXPECT_EQ((*tile)->info.revision, stored->revision);

  auto again = (*client)->fetch({2, 1});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->get(), tile->get());  // the same object: a memory hit
  EXPECT_EQ((*client)->stats().memory_hits, 1u);
  EXPECT_EQ((*client)->stats().downloads, 1u);

  auto missing = (*client)->fetch({50, 50});
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
}

TEST_F(TileClientTest, RevalidatesWithIfNoneMatchAndPicksUpNewVersions) {
  TileClientSettings s = client_settings();
  s.revalidate_after_s = 0.0;  // ask the server every time
  auto client = TileClient::connect(s);
  ASSERT_TRUE(client.ok()) << client.status();
  auto first = (*client)->fetch({0, 0});
  ASSERT_TRUE(first.ok());
  auto second = (*client)->fetch({0, 0});
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(second->get(), first->get());
  EXPECT_EQ((*client)->stats().revalidated, 1u);  // 304, no body
  EXPECT_EQ((*client)->stats().downloads, 1u);

  // A validity change arrives on the 304 without a new body.
  TileValidity v;
  v.key = {0, 0};
  v.score = 0.3;
  v.flagged = true;
  ASSERT_TRUE(map_.store->put_validity(map_.map.id, v).ok());
  auto scored = (*client)->fetch({0, 0});
  ASSERT_TRUE(scored.ok());
  ASSERT_TRUE((*scored)->validity.has_value());
  EXPECT_TRUE((*scored)->validity->flagged);
  EXPECT_NEAR((*scored)->validity->score, 0.3, 1e-9);
  EXPECT_EQ((*client)->stats().downloads, 1u);

  auto committed = commit_new_version({0, 0}, 77, 9);
  ASSERT_TRUE(committed.ok()) << committed.status();
  auto updated = (*client)->fetch({0, 0});
  ASSERT_TRUE(updated.ok());
  EXPECT_EQ((*updated)->info.version, 2);
  EXPECT_EQ((*updated)->cloud.points.size(), 77u);
  EXPECT_EQ((*updated)->info.content_hash, committed->content_hash);
  EXPECT_EQ((*client)->stats().downloads, 2u);
}

TEST_F(TileClientTest, MemoryCacheIsBoundedByBytes) {
  TileClientSettings s = client_settings();
  // Room for about two 200-point tiles.
  s.memory_cache_bytes = 2 * (200 * sizeof(TilePoint) + sizeof(LoadedTile) + 64);
  auto client = TileClient::connect(s);
  ASSERT_TRUE(client.ok());
  for (int ix = 0; ix < 4; ++ix) ASSERT_TRUE((*client)->fetch({ix, 0}).ok());
  EXPECT_EQ((*client)->stats().downloads, 4u);
  // The most recent two are hits, the oldest was evicted and is downloaded again.
  ASSERT_TRUE((*client)->fetch({3, 0}).ok());
  ASSERT_TRUE((*client)->fetch({2, 0}).ok());
  EXPECT_EQ((*client)->stats().memory_hits, 2u);
  ASSERT_TRUE((*client)->fetch({0, 0}).ok());
  EXPECT_EQ((*client)->stats().downloads, 5u);
}

TEST_F(TileClientTest, DiskCacheRevalidatesAfterRestartAndIsContentAddressed) {
  TileClientSettings s = client_settings();
  s.disk_cache_dir = dir_.file("cache");
  std::string hash;
  {
    auto client = TileClient::connect(s);
    ASSERT_TRUE(client.ok());
    auto tile = (*client)->fetch({1, 1});
    ASSERT_TRUE(tile.ok());
    hash = (*tile)->info.content_hash;
  }
  const std::string blob_file = s.disk_cache_dir + "/blobs/" + hash.substr(0, 2) + "/" + hash;
  ASSERT_TRUE(std::filesystem::exists(blob_file));
  EXPECT_TRUE(std::filesystem::exists(s.disk_cache_dir + "/maps/demo/heads/1_1.json"));
  // No temporary files left behind.
  for (const auto& e : std::filesystem::recursive_directory_iterator(s.disk_cache_dir)) {
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  }

  // A new client (a restarted robot) revalidates from disk: a 304, no download.
  auto client = TileClient::connect(s);
  ASSERT_TRUE(client.ok());
  auto tile = (*client)->fetch({1, 1});
  ASSERT_TRUE(tile.ok());
  EXPECT_EQ((*tile)->cloud.points.size(), 200u);
  EXPECT_EQ((*client)->stats().downloads, 0u);
  EXPECT_EQ((*client)->stats().revalidated, 1u);
  EXPECT_EQ((*client)->stats().disk_hits, 1u);

  // A corrupted cached blob is detected and fetched again, never served.
  {
    std::ofstream out(blob_file, std::ios::binary | std::ios::trunc);
    out << "garbage";
  }
  TileClientSettings fresh = s;
  auto third = TileClient::connect(fresh);
  ASSERT_TRUE(third.ok());
  auto refetched = (*third)->fetch({1, 1});
  ASSERT_TRUE(refetched.ok()) << refetched.status();
  EXPECT_EQ((*refetched)->info.content_hash, hash);
  EXPECT_EQ((*third)->stats().downloads, 1u);
}

TEST_F(TileClientTest, OfflineModeServesCachedTilesAndRecovers) {
  TileClientSettings s = client_settings();
  s.disk_cache_dir = dir_.file("cache");
  s.revalidate_after_s = 0.0;
  const int port = server_->port();
  auto client = TileClient::connect(s);
  ASSERT_TRUE(client.ok());
  ASSERT_TRUE((*client)->fetch({0, 1}).ok());
  ASSERT_TRUE((*client)->fetch({3, 2}).ok());
  EXPECT_FALSE((*client)->degraded());

  server_->stop();
  auto cached = (*client)->fetch({0, 1});
  ASSERT_TRUE(cached.ok()) << cached.status();
  EXPECT_EQ((*cached)->cloud.points.size(), 200u);
  EXPECT_TRUE((*client)->degraded());
  EXPECT_FALSE((*client)->health().last_error.empty());
  auto uncached = (*client)->fetch({2, 2});
  EXPECT_EQ(uncached.status().code(), StatusCode::kUnavailable);
  // Offline, keys come from what is cached.
  auto keys = (*client)->keys_in({{0, 0}, {3, 2}});
  ASSERT_TRUE(keys.ok());
  EXPECT_EQ(*keys, (std::vector<TileKey>{{0, 1}, {3, 2}}));
  // While offline, fetch does not wait for network timeouts.
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 100; ++i) ASSERT_TRUE((*client)->fetch({3, 2}).ok());
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(500));
  EXPECT_GE((*client)->stats().offline_served, 100u);

  // A robot that boots while the server is away starts from the disk cache.
  auto cold = TileClient::connect(s);
  ASSERT_TRUE(cold.ok()) << cold.status();
  EXPECT_TRUE((*cold)->degraded());
  auto from_disk = (*cold)->fetch({3, 2});
  ASSERT_TRUE(from_disk.ok()) << from_disk.status();
  EXPECT_EQ((*from_disk)->cloud.points.size(), 200u);

  // The server comes back on the same port: the next probe finds it.
  ApiServerSettings again;
  again.port = port;
  again.threads = 4;
  RunningServer restarted(map_.store, again);
  std::this_thread::sleep_for(std::chrono::milliseconds(250));  // > offline_probe_interval_s
  auto fresh = (*client)->fetch({2, 2});
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  EXPECT_FALSE((*client)->degraded());
}

TEST_F(TileClientTest, KeysInListsExistingTilesFromTheIndex) {
  auto client = TileClient::connect(client_settings());
  ASSERT_TRUE(client.ok());
  auto keys = (*client)->keys_in({{1, 1}, {10, 10}});
  ASSERT_TRUE(keys.ok()) << keys.status();
  EXPECT_EQ(*keys, (std::vector<TileKey>{{1, 1}, {1, 2}, {2, 1}, {2, 2}, {3, 1}, {3, 2}}));
  // Larger than one server query: split in chunks, same answer.
  auto wide = (*client)->keys_in({{-40, -40}, {40, 40}});
  ASSERT_TRUE(wide.ok()) << wide.status();
  EXPECT_EQ(wide->size(), 12u);
}

TEST_F(TileClientTest, PrefetchAlongMotionWarmsTheCache) {
  auto client = TileClient::connect(client_settings());
  ASSERT_TRUE(client.ok());
  // Driving east along y = 10 from x = 5 at 10 m/s for 6 s: tiles (0..3, 0) are ahead.
  (*client)->prefetch_along({5.0, 10.0}, {10.0, 0.0}, 6.0);
  (*client)->wait_prefetch_idle();
  const TileClientStats before = (*client)->stats();
  EXPECT_GE(before.prefetched, 4u);
  for (int ix = 0; ix < 4; ++ix) ASSERT_TRUE((*client)->fetch({ix, 0}).ok());
  EXPECT_EQ((*client)->stats().memory_hits, before.memory_hits + 4);
  EXPECT_EQ((*client)->stats().downloads, before.downloads);
}

TEST(KeysAlongPath, CoversTheCorridorNearestFirst) {
  auto grid = TileGrid::create(20.0);
  ASSERT_TRUE(grid.ok());
  const auto keys = keys_along_path(*grid, {5.0, 10.0}, {10.0, 0.0}, 6.0, 2.0, 100);
  ASSERT_FALSE(keys.empty());
  EXPECT_EQ(keys.front(), (TileKey{0, 0}));
  EXPECT_EQ(keys, (std::vector<TileKey>{{0, 0}, {1, 0}, {2, 0}, {3, 0}}));
  // A stationary robot: just the tiles within the corridor around it.
  const auto still = keys_along_path(*grid, {19.0, 10.0}, {0.0, 0.0}, 5.0, 2.0, 100);
  EXPECT_EQ(still, (std::vector<TileKey>{{0, 0}, {1, 0}}));
  EXPECT_TRUE(keys_along_path(*grid, {0, 0}, {1, 0}, -1.0, 2.0, 10).empty());
}

}  // namespace
}  // namespace fleetmap::api
