// The server's tile cache (api/blob_cache.hpp): heads follow commits made
// through the server at once and commits made by another store handle within
// the revision-poll bound; 304s are unchanged; the byte bound holds; and
// readers racing committers never see a head older than an acknowledged
// commit.
#include <array>
#include <atomic>
#include <map>
#include <mutex>

#include <nlohmann/json.hpp>

#include "api/blob_cache.hpp"
#include "api_test_support.hpp"
#include "storage/sha256.hpp"

namespace fleetmap::api {
namespace {

using testing::RunningServer;
using testing::TempDir;

const std::string kBlobPath = "/api/v1/maps/demo/tiles/1/2/blob";

long version_of(const httplib::Result& res) { return std::stol(res->get_header_value("X-Fleetmap-Version")); }

// Commits a new head of tile (1, 2) through the server as the operator.
long commit_through_server(const RunningServer& server, const testing::TestMap& map, long based_on, unsigned seed) {
  auto c = server.client(map.op);
  auto res = c.Post("/api/v1/maps/demo/tiles/1/2/versions?based_on_version=" + std::to_string(based_on),
                    testing::make_blob({1, 2}, 120, seed), "application/octet-stream");
  EXPECT_TRUE(res);
  if (!res) return -1;
  EXPECT_EQ(res->status, 201) << res->body;
  return nlohmann::json::parse(res->body)["version"].get<long>();
}

TEST(BlobCacheServer, HeadFollowsCommitThroughServerAtOnce) {
  TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  ApiServerSettings settings;
  settings.open_reads = true;
  // No poll, long TTL: only the server's own invalidation can make the new head visible.
  settings.cache_revision_poll_ms = 3'600'000;
  settings.cache_metadata_ttl_ms = 3'600'000;
  RunningServer server(map.store, settings);
  auto reader = server.client();
  for (int i = 0; i < 3; ++i) {  // warm: the first read fills, the next ones hit
    auto res = reader.Get(kBlobPath);
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200);
    EXPECT_EQ(version_of(res), 1);
  }
  for (long expected = 2; expected <= 4; ++expected) {
    ASSERT_EQ(commit_through_server(server, map, expected - 1, static_cast<unsigned>(expected)), expected);
    // Right after the commit is answered, on another connection: the new head and its bytes.
    auto res = reader.Get(kBlobPath);
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200);
    EXPECT_EQ(version_of(res), expected);
    EXPECT_EQ(res->get_header_value("ETag"), "\"" + sha256_hex(res->body) + "\"");
    auto stored = map.store->read_head(map.map.id, {1, 2});
    ASSERT_TRUE(stored.ok());
    EXPECT_EQ(res->body, stored->bytes);
  }
  // The cache really served: the metrics count hits of both tables.
  auto metrics = reader.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_NE(metrics->body.find("fleetmap_tile_cache_requests_total{table=\"blob\",result=\"hit\"} "), std::string::npos);
  EXPECT_EQ(metrics->body.find("fleetmap_tile_cache_requests_total{table=\"blob\",result=\"hit\"} 0\n"),
            std::string::npos)
      << metrics->body;
  EXPECT_EQ(metrics->body.find("fleetmap_tile_cache_requests_total{table=\"metadata\",result=\"hit\"} 0\n"),
            std::string::npos);
}

// Commits into the same database through a second store handle (what another
// process, e.g. `fleetmap repair`, does).
long commit_by_other_handle(const std::string& db, MapId map, long based_on, unsigned seed) {
  auto other = open_store(db);
  EXPECT_TRUE(other.ok()) << other.status();
  CommitRequest c;
  c.key = {1, 2};
  c.based_on_version = based_on;
  c.blob = testing::make_blob(c.key, 90, seed);
  c.point_count = 90;
  c.author = "repair-job";
  auto v = (*other)->commit(map, c);
  EXPECT_TRUE(v.ok()) << v.status();
  return v.ok() ? v->version : -1;
}

