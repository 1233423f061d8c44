// The TileStore contract (storage/tile_store.hpp), once for every backend:
// maps, commits and conflicts, proposals, rollback, the change feed, key-range
// queries and corruption. Validity, reports and tokens are in
// store_records_conformance.cpp, batches and concurrent writers in
// concurrent_write_conformance.cpp.
#include "tests/storage/tile_store_conformance.hpp"

#include <limits>
#include <vector>

#include "storage/sha256.hpp"
#include "storage/tile_codec.hpp"
#include "tests/storage/store_test_util.hpp"

namespace fleetmap::testing {

void TileStoreConformanceTest::SetUp() {
  backend_ = GetParam().make();
  ASSERT_NE(backend_, nullptr);
  const std::string why = backend_->prepare();
  ASSERT_TRUE(why.empty()) << why;
  store_ = open_handle();
  ASSERT_NE(store_, nullptr);
  MapInfo info;
  info.name = "campus";
  info.origin = {48.1, 11.5, 520.0};
  auto map = store_->create_map(info);
  ASSERT_TRUE(map.ok()) << map.status();
  map_ = map->id;
}

void TileStoreConformanceTest::TearDown() {
  store_.reset();
  if (backend_) backend_->cleanup();
}

MapId expect_usable_after_migration_from_version_1(TileStore& store) {
  auto old = store.map_info("old");
  EXPECT_TRUE(old.ok()) << old.status();
  if (!old.ok()) return 0;
  EXPECT_EQ(old->created_unix_ms, 42);
  ApiToken token;
  token.name = "t";
  token.secret_sha256_hex = sha256_hex("s");
  EXPECT_TRUE(store.add_token(token).ok());
  EXPECT_TRUE(store.put_validity(old->id, {{0, 0}, 0.5, false, "", 0}).ok());
  EXPECT_TRUE(store.commit(old->id, make_commit({0, 0}, std::nullopt, 1)).ok());
  EXPECT_EQ(store.head(old->id, {0, 0})->version, 1);
  return old->id;
}

namespace {

TEST_P(TileStoreConformanceTest, MapsAreCreatedOnceAndValidated) {
  auto info = store_->map_info("campus");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->id, map_);
  EXPECT_DOUBLE_EQ(info->origin.lat_deg, 48.1);
  EXPECT_DOUBLE_EQ(info->origin.lon_deg, 11.5);
  EXPECT_DOUBLE_EQ(info->origin.alt_m, 520.0);
  EXPECT_DOUBLE_EQ(info->tile_size_m, 20.0);
  EXPECT_DOUBLE_EQ(info->quantization_m, 0.001);
  EXPECT_EQ(info->frame, "enu");
  EXPECT_GT(info->created_unix_ms, 0);
  EXPECT_EQ(store_->current_revision(map_).value(), 0);

  MapInfo again;
  again.name = "campus";
  EXPECT_EQ(store_->create_map(again).status().code(), StatusCode::kAlreadyExists);
  for (const char* bad_name : {"", "has space", "slash/name", "semi;colon"}) {
    MapInfo bad;
    bad.name = bad_name;
    EXPECT_EQ(store_->create_map(bad).status().code(), StatusCode::kInvalidArgument) << bad_name;
  }
  MapInfo bad;
  bad.name = "Other";  // sorts before "campus" in byte order
  bad.origin.lat_deg = 91;
  EXPECT_EQ(store_->create_map(bad).status().code(), StatusCode::kInvalidArgument);
  bad.origin.lat_deg = 0;
  bad.tile_size_m = 0;
  EXPECT_EQ(store_->create_map(bad).status().code(), StatusCode::kInvalidArgument);
  bad.tile_size_m = 20;
  bad.quantization_m = 0;
  EXPECT_EQ(store_->create_map(bad).status().code(), StatusCode::kInvalidArgument);
  bad.quantization_m = 0.001;
  ASSERT_TRUE(store_->create_map(bad).ok());
  auto maps = store_->list_maps();
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_EQ(maps->size(), 2u);
  EXPECT_EQ((*maps)[0].name, "Other");
  EXPECT_EQ((*maps)[1].name, "campus");

