// Pieces of the API that need no server: ETag matching, metrics exposition,
// PCD layout, bearer parsing and secrets, JSON round trips, the disk cache.
#include <cstring>
#include <filesystem>
#include <fstream>

#include "api/auth.hpp"
#include "api/internal/route_context.hpp"
#include "api/json_io.hpp"
#include "api/metrics.hpp"
#include "api/pcd_writer.hpp"
#include "api/tile_cache.hpp"
#include "api_test_support.hpp"

namespace fleetmap::api {
namespace {

TEST(IfNoneMatch, FollowsRfc9110) {
  const std::string tag = "\"abc\"";
  EXPECT_TRUE(internal::if_none_match_hits("\"abc\"", tag));
  EXPECT_TRUE(internal::if_none_match_hits("W/\"abc\"", tag));
  EXPECT_TRUE(internal::if_none_match_hits("\"x\", \"abc\"", tag));
  EXPECT_TRUE(internal::if_none_match_hits("*", tag));
  EXPECT_FALSE(internal::if_none_match_hits("\"abcd\"", tag));
  EXPECT_FALSE(internal::if_none_match_hits("abc", tag));
  EXPECT_FALSE(internal::if_none_match_hits("\"ab", tag));
  EXPECT_FALSE(internal::if_none_match_hits("", tag));
  EXPECT_EQ(internal::strong_etag("ff", "pcd-map"), "\"ff.pcd-map\"");
}

TEST(ServerMetrics, ExpositionHasCumulativeBuckets) {
  ServerMetrics m({"getTileBlob", "postReports"});
  m.observe_request(0, 200, 0.0003);
  m.observe_request(0, 200, 0.002);
  m.observe_request(0, 304, 0.02);
  m.observe_request(m.route_index("nope"), 404, 0.0001);
  m.add_commit_conflict();
  const std::string text = m.exposition();
  EXPECT_NE(text.find("fleetmap_http_requests_total{route=\"getTileBlob\",status=\"200\"} 2\n"), std::string::npos);
  EXPECT_NE(text.find("fleetmap_http_requests_total{route=\"unmatched\",status=\"404\"} 1\n"), std::string::npos);
  EXPECT_NE(text.find("fleetmap_http_request_duration_seconds_bucket{route=\"getTileBlob\",le=\"0.0005\"} 1\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("fleetmap_http_request_duration_seconds_bucket{route=\"getTileBlob\",le=\"0.0025\"} 2\n"),
            std::string::npos);
  EXPECT_NE(text.find("fleetmap_http_request_duration_seconds_bucket{route=\"getTileBlob\",le=\"+Inf\"} 3\n"),
            std::string::npos);
  EXPECT_NE(text.find("fleetmap_commit_conflicts_total 1\n"), std::string::npos);
  EXPECT_EQ(text.find("postReports\",status"), std::string::npos);  // no zero series
}

TEST(PcdWriter, BinaryLayoutInBothFrames) {
  TileCloud cloud;
  cloud.key = {2, -1};
  cloud.has_intensity = true;
  cloud.points = {{1.0f, 2.0f, 3.0f, 7.0f}, {19.5f, 0.25f, -1.0f, 0.0f}};
  const std::string map = write_pcd_binary(cloud, {40.0, -20.0, 0.0}, PcdFrame::kMap).value();
  EXPECT_NE(map.find("WIDTH 2\n"), std::string::npos);
  EXPECT_NE(map.find("POINTS 2\n"), std::string::npos);
  EXPECT_NE(map.find("VIEWPOINT 0 0 0 1 0 0 0\n"), std::string::npos);
  const std::size_t data = map.find("DATA binary\n") + 12;
  ASSERT_EQ(map.size() - data, 2u * 16u);
  float p[8];
  std::memcpy(p, map.data() + data, sizeof(p));
  EXPECT_FLOAT_EQ(p[0], 41.0f);
  EXPECT_FLOAT_EQ(p[1], -18.0f);
  EXPECT_FLOAT_EQ(p[2], 3.0f);
  EXPECT_FLOAT_EQ(p[3], 7.0f);
  EXPECT_FLOAT_EQ(p[4], 59.5f);
  const std::string tile = write_pcd_binary(cloud, {40.0, -20.0, 0.0}, PcdFrame::kTile).value();
  EXPECT_NE(tile.find("VIEWPOINT 40 -20 0 1 0 0 0\n"), std::string::npos);
  std::memcpy(p, tile.data() + tile.find("DATA binary\n") + 12, sizeof(p));
  EXPECT_FLOAT_EQ(p[0], 1.0f);
  EXPECT_FLOAT_EQ(p[4], 19.5f);
}

TEST(Auth, BearerParsingSecretsAndRoles) {
  EXPECT_EQ(*parse_bearer("Bearer abc"), "abc");
  EXPECT_EQ(*parse_bearer("bearer  abc "), "abc");
  EXPECT_EQ(parse_bearer("").status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(parse_bearer("Basic abc").status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(parse_bearer("Bearer ").status().code(), StatusCode::kUnauthenticated);
  auto a = generate_token_secret();
  auto b = generate_token_secret();
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->size(), 43u);  // 32 bytes base64url, unpadded
  EXPECT_NE(*a, *b);
  EXPECT_EQ(a->find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_"), std::string::npos);
  EXPECT_EQ(hash_token_secret("x"), sha256_hex("x"));
  EXPECT_TRUE(role_allows(Role::kAdmin, Role::kOperator));
  EXPECT_TRUE(role_allows(Role::kRobot, Role::kReader));
  EXPECT_FALSE(role_allows(Role::kRobot, Role::kOperator));
  EXPECT_TRUE(validate_token_name("robot-7.a_b").ok());
  EXPECT_FALSE(validate_token_name("bad name").ok());
  EXPECT_FALSE(validate_token_name("").ok());
}

TEST(JsonIo, VersionInfoAndReportsRoundTrip) {
  TileVersionInfo v;
  v.key = {-3, 4};
  v.version = 7;
  v.parent_version = 6;
  v.author = "alice";
  v.source = VersionSource::kRepair;
  v.state = VersionState::kPublished;
  v.content_hash = std::string(64, 'a');
  v.revision = 99;
  auto back = version_info_from_json(to_json(v));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->key, v.key);
  EXPECT_EQ(back->parent_version, 6);
  EXPECT_EQ(back->source, VersionSource::kRepair);
  EXPECT_EQ(back->revision, 99);
  EXPECT_FALSE(back->rollback_of.has_value());

  EXPECT_FALSE(report_from_json(nlohmann::json{{"ix", 0}, {"iy", 0}}).ok());  // no uid
  EXPECT_FALSE(report_from_json(nlohmann::json{{"report_uid", "a"}, {"ix", 1.5}, {"iy", 0}}).ok());
  EXPECT_FALSE(report_from_json(nlohmann::json{{"report_uid", "a"}, {"ix", 0}, {"iy", 0}, {"pose_std_m", -1}}).ok());
  EXPECT_FALSE(report_from_json(nlohmann::json{{"report_uid", "a"}, {"ix", 1 << 29}, {"iy", 0}}).ok());
  EXPECT_TRUE(report_from_json(nlohmann::json{{"report_uid", "a"}, {"ix", 0}, {"iy", 0}}).ok());
  EXPECT_EQ(parse_json("{").status().code(), StatusCode::kInvalidArgument);
}

TEST(DiskTileCache, ContentAddressedAtomicAndVerified) {
  testing::TempDir dir;
  auto cache = DiskTileCache::open(dir.file("c"));
  ASSERT_TRUE(cache.ok());
  const std::string blob = testing::make_blob({1, 2}, 10, 1);
  const std::string hash = sha256_hex(blob);
  EXPECT_EQ((*cache)->put_blob(std::string(64, '0'), blob).code(), StatusCode::kDataLoss);  // wrong name
  ASSERT_TRUE((*cache)->put_blob(hash, blob).ok());
  EXPECT_EQ(*(*cache)->get_blob(hash), blob);
  EXPECT_EQ((*cache)->get_blob(std::string(64, 'b')).status().code(), StatusCode::kNotFound);
  EXPECT_EQ((*cache)->get_blob("../../etc/passwd").status().code(), StatusCode::kInvalidArgument);
  {
    std::ofstream out(dir.file("c") + "/blobs/" + hash.substr(0, 2) + "/" + hash, std::ios::trunc);
    out << "flipped";
  }
  EXPECT_EQ((*cache)->get_blob(hash).status().code(), StatusCode::kDataLoss);
  EXPECT_FALSE((*cache)->has_blob(hash));  // the corrupt file was removed

  CachedHead head;
  head.info.key = {1, 2};
  head.info.version = 3;
  head.info.content_hash = hash;
  ASSERT_TRUE((*cache)->put_head("demo", head).ok());
  auto back = (*cache)->get_head("demo", {1, 2});
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->info.version, 3);
  EXPECT_EQ((*cache)->head_keys("demo"), (std::vector<TileKey>{{1, 2}}));
  EXPECT_FALSE((*cache)->put_head("../x", head).ok());
}

TEST(MemoryTileCache, EvictsLeastRecentlyUsedByBytes) {
  auto tile = [](TileKey k, std::size_t n) {
    auto t = std::make_shared<LoadedTile>();
    t->info.key = k;
    t->cloud.points.resize(n);
    return std::shared_ptr<const LoadedTile>(t);
  };
  const std::size_t one = MemoryTileCache::cost_bytes(*tile({0, 0}, 100));
  MemoryTileCache cache(2 * one);
  cache.put({0, 0}, tile({0, 0}, 100), {});
  cache.put({1, 0}, tile({1, 0}, 100), {});
  ASSERT_TRUE(cache.get({0, 0}).has_value());  // (0,0) becomes most recent
  cache.put({2, 0}, tile({2, 0}, 100), {});
  EXPECT_TRUE(cache.get({0, 0}).has_value());
  EXPECT_FALSE(cache.get({1, 0}).has_value());
  EXPECT_TRUE(cache.get({2, 0}).has_value());
  EXPECT_EQ(cache.bytes(), 2 * one);
  cache.put({3, 0}, tile({3, 0}, 1000), {});  // alone above budget: kept, others evicted
  EXPECT_EQ(cache.size(), 1u);
}

}  // namespace
}  // namespace fleetmap::api