TEST(BlobCacheServer, HeadFollowsCommitByAnotherHandleWithinPollBound) {
  TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  ApiServerSettings settings;
  settings.open_reads = true;
  settings.cache_revision_poll_ms = 100;
  settings.cache_metadata_ttl_ms = 3'600'000;  // the revision poll alone must notice
  RunningServer server(map.store, settings);
  auto reader = server.client();
  auto first = reader.Get(kBlobPath);
  ASSERT_TRUE(first);
  ASSERT_EQ(version_of(first), 1);

  ASSERT_EQ(commit_by_other_handle(dir.file("map.db"), map.map.id, 1, 77), 2);
  const auto committed = std::chrono::steady_clock::now();
  long seen = 1;
  while (seen != 2 && std::chrono::steady_clock::now() - committed < std::chrono::seconds(5)) {
    auto res = reader.Get(kBlobPath);
    ASSERT_TRUE(res);
    seen = version_of(res);
    if (seen != 2) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const double waited_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - committed).count();
  ASSERT_EQ(seen, 2) << "the external commit was never seen";
  // The documented bound is the poll interval; allow scheduling slack on a loaded machine.
  EXPECT_LT(waited_ms, 100.0 + 1500.0);
}

TEST(BlobCacheServer, WithoutPollOrExpiryAnExternalCommitStaysUnseen) {
  // The other side of the test above: it shows the head really is cached (and
  // that it is the poll, not a store read per request, that finds the commit).
  TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  ApiServerSettings settings;
  settings.open_reads = true;
  settings.cache_revision_poll_ms = 3'600'000;
  settings.cache_metadata_ttl_ms = 3'600'000;
  RunningServer server(map.store, settings);
  auto reader = server.client();
  // Two reads: the first one also takes the map's revision baseline (the first poll).
  for (int i = 0; i < 2; ++i) ASSERT_EQ(version_of(reader.Get(kBlobPath)), 1);
  ASSERT_EQ(commit_by_other_handle(dir.file("map.db"), map.map.id, 1, 78), 2);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(version_of(reader.Get(kBlobPath)), 1);
  // A write through the server (here a refused one) drops the cached metadata.
  auto op = server.client(map.op);
  auto refused = op.Post("/api/v1/maps/demo/tiles/1/2/versions?based_on_version=1",
                         testing::make_blob({1, 2}, 10, 5), "application/octet-stream");
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 409);
  EXPECT_EQ(version_of(reader.Get(kBlobPath)), 2);
}

TEST(BlobCacheServer, ConditionalRequestsAnswer304UntilTheHeadMoves) {
  TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  ApiServerSettings settings;
  settings.open_reads = true;
  RunningServer server(map.store, settings);
  auto c = server.client();
  auto full = c.Get(kBlobPath);
  ASSERT_TRUE(full);
  ASSERT_EQ(full->status, 200);
  const std::string etag = full->get_header_value("ETag");
  for (int i = 0; i < 3; ++i) {  // cold and warm cache answer alike
    auto res = c.Get(kBlobPath, {{"If-None-Match", etag}});
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 304);
    EXPECT_TRUE(res->body.empty());
    EXPECT_EQ(res->get_header_value("ETag"), etag);
    EXPECT_EQ(res->get_header_value("X-Fleetmap-Version"), "1");
    EXPECT_EQ(res->get_header_value("Cache-Control"), "public, max-age=5");
  }
  // A versioned URL: immutable, same tag.
  auto v1 = c.Get("/api/v1/maps/demo/tiles/1/2/versions/1/blob", {{"If-None-Match", etag}});
  ASSERT_TRUE(v1);
  EXPECT_EQ(v1->status, 304);
  EXPECT_EQ(v1->get_header_value("Cache-Control"), "public, max-age=31536000, immutable");

  ASSERT_EQ(commit_through_server(server, map, 1, 9), 2);
  auto moved = c.Get(kBlobPath, {{"If-None-Match", etag}});
  ASSERT_TRUE(moved);
  EXPECT_EQ(moved->status, 200);
  EXPECT_NE(moved->get_header_value("ETag"), etag);
  EXPECT_EQ(moved->get_header_value("X-Fleetmap-Version"), "2");
  // The old version is still served by version, bytes unchanged.
  auto old = c.Get("/api/v1/maps/demo/tiles/1/2/versions/1/blob");
  ASSERT_TRUE(old);
  EXPECT_EQ(old->status, 200);
  EXPECT_EQ(old->get_header_value("ETag"), etag);
  EXPECT_EQ(full->body, old->body);
}