  EXPECT_EQ(store_->map_info("nope").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->current_revision(999).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->head(999, {0, 0}).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->commit(999, make_commit({0, 0}, std::nullopt, 1)).status().code(), StatusCode::kNotFound);
}

TEST_P(TileStoreConformanceTest, FirstCommitPublishesAndReadsBackByteExact) {
  const CommitRequest req = make_commit({3, -4}, std::nullopt, 1, 5000);
  auto v1 = store_->commit(map_, req);
  ASSERT_TRUE(v1.ok()) << v1.status();
  EXPECT_EQ(v1->version, 1);
  EXPECT_EQ(v1->parent_version, std::nullopt);
  EXPECT_EQ(v1->state, VersionState::kPublished);
  EXPECT_EQ(v1->revision, 1);
  EXPECT_EQ(v1->content_hash, sha256_hex(req.blob));
  EXPECT_EQ(v1->blob_bytes, req.blob.size());
  EXPECT_EQ(store_->current_revision(map_).value(), 1);

  auto head = store_->read_head(map_, {3, -4});
  ASSERT_TRUE(head.ok()) << head.status();
  EXPECT_EQ(head->bytes, req.blob);  // every byte, NULs included
  EXPECT_EQ(head->info.version, 1);
  EXPECT_EQ(head->info.author, "tester");
  EXPECT_EQ(head->info.message, "seed 1");
  EXPECT_EQ(head->info.point_count, 5000u);
  auto cloud = decode_tile(head->bytes);
  ASSERT_TRUE(cloud.ok()) << cloud.status();
  EXPECT_EQ(cloud->points.size(), 5000u);

  EXPECT_EQ(store_->head(map_, {3, 4}).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->read_version(map_, {3, -4}, 2).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->read_version(map_, {3, -4}, 1)->bytes, req.blob);

  // Another handle (another server) sees it, and so does a reopen.
  auto other = open_handle();
  ASSERT_NE(other, nullptr);
  EXPECT_EQ(other->head(map_, {3, -4})->content_hash, v1->content_hash);
  store_.reset();
  store_ = open_handle();
  ASSERT_NE(store_, nullptr);
  EXPECT_EQ(store_->head(map_, {3, -4})->content_hash, v1->content_hash);
}

TEST_P(TileStoreConformanceTest, ConflictingCommitsAreRefusedAndWriteNothing) {
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, std::nullopt, 1)).ok());
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, 1, 2)).ok());
  const auto versions = count("tile_versions");
  const auto blobs = count("tile_blobs");

  for (std::optional<std::int64_t> stale :
       {std::optional<std::int64_t>(), std::optional<std::int64_t>(1), std::optional<std::int64_t>(7)}) {
    auto r = store_->commit(map_, make_commit({0, 0}, stale, 3));
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kAborted);
    EXPECT_NE(r.status().message().find("head is version 2"), std::string::npos) << r.status();
  }
  // Proposals obey the same rule.
  EXPECT_EQ(store_->commit(map_, make_commit({0, 0}, 1, 3, 50, VersionState::kProposed)).status().code(),
            StatusCode::kAborted);
  EXPECT_EQ(count("tile_versions"), versions);
  EXPECT_EQ(count("tile_blobs"), blobs);
  EXPECT_EQ(store_->current_revision(map_).value(), 2);
  EXPECT_EQ(store_->head(map_, {0, 0})->version, 2);
}

TEST_P(TileStoreConformanceTest, InvalidCommitsAreRefusedWithClearErrors) {
  struct Case {
    const char* what;
    CommitRequest request;
    const char* message;
  };
  std::vector<Case> cases;
  cases.push_back({"blob of another tile", make_commit({1, 1}, std::nullopt, 1), "request names tile"});
  cases.back().request.key = {1, 2};
  cases.push_back({"wrong point count", make_commit({1, 1}, std::nullopt, 1), "points"});
  cases.back().request.point_count = 49;
  cases.push_back({"garbage blob", make_commit({1, 1}, std::nullopt, 1), "blob rejected"});
  cases.back().request.blob = "definitely not a tile";
  cases.push_back({"truncated blob", make_commit({1, 1}, std::nullopt, 1), "truncated"});
  cases.back().request.blob.pop_back();
  cases.push_back({"no author", make_commit({1, 1}, std::nullopt, 1), "author"});
  cases.back().request.author.clear();
  cases.push_back({"rejected state", make_commit({1, 1}, std::nullopt, 1), "rejected"});
  cases.back().request.state = VersionState::kRejected;
  cases.push_back({"key out of range", make_commit({1, 1}, std::nullopt, 1), "out of range"});
  cases.back().request.key = {TileKey::kMaxTileIndex + 1, 0};
  cases.push_back({"based on version 0", make_commit({1, 1}, 0, 1), "based_on_version"});
  {
    TileCloud cloud;
    cloud.key = {1, 1};
    cloud.points = {{1, 2, 3, 0}};
    TileCodecOptions coarse;
    coarse.quantization_m = 0.01;
    CommitRequest r = make_commit({1, 1}, std::nullopt, 1);
    r.blob = encode_tile(cloud, coarse).value();
    r.point_count = 1;
    cases.push_back({"quantization differs from the map's", r, "quantized"});
  }
  for (const Case& c : cases) {
    auto r = store_->commit(map_, c.request);
    ASSERT_FALSE(r.ok()) << c.what;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << c.what << ": " << r.status();
    EXPECT_NE(r.status().message().find(c.message), std::string::npos) << c.what << ": " << r.status();
  }
  EXPECT_EQ(count("tile_versions"), 0);
  EXPECT_EQ(count("tile_blobs"), 0);
  EXPECT_EQ(store_->current_revision(map_).value(), 0);
}

