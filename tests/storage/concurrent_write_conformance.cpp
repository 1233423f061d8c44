// The TileStore contract for writers, once for every backend: a batch lands
// together or not at all, concurrent commits get gap-free revisions and
// exactly one winner per base, and an open batch makes others wait, then
// give up, never hang.
#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include "tests/storage/store_test_util.hpp"
#include "tests/storage/tile_store_conformance.hpp"

namespace fleetmap::testing {
namespace {

TEST_P(TileStoreConformanceTest, BatchLandsTogetherOrNotAtAll) {
  {
    auto batch = store_->begin_batch(map_);
    ASSERT_TRUE(batch.ok()) << batch.status();
    for (int i = 0; i < 10; ++i) ASSERT_TRUE((*batch)->commit(make_commit({i, 0}, std::nullopt, 1)).ok());
    // Readers do not see uncommitted batch writes.
    EXPECT_EQ(store_->head(map_, {0, 0}).status().code(), StatusCode::kNotFound);
  }  // destroyed without finish(): rolled back
  EXPECT_EQ(count("tile_versions"), 0);
  EXPECT_EQ(count("tile_blobs"), 0);
  EXPECT_EQ(store_->current_revision(map_).value(), 0);

  auto batch = store_->begin_batch(map_);
  ASSERT_TRUE(batch.ok());
  ASSERT_TRUE((*batch)->commit(make_commit({0, 0}, std::nullopt, 1)).ok());
  ASSERT_TRUE((*batch)->commit(make_commit({0, 0}, 1, 2)).ok());  // sees its own writes
  // A refused commit inside the batch undoes only itself.
  EXPECT_EQ((*batch)->commit(make_commit({0, 0}, 1, 3)).status().code(), StatusCode::kAborted);
  EXPECT_TRUE((*batch)->commit(make_commit({1, 0}, std::nullopt, 4, 10)).ok());
  ASSERT_TRUE((*batch)->finish().ok());
  EXPECT_EQ((*batch)->commit(make_commit({2, 0}, std::nullopt, 1)).status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ((*batch)->finish().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->head(map_, {0, 0})->version, 2);
  EXPECT_EQ(store_->current_revision(map_).value(), 3);
  EXPECT_EQ(count("tile_versions"), 3);

  EXPECT_EQ(store_->begin_batch(999).status().code(), StatusCode::kNotFound);
}

// An import of a new map creates it inside its batch: a batch dropped
// unfinished leaves no map behind (issue 17: a failed import into an existing
// database left an empty map there).
TEST_P(TileStoreConformanceTest, ABatchWithANewMapCreatesItOnlyWhenFinished) {
  MapInfo info;
  info.name = "survey2";
  info.origin = {48.2, 11.6, 500.0};
  {
    auto started = store_->begin_batch_with_new_map(info);
    ASSERT_TRUE(started.ok()) << started.status();
    EXPECT_GT(started->map.id, 0);
    EXPECT_EQ(started->map.name, "survey2");
    ASSERT_TRUE(started->batch->commit(make_commit({0, 0}, std::nullopt, 1)).ok());
  }  // destroyed without finish(): rolled back, map and all
  EXPECT_EQ(store_->map_info("survey2").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->list_maps()->size(), 1u);
  EXPECT_EQ(count("tile_versions"), 0);

  auto started = store_->begin_batch_with_new_map(info);
  ASSERT_TRUE(started.ok()) << started.status();
  ASSERT_TRUE(started->batch->commit(make_commit({0, 0}, std::nullopt, 1)).ok());
  ASSERT_TRUE(started->batch->commit(make_commit({1, 0}, std::nullopt, 2)).ok());
  ASSERT_TRUE(started->batch->finish().ok());
  auto found = store_->map_info("survey2");
  ASSERT_TRUE(found.ok()) << found.status();
  EXPECT_EQ(found->id, started->map.id);
  EXPECT_EQ(store_->current_revision(found->id).value(), 2);
  EXPECT_EQ(store_->head(found->id, {1, 0})->version, 1);

  EXPECT_EQ(store_->begin_batch_with_new_map(info).status().code(), StatusCode::kAlreadyExists);
  MapInfo bad;
  bad.name = "has space";
  EXPECT_EQ(store_->begin_batch_with_new_map(bad).status().code(), StatusCode::kInvalidArgument);
  // Neither refusal holds the write connection.
  EXPECT_TRUE(store_->commit(map_, make_commit({5, 5}, std::nullopt, 1)).ok());
}

TEST_P(TileStoreConformanceTest, ConcurrentCommitsToDifferentTilesAllLandWithGapFreeRevisions) {
  auto other = open_handle();
  ASSERT_NE(other, nullptr);
  constexpr int kThreads = 4;
  constexpr int kPerThread = 15;
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      TileStore* s = t % 2 == 0 ? store_.get() : other.get();
      for (int i = 0; i < kPerThread; ++i) {
        if (!s->commit(map_, make_commit({t, i}, std::nullopt, static_cast<unsigned>(t * 100 + i), 20)).ok()) {
          ++failures;
        }
      }
    });
  }
  // A reader hammering the store meanwhile never fails except with NotFound.
  std::atomic<bool> done{false};
  std::atomic<int> read_errors{0};
  std::thread reader([&] {
    while (!done) {
      auto r = store_->read_head(map_, {0, 0});
      if (!r.ok() && r.status().code() != StatusCode::kNotFound) ++read_errors;
    }
  });
  for (auto& th : threads) th.join();
  done = true;
  reader.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(read_errors.load(), 0);
  EXPECT_EQ(store_->current_revision(map_).value(), kThreads * kPerThread);
  EXPECT_EQ(store_->list_heads(map_, std::nullopt)->size(), static_cast<std::size_t>(kThreads * kPerThread));
  auto changes = store_->changes_since(map_, 0, 1000);
  ASSERT_EQ(changes->size(), static_cast<std::size_t>(kThreads * kPerThread));
  for (std::size_t i = 0; i < changes->size(); ++i) EXPECT_EQ((*changes)[i].revision, static_cast<std::int64_t>(i + 1));
}