TEST(BlobCacheServer, MissingTilesAndVersionsStay404) {
  TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  ApiServerSettings settings;
  settings.open_reads = true;
  RunningServer server(map.store, settings);
  auto c = server.client();
  for (const char* path : {"/api/v1/maps/demo/tiles/9/9/blob", "/api/v1/maps/demo/tiles/1/2/versions/0/blob",
                           "/api/v1/maps/demo/tiles/1/2/versions/7/blob"}) {
    for (int i = 0; i < 2; ++i) {
      auto res = c.Get(path);
      ASSERT_TRUE(res);
      EXPECT_EQ(res->status, 404) << path;
    }
  }
}

TEST(BlobCache, RespectsItsByteBoundAndServesExactBytes) {
  TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  std::size_t one_blob = 0;
  {
    auto b = map.store->read_head(map.map.id, {0, 0});
    ASSERT_TRUE(b.ok());
    one_blob = b->bytes.size();
  }
  BlobCacheSettings settings;
  settings.max_bytes = one_blob * 5 / 2;  // room for two of the twelve tiles
  BlobCache cache(*map.store, settings);
  for (int round = 0; round < 3; ++round) {
    for (int ix = 0; ix < 4; ++ix) {
      for (int iy = 0; iy < 3; ++iy) {
        auto meta = cache.head(map.map.id, {ix, iy});
        ASSERT_TRUE(meta.ok()) << meta.status();
        auto bytes = cache.bytes(map.map.id, (*meta)->info);
        ASSERT_TRUE(bytes.ok()) << bytes.status();
        EXPECT_EQ(sha256_hex(**bytes), (*meta)->info.content_hash);
        const BlobCacheStats s = cache.stats();
        EXPECT_LE(s.blob_bytes, settings.max_bytes);
        EXPECT_LE(s.blob_entries, 2u);
      }
    }
  }
  const BlobCacheStats s = cache.stats();
  EXPECT_GT(s.blob_evictions, 0u);
  EXPECT_EQ(s.blob_hits + s.blob_misses, 36u);
  // Metadata is small and was all cached after the first round.
  EXPECT_EQ(s.metadata_misses, 12u);
  EXPECT_EQ(s.metadata_hits, 24u);

  // The hot tile survives a scan of cold ones (CLOCK's second chance).
  BlobCache hot_cache(*map.store, settings);
  auto hot = hot_cache.head(map.map.id, {0, 0});
  ASSERT_TRUE(hot.ok());
  for (int ix = 0; ix < 4; ++ix) {
    for (int iy = 0; iy < 3; ++iy) {
      ASSERT_TRUE(hot_cache.bytes(map.map.id, (*hot)->info).ok());  // touched between every cold read
      auto meta = hot_cache.head(map.map.id, {ix, iy});
      ASSERT_TRUE(meta.ok());
      ASSERT_TRUE(hot_cache.bytes(map.map.id, (*meta)->info).ok());
    }
  }
  EXPECT_EQ(hot_cache.stats().blob_misses, 12u);  // the hot tile was read from the store once
}

TEST(BlobCache, ZeroBytesDisablesTheBlobTable) {
  TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  BlobCacheSettings settings;
  settings.max_bytes = 0;
  BlobCache cache(*map.store, settings);
  auto meta = cache.head(map.map.id, {2, 1});
  ASSERT_TRUE(meta.ok());
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(cache.bytes(map.map.id, (*meta)->info).ok());
  EXPECT_EQ(cache.stats().blob_misses, 3u);
  EXPECT_EQ(cache.stats().blob_entries, 0u);
}