// Issue 17: a blob's points must lie in its tile (within kTileBoundsMarginM),
// whichever backend stores it.
TEST_P(TileStoreConformanceTest, CommitsOfPointsOutsideTheirTileAreRefused) {
  const auto commit_points = [&](TileKey key, std::vector<TilePoint> points) {
    TileCloud cloud;
    cloud.key = key;
    cloud.points = std::move(points);
    CommitRequest r = make_commit(key, std::nullopt, 1);
    r.blob = encode_tile(cloud).value();
    r.point_count = cloud.points.size();
    return store_->commit(map_, r);
  };
  struct Case {
    const char* what;
    TilePoint point;
  };
  const Case outside[] = {
      {"1 km east", {1000.0f, 5.0f, 1.0f, 0.0f}},
      {"500 m south", {5.0f, -500.0f, 1.0f, 0.0f}},
      {"near int32 max at 1 mm", {2147483.0f, 2147483.0f, 0.0f, 0.0f}},
      {"just beyond the margin", {20.0f + 1.1f, 5.0f, 1.0f, 0.0f}},
      {"20 km up", {5.0f, 5.0f, 20000.0f, 0.0f}},
  };
  for (const Case& c : outside) {
    auto r = commit_points({15, 15}, {{1.0f, 1.0f, 0.0f, 0.0f}, c.point});
    ASSERT_FALSE(r.ok()) << c.what;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << c.what << ": " << r.status();
    EXPECT_NE(r.status().message().find("(15,15)"), std::string::npos) << r.status();
  }
  EXPECT_EQ(count("tile_versions"), 0);
  // On the border and within the margin: rounding and a rebuild's slop.
  auto inside =
      commit_points({15, 15}, {{0.0f, 0.0f, -50.0f, 0.0f}, {20.0f, 20.0f, 300.0f, 0.0f}, {-0.9f, 20.9f, 1.0f, 0.0f}});
  ASSERT_TRUE(inside.ok()) << inside.status();
  auto empty = commit_points({16, 15}, {});
  EXPECT_TRUE(empty.ok()) << empty.status();
}

TEST_P(TileStoreConformanceTest, ProposedVersionsWaitForPublication) {
  ASSERT_TRUE(store_->commit(map_, make_commit({5, 5}, std::nullopt, 1)).ok());
  auto proposal = store_->commit(map_, make_commit({5, 5}, 1, 2, 60, VersionState::kProposed));
  ASSERT_TRUE(proposal.ok()) << proposal.status();
  EXPECT_EQ(proposal->version, 2);
  EXPECT_EQ(proposal->state, VersionState::kProposed);
  EXPECT_EQ(proposal->revision, std::nullopt);
  EXPECT_EQ(store_->head(map_, {5, 5})->version, 1);  // head did not move
  EXPECT_EQ(store_->current_revision(map_).value(), 1);
  ASSERT_EQ(store_->list_proposed(map_)->size(), 1u);

  auto published = store_->publish_version(map_, {5, 5}, 2, "reviewer");
  ASSERT_TRUE(published.ok()) << published.status();
  EXPECT_EQ(published->state, VersionState::kPublished);
  EXPECT_EQ(published->revision, 2);
  EXPECT_EQ(store_->head(map_, {5, 5})->version, 2);
  EXPECT_EQ(store_->read_head(map_, {5, 5})->info.point_count, 60u);
  EXPECT_TRUE(store_->list_proposed(map_)->empty());
  EXPECT_EQ(store_->publish_version(map_, {5, 5}, 2, "reviewer").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->publish_version(map_, {5, 5}, 9, "reviewer").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->publish_version(map_, {5, 5}, 2, "").status().code(), StatusCode::kInvalidArgument);
}