TEST_P(TileStoreConformanceTest, ConcurrentCommitsToTheSameTileExactlyOneWinsPerBase) {
  // Two handles stand for two servers (or processes) sharing the store.
  auto other = open_handle();
  ASSERT_NE(other, nullptr);
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, std::nullopt, 1)).ok());
  constexpr int kThreads = 6;
  for (std::int64_t base = 1; base <= 3; ++base) {
    std::atomic<int> wins{0}, conflicts{0}, other_errors{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        TileStore* s = t % 2 == 0 ? store_.get() : other.get();
        auto r = s->commit(map_, make_commit({0, 0}, base, static_cast<unsigned>(base * 10 + t), 20));
        if (r.ok()) {
          ++wins;
        } else if (r.status().code() == StatusCode::kAborted) {
          ++conflicts;
        } else {
          ++other_errors;
          ADD_FAILURE() << r.status();
        }
      });
    }
    for (auto& th : threads) th.join();
    EXPECT_EQ(wins.load(), 1) << "base " << base;
    EXPECT_EQ(conflicts.load(), kThreads - 1) << "base " << base;
    EXPECT_EQ(other_errors.load(), 0);
    EXPECT_EQ(store_->head(map_, {0, 0})->version, base + 1);
    EXPECT_EQ(other->head(map_, {0, 0})->version, base + 1);
  }
  EXPECT_EQ(store_->history(map_, {0, 0})->size(), 4u);
  EXPECT_EQ(store_->current_revision(map_).value(), 4);
}

TEST_P(TileStoreConformanceTest, AnOpenBatchMakesOtherWritersWaitThenGiveUpNeverHang) {
  auto second = open_handle(/*lock_timeout_ms=*/200);
  ASSERT_NE(second, nullptr);
  auto batch = store_->begin_batch(map_);
  ASSERT_TRUE(batch.ok()) << batch.status();
  ASSERT_TRUE((*batch)->commit(make_commit({0, 0}, std::nullopt, 1)).ok());
  const auto t0 = std::chrono::steady_clock::now();
  auto blocked = second->commit(map_, make_commit({1, 1}, std::nullopt, 2));
  const auto waited = std::chrono::steady_clock::now() - t0;
  ASSERT_FALSE(blocked.ok());
  EXPECT_EQ(blocked.status().code(), StatusCode::kUnavailable) << blocked.status();
  EXPECT_GE(waited, std::chrono::milliseconds(150));
  EXPECT_LT(waited, std::chrono::seconds(5));
  // Reads through the second handle are not blocked by the batch.
  EXPECT_EQ(second->head(map_, {0, 0}).status().code(), StatusCode::kNotFound);
  ASSERT_TRUE((*batch)->finish().ok());

  // Both handles see each other's commits, and the conflict rule spans them.
  EXPECT_EQ(second->head(map_, {0, 0})->version, 1);
  ASSERT_TRUE(second->commit(map_, make_commit({0, 0}, 1, 3)).ok());
  EXPECT_EQ(store_->commit(map_, make_commit({0, 0}, 1, 4)).status().code(), StatusCode::kAborted);
  EXPECT_EQ(store_->head(map_, {0, 0})->version, 2);
}

}  // namespace
}  // namespace fleetmap::testing