TEST(BlobCache, MetadataExpiresAfterItsTtl) {
  TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  BlobCacheSettings settings;
  settings.revision_poll = std::chrono::hours(1);
  settings.metadata_ttl = std::chrono::milliseconds(400);
  BlobCache cache(*map.store, settings);
  const auto filled = std::chrono::steady_clock::now();
  ASSERT_TRUE(cache.head(map.map.id, {3, 2}).ok());
  // A validity change moves no revision: only the TTL bounds how long the old one is served.
  TileValidity v;
  v.key = {3, 2};
  v.score = 0.25;
  v.flagged = true;
  v.updated_unix_ms = 1234;
  ASSERT_TRUE(map.store->put_validity(map.map.id, v).ok());
  auto cached = cache.head(map.map.id, {3, 2});
  ASSERT_TRUE(cached.ok());
  // (Unless this thread was descheduled past the TTL on a loaded machine.)
  if (std::chrono::steady_clock::now() - filled < std::chrono::milliseconds(300)) {
    EXPECT_FALSE((*cached)->validity.has_value());
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(450));
  auto fresh = cache.head(map.map.id, {3, 2});
  ASSERT_TRUE(fresh.ok());
  ASSERT_TRUE((*fresh)->validity.has_value());
  EXPECT_TRUE((*fresh)->validity->flagged);
  EXPECT_DOUBLE_EQ((*fresh)->validity->score, 0.25);
}

// Readers on many connections while committers advance the same tiles: once
// a commit is acknowledged, no read that starts afterwards returns an older
// head, and every body matches its ETag.
TEST(BlobCacheServer, ReadsStartedAfterAnAcknowledgedCommitSeeIt) {
  TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  ApiServerSettings settings;
  settings.threads = 16;
  settings.open_reads = true;
  settings.cache_revision_poll_ms = 3'600'000;  // only the server's own invalidation keeps it exact
  settings.cache_metadata_ttl_ms = 3'600'000;
  RunningServer server(map.store, settings);
  const std::vector<TileKey> hot = {{0, 0}, {1, 1}, {2, 2}};
  std::array<std::atomic<long>, 3> acked{};
  for (auto& a : acked) a = 1;
  std::atomic<bool> done{false};
  std::atomic<int> stale{0}, mismatched{0}, failed{0};
  std::atomic<long> reads{0};
  std::vector<std::thread> readers;
  for (int r = 0; r < 4; ++r) {
    readers.emplace_back([&, r] {
      auto c = server.client();
      for (std::size_t i = static_cast<std::size_t>(r); !done.load(); ++i) {
        const std::size_t t = i % hot.size();
        const long floor = acked[t].load();  // acknowledged before this read starts
        auto res = c.Get("/api/v1/maps/demo/tiles/" + std::to_string(hot[t].ix) + "/" + std::to_string(hot[t].iy) +
                         "/blob");
        if (!res || res->status != 200) {
          ++failed;
          continue;
        }
        ++reads;
        if (version_of(res) < floor) ++stale;
        if (res->get_header_value("ETag") != "\"" + sha256_hex(res->body) + "\"") ++mismatched;
      }
    });
  }
  auto op = server.client(map.op);
  for (long v = 2; v <= 7; ++v) {
    for (std::size_t t = 0; t < hot.size(); ++t) {
      const std::string tile = std::to_string(hot[t].ix) + "/" + std::to_string(hot[t].iy);
      auto res = op.Post("/api/v1/maps/demo/tiles/" + tile + "/versions?based_on_version=" + std::to_string(v - 1),
                         testing::make_blob(hot[t], 60, static_cast<unsigned>(v * 10 + t)),
                         "application/octet-stream");
      ASSERT_TRUE(res);
      ASSERT_EQ(res->status, 201) << res->body;
      acked[t] = v;
    }
  }
  done = true;
  for (auto& t : readers) t.join();
  EXPECT_EQ(failed.load(), 0);
  EXPECT_EQ(stale.load(), 0);
  EXPECT_EQ(mismatched.load(), 0);
  EXPECT_GT(reads.load(), 0);
}

}  // namespace
}  // namespace fleetmap::api