TEST_P(TileStoreConformanceTest, PublishingAStaleProposalIsAConflict) {
  ASSERT_TRUE(store_->commit(map_, make_commit({5, 5}, std::nullopt, 1)).ok());
  ASSERT_TRUE(store_->commit(map_, make_commit({5, 5}, 1, 2, 50, VersionState::kProposed)).ok());
  ASSERT_TRUE(store_->commit(map_, make_commit({5, 5}, 1, 3)).ok());  // v3 published over v1
  auto r = store_->publish_version(map_, {5, 5}, 2, "reviewer");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kAborted);
  EXPECT_NE(r.status().message().find("head is version 3"), std::string::npos) << r.status();
  EXPECT_EQ(store_->version_info(map_, {5, 5}, 2)->state, VersionState::kProposed);
  EXPECT_EQ(store_->current_revision(map_).value(), 2);

  auto rejected = store_->reject_version(map_, {5, 5}, 2, "reviewer", "stale");
  ASSERT_TRUE(rejected.ok()) << rejected.status();
  EXPECT_EQ(rejected->state, VersionState::kRejected);
  EXPECT_EQ(store_->version_info(map_, {5, 5}, 2)->state, VersionState::kRejected);
  EXPECT_EQ(store_->publish_version(map_, {5, 5}, 2, "reviewer").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->reject_version(map_, {5, 5}, 3, "reviewer", "no").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_TRUE(store_->list_proposed(map_)->empty());
  EXPECT_EQ(store_->current_revision(map_).value(), 2);
}

TEST_P(TileStoreConformanceTest, RollbackRestoresOldContentWithoutCopyingBytes) {
  const CommitRequest first = make_commit({2, 2}, std::nullopt, 1);
  auto v1 = store_->commit(map_, first);
  ASSERT_TRUE(v1.ok());
  ASSERT_TRUE(store_->commit(map_, make_commit({2, 2}, 1, 2)).ok());
  ASSERT_TRUE(store_->commit(map_, make_commit({2, 2}, 2, 3, 50, VersionState::kProposed)).ok());
  const auto blobs = count("tile_blobs");

  EXPECT_EQ(store_->rollback(map_, {2, 2}, 1, 1, "operator", "undo").status().code(), StatusCode::kAborted);
  EXPECT_EQ(store_->rollback(map_, {2, 2}, 3, 2, "operator", "undo").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->rollback(map_, {2, 2}, 2, 2, "operator", "undo").status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->rollback(map_, {2, 2}, 8, 2, "operator", "undo").status().code(), StatusCode::kNotFound);

  auto v4 = store_->rollback(map_, {2, 2}, 1, 2, "operator", "bad repair");
  ASSERT_TRUE(v4.ok()) << v4.status();
  EXPECT_EQ(v4->version, 4);
  EXPECT_EQ(v4->parent_version, 2);
  EXPECT_EQ(v4->rollback_of, 1);
  EXPECT_EQ(v4->state, VersionState::kPublished);
  EXPECT_EQ(v4->source, VersionSource::kManual);
  EXPECT_EQ(v4->author, "operator");
  EXPECT_EQ(v4->revision, 3);
  EXPECT_EQ(v4->content_hash, v1->content_hash);
  auto head = store_->read_head(map_, {2, 2});
  ASSERT_TRUE(head.ok()) << head.status();
  EXPECT_EQ(head->bytes, first.blob);
  EXPECT_EQ(count("tile_blobs"), blobs);  // deduplicated: no bytes copied

  auto history = store_->history(map_, {2, 2});
  ASSERT_TRUE(history.ok());
  ASSERT_EQ(history->size(), 4u);
  for (std::size_t i = 0; i < history->size(); ++i) EXPECT_EQ((*history)[i].version, static_cast<std::int64_t>(i + 1));
  EXPECT_EQ((*history)[2].state, VersionState::kProposed);
  EXPECT_EQ((*history)[3].rollback_of, 1);
  EXPECT_TRUE(store_->history(map_, {9, 9})->empty());
}

