// Readers hammer blobs while an operator commits: nothing lost, every
// acknowledged commit visible, every blob consistent with its ETag, heads
// never go backwards.
#include <atomic>
#include <map>

#include <nlohmann/json.hpp>

#include "api_test_support.hpp"

namespace fleetmap::api {
namespace {

TEST(ApiConcurrency, ReadsDuringCommitsStayConsistent) {
  testing::TempDir dir;
  auto map = testing::make_test_map(dir.file("map.db"));
  ApiServerSettings settings;
  settings.threads = 16;
  testing::RunningServer server(map.store, settings);

  constexpr int kReaders = 6;
  constexpr int kCommitsPerTile = 8;
  const std::vector<TileKey> hot = {{0, 0}, {1, 1}, {2, 2}};
  std::atomic<bool> done{false};
  std::atomic<int> transport_errors{0}, bad_status{0}, hash_mismatch{0}, went_backwards{0};
  std::atomic<long> reads{0};

  std::vector<std::thread> readers;
  for (int r = 0; r < kReaders; ++r) {
    readers.emplace_back([&, r] {
      auto c = server.client(map.reader);
      std::map<std::pair<int, int>, long> last_version;
      std::size_t i = static_cast<std::size_t>(r);
      while (!done.load()) {
        const TileKey k = hot[i++ % hot.size()];
        auto res = c.Get("/api/v1/maps/demo/tiles/" + std::to_string(k.ix) + "/" + std::to_string(k.iy) + "/blob");
        if (!res) {
          ++transport_errors;
          continue;
        }
        if (res->status != 200) {
          ++bad_status;
          continue;
        }
        ++reads;
        if (res->get_header_value("ETag") != "\"" + sha256_hex(res->body) + "\"") ++hash_mismatch;
        const long v = std::stol(res->get_header_value("X-Fleetmap-Version"));
        long& last = last_version[{k.ix, k.iy}];
        if (v < last) ++went_backwards;
        last = v;
      }
    });
  }

  // Two operators race on the same tiles: each commit names the head it saw;
  // the loser gets 409 and retries on the new head.
  std::atomic<int> acknowledged{0}, conflicts{0};
  std::mutex acked_mutex;
  std::map<std::pair<int, int>, std::vector<std::string>> acked_hashes;
  std::vector<std::thread> writers;
  for (int w = 0; w < 2; ++w) {
    writers.emplace_back([&, w] {
      auto c = server.client(map.op);
      for (int n = 0; n < kCommitsPerTile / 2; ++n) {
        for (const TileKey& k : hot) {
          const std::string tile = std::to_string(k.ix) + "/" + std::to_string(k.iy);
          const std::string blob = testing::make_blob(k, 50 + static_cast<std::size_t>(n), 100u + w * 10u + n);
          for (;;) {
            auto head = c.Get("/api/v1/maps/demo/tiles/" + tile);
            ASSERT_TRUE(head) << httplib::to_string(head.error());
            const long based_on = nlohmann::json::parse(head->body)["version"].get<long>();
            auto res = c.Post("/api/v1/maps/demo/tiles/" + tile + "/versions?based_on_version=" +
                                  std::to_string(based_on),
                              blob, "application/octet-stream");
            ASSERT_TRUE(res) << httplib::to_string(res.error());
            if (res->status == 409) {
              ++conflicts;
              continue;
            }
            ASSERT_EQ(res->status, 201) << res->body;
            ++acknowledged;
            std::lock_guard<std::mutex> lock(acked_mutex);
            acked_hashes[{k.ix, k.iy}].push_back(nlohmann::json::parse(res->body)["content_hash"]);
            break;
          }
        }
      }
    });
  }
  for (auto& t : writers) t.join();
  done = true;
  for (auto& t : readers) t.join();

  EXPECT_EQ(transport_errors.load(), 0);
  EXPECT_EQ(bad_status.load(), 0);
  EXPECT_EQ(hash_mismatch.load(), 0);
  EXPECT_EQ(went_backwards.load(), 0);
  EXPECT_GT(reads.load(), 0);
  EXPECT_EQ(acknowledged.load(), kCommitsPerTile * static_cast<int>(hot.size()));

  // Every acknowledged commit is in the history, and the head is the last one.
  auto c = server.client(map.reader);
  for (const TileKey& k : hot) {
    auto res = c.Get("/api/v1/maps/demo/tiles/" + std::to_string(k.ix) + "/" + std::to_string(k.iy) + "/history");
    ASSERT_TRUE(res);
    const auto versions = nlohmann::json::parse(res->body)["versions"];
    ASSERT_EQ(versions.size(), static_cast<std::size_t>(kCommitsPerTile + 1));
    std::set<std::string> in_history;
    for (std::size_t i = 0; i < versions.size(); ++i) {
      EXPECT_EQ(versions[i]["version"], static_cast<long>(i + 1));
      if (i > 0) {
        EXPECT_EQ(versions[i]["parent_version"], static_cast<long>(i));  // a chain, no lost update
      }
      in_history.insert(versions[i]["content_hash"].get<std::string>());
    }
    for (const std::string& h : acked_hashes[{k.ix, k.iy}]) EXPECT_EQ(in_history.count(h), 1u);
    auto head = map.store->head(map.map.id, k);
    ASSERT_TRUE(head.ok());
    EXPECT_EQ(head->version, kCommitsPerTile + 1);
  }
  // The change feed saw every publication once.
  auto changes = c.Get("/api/v1/maps/demo/changes?since=12&limit=1000");
  ASSERT_TRUE(changes);
  EXPECT_EQ(nlohmann::json::parse(changes->body)["changes"].size(), static_cast<std::size_t>(acknowledged.load()));
}

}  // namespace
}  // namespace fleetmap::api