TEST_P(TileStoreConformanceTest, ChangesSinceListsPublicationsInRevisionOrder) {
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, std::nullopt, 1)).ok());                    // r1
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 1}, std::nullopt, 2)).ok());                    // r2
  ASSERT_TRUE(store_->commit(map_, make_commit({0, 0}, 1, 3, 50, VersionState::kProposed)).ok());  // -
  ASSERT_TRUE(store_->commit(map_, make_commit({1, 0}, std::nullopt, 4)).ok());                    // r3
  ASSERT_TRUE(store_->publish_version(map_, {0, 0}, 2, "reviewer").ok());                          // r4

  auto all = store_->changes_since(map_, 0, 100);
  ASSERT_TRUE(all.ok()) << all.status();
  const std::vector<std::pair<TileKey, std::int64_t>> want = {{{0, 0}, 1}, {{0, 1}, 1}, {{1, 0}, 1}, {{0, 0}, 2}};
  ASSERT_EQ(all->size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) {
    EXPECT_EQ((*all)[i].revision, static_cast<std::int64_t>(i + 1));
    EXPECT_EQ((*all)[i].key, want[i].first);
    EXPECT_EQ((*all)[i].version, want[i].second);
  }
  auto since2 = store_->changes_since(map_, 2, 100);
  ASSERT_EQ(since2->size(), 2u);
  EXPECT_EQ((*since2)[0].revision, 3);
  EXPECT_EQ(store_->changes_since(map_, 0, 1)->size(), 1u);
  EXPECT_TRUE(store_->changes_since(map_, 4, 100)->empty());
  EXPECT_TRUE(store_->changes_since(map_, 0, 0)->empty());
  EXPECT_EQ(store_->changes_since(map_, 0, std::numeric_limits<std::size_t>::max())->size(), 4u);
}

TEST_P(TileStoreConformanceTest, ListHeadsByKeyRangeUsesTheKeyIndex) {
  {
    auto batch = store_->begin_batch(map_);
    ASSERT_TRUE(batch.ok()) << batch.status();
    for (int ix = -5; ix < 5; ++ix)
      for (int iy = -5; iy < 5; ++iy) ASSERT_TRUE((*batch)->commit(make_commit({ix, iy}, std::nullopt, 7, 5)).ok());
    ASSERT_TRUE((*batch)->finish().ok());
  }
  auto box = store_->list_heads(map_, TileKeyRange{{-1, 2}, {1, 4}});
  ASSERT_TRUE(box.ok()) << box.status();
  std::vector<TileKey> keys;
  for (const auto& v : *box) keys.push_back(v.key);
  const std::vector<TileKey> want = {{-1, 2}, {-1, 3}, {-1, 4}, {0, 2}, {0, 3}, {0, 4}, {1, 2}, {1, 3}, {1, 4}};
  EXPECT_EQ(keys, want);
  EXPECT_EQ(store_->list_heads(map_, std::nullopt)->size(), 100u);
  EXPECT_TRUE(store_->list_heads(map_, TileKeyRange{{10, 10}, {20, 20}})->empty());
  EXPECT_EQ(store_->list_heads(map_, TileKeyRange{{1, 0}, {0, 0}}).status().code(), StatusCode::kInvalidArgument);

  // The query plan searches tile_heads' primary key instead of scanning it.
  const std::string plan = backend_->key_range_plan();
  for (const std::string& marker : backend_->key_range_plan_markers()) {
    EXPECT_NE(plan.find(marker), std::string::npos) << marker << " not in:\n" << plan;
  }
}

TEST_P(TileStoreConformanceTest, CorruptBlobInTheDatabaseIsDataLoss) {
  const CommitRequest req = make_commit({4, 4}, std::nullopt, 1, 200);
  ASSERT_TRUE(store_->commit(map_, req).ok());
  std::string bytes = backend_->stored_blob();
  ASSERT_EQ(bytes, req.blob);

  bytes[bytes.size() / 2] = static_cast<char>(bytes[bytes.size() / 2] ^ 0x10);  // one bit in the payload
  backend_->set_stored_blob(bytes);
  auto head = store_->read_head(map_, {4, 4});
  ASSERT_FALSE(head.ok());
  EXPECT_EQ(head.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(head.status().message().find("checksum"), std::string::npos) << head.status();
  EXPECT_EQ(store_->read_version(map_, {4, 4}, 1).status().code(), StatusCode::kDataLoss);

  backend_->set_stored_blob(req.blob.substr(0, req.blob.size() - 3));  // truncated
  EXPECT_EQ(store_->read_head(map_, {4, 4}).status().code(), StatusCode::kDataLoss);

  // Another tile's (intact) blob under this tile's row is caught too.
  backend_->set_stored_blob(make_blob({4, 5}, 200, 1));
  backend_->exec("UPDATE tile_versions SET blob_bytes = (SELECT length(bytes) FROM tile_blobs)");
  auto swapped = store_->read_head(map_, {4, 4});
  ASSERT_FALSE(swapped.ok());
  EXPECT_EQ(swapped.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(swapped.status().message().find("another tile"), std::string::npos) << swapped.status();
}

}  // namespace
}  // namespace fleetmap::testing
