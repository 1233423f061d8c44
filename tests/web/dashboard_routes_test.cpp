// The routes behind the dashboard, over a real server and SQLite store: the
// page's files (embedded bundle and the --assets DIR override, with ETags,
// caching and no way out of the folder), the compact tile overview with
// validity joined, and the operator's validity override.
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "../api/api_test_support.hpp"
#include "storage/sha256.hpp"

namespace fleetmap::api {
namespace {

using nlohmann::json;
using testing::RunningServer;
using testing::TempDir;

void write_file(const std::string& path, const std::string& text) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  std::ofstream(path, std::ios::binary) << text;
}

class DashboardRoutesTest : public ::testing::Test {
 protected:
  void SetUp() override { map_ = testing::make_test_map(dir_.file("map.db")); }
  void start(const std::string& assets_dir = {}) {
    ApiServerSettings s;
    s.threads = 4;
    s.assets_dir = assets_dir;
    server_ = std::make_unique<RunningServer>(map_.store, s);
  }
  static json body(const httplib::Result& res) { return json::parse(res->body); }

  TempDir dir_;
  testing::TestMap map_;
  std::unique_ptr<RunningServer> server_;
};

TEST_F(DashboardRoutesTest, EmbeddedDashboardIsServedAtRootWithCachingHeaders) {
  start();
  auto c = server_->client();
  // Bodies as sent: each request names the encodings it accepts.
  c.set_decompress(false);
  const httplib::Headers identity = {{"Accept-Encoding", "identity"}};
  auto res = c.Get("/", identity);
  ASSERT_TRUE(res);
#if FLEETMAP_DASHBOARD_BUILT
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_EQ(res->get_header_value("Cache-Control"), "no-cache");
  EXPECT_NE(res->get_header_value("Content-Security-Policy").find("default-src 'self'"), std::string::npos);
  const std::string etag = res->get_header_value("ETag");
  EXPECT_EQ(etag, "\"" + sha256_hex(res->body) + "\"");
  EXPECT_NE(res->body.find("operator dashboard"), std::string::npos);
  // No CDN: every script, stylesheet and icon is ours (or inline).
  EXPECT_FALSE(std::regex_search(res->body, std::regex("(src|href)=\"(https?:)?//")));

  auto again = c.Get("/", {{"If-None-Match", etag}, {"Accept-Encoding", "identity"}});
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 304);
  EXPECT_TRUE(again->body.empty());

  std::smatch js;
  ASSERT_TRUE(std::regex_search(res->body, js, std::regex("/assets/app-[A-Z0-9]+\\.js"))) << res->body;
  auto script = c.Get(js.str(), identity);
  ASSERT_TRUE(script);
  ASSERT_EQ(script->status, 200);
  EXPECT_EQ(script->get_header_value("Content-Type"), "application/javascript; charset=utf-8");
  EXPECT_TRUE(script->get_header_value("Content-Encoding").empty());  // the client asked for none
  EXPECT_EQ(script->get_header_value("ETag"), "\"" + sha256_hex(script->body) + "\"");
  // Pre-compressed variants, each its own representation (ETag), chosen by Accept-Encoding.
  for (const auto& [accept, coding] : std::vector<std::pair<std::string, std::string>>{
           {"gzip, deflate, br", "br"}, {"gzip", "gzip"}, {"br;q=0, gzip;q=0.5", "gzip"}, {"identity", ""}}) {
    auto variant = c.Get(js.str(), {{"Accept-Encoding", accept}});
    ASSERT_TRUE(variant) << accept;
    ASSERT_EQ(variant->status, 200) << accept;
    EXPECT_EQ(variant->get_header_value("Content-Encoding"), coding) << accept;
    EXPECT_EQ(variant->get_header_value("Vary"), "Accept-Encoding");
    if (!coding.empty()) {
      EXPECT_LT(variant->body.size(), script->body.size() / 2) << accept;
      EXPECT_EQ(variant->get_header_value("ETag"), "\"" + sha256_hex(script->body) + "." + coding + "\"");
    }
  }
  EXPECT_EQ(script->get_header_value("Cache-Control"), "public, max-age=31536000, immutable");
  EXPECT_EQ(script->get_header_value("X-Content-Type-Options"), "nosniff");
  EXPECT_GT(script->body.size(), 10000u);  // three.js is in the bundle
  std::smatch css;
  ASSERT_TRUE(std::regex_search(res->body, css, std::regex("/assets/app-[A-Z0-9]+\\.css")));
  auto style = c.Get(css.str());
  ASSERT_TRUE(style);
  EXPECT_EQ(style->status, 200);
  EXPECT_EQ(style->get_header_value("Content-Type"), "text/css; charset=utf-8");
#else
  EXPECT_EQ(res->status, 404);
  EXPECT_NE(res->body.find("was not built"), std::string::npos) << res->body;
#endif
  auto missing = c.Get("/assets/nope-1234.js");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  // The API is unaffected by the routes at /.
  auto health = c.Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
}

TEST_F(DashboardRoutesTest, AssetsDirectoryOverrideServesFilesAndNothingOutsideIt) {
  const std::string root = dir_.file("site");
  write_file(root + "/index.html", "<!doctype html><title>dev build</title>");
  write_file(root + "/assets/app.js", "console.log('dev');");
  write_file(root + "/assets/notes.bin", "no known type");
  write_file(root + "/assets/.hidden.js", "hidden");
  write_file(dir_.file("secret.txt"), "outside the assets folder");
  std::filesystem::create_symlink(dir_.file("secret.txt"), root + "/assets/leak.txt");
  start(root);
  auto c = server_->client();

  auto res = c.Get("/");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(res->body, "<!doctype html><title>dev build</title>");
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/html; charset=utf-8");

  res = c.Get("/assets/app.js");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(res->body, "console.log('dev');");
  EXPECT_EQ(res->get_header_value("Content-Type"), "application/javascript; charset=utf-8");
  EXPECT_EQ(res->get_header_value("ETag"), "\"" + sha256_hex("console.log('dev');") + "\"");
  EXPECT_EQ(res->get_header_value("Cache-Control"), "no-cache");  // a dev folder changes
  auto not_modified = c.Get("/assets/app.js", {{"If-None-Match", res->get_header_value("ETag")}});
  ASSERT_TRUE(not_modified);
  EXPECT_EQ(not_modified->status, 304);

  // An edit is seen without a restart, under a new ETag.
  write_file(root + "/assets/app.js", "console.log('edited');");
  auto edited = c.Get("/assets/app.js", {{"If-None-Match", res->get_header_value("ETag")}});
  ASSERT_TRUE(edited);
  EXPECT_EQ(edited->status, 200);
  EXPECT_EQ(edited->body, "console.log('edited');");

  for (const char* path : {"/assets/../../secret.txt", "/assets/%2e%2e/%2e%2e/secret.txt", "/assets/..%2f..%2fsecret.txt",
                           "/assets/.hidden.js", "/assets/notes.bin", "/../secret.txt", "/secret.txt"}) {
    auto r = c.Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_GE(r->status, 400) << path;
    EXPECT_EQ(r->body.find("outside the assets folder"), std::string::npos) << path;
  }
  // A symlink that points out of the folder is refused, not followed.
  auto leak = c.Get("/assets/leak.txt");
  ASSERT_TRUE(leak);
  EXPECT_EQ(leak->status, 400);
  EXPECT_EQ(leak->body.find("outside the assets folder"), std::string::npos);
}

TEST_F(DashboardRoutesTest, MissingAssetsDirectoryFailsAtStartup) {
  ApiServerSettings s;
  s.assets_dir = dir_.file("no-such-dir");
  s.access_log = "off";
  ApiServer server(map_.store, s);
  const Status bound = server.bind();
  EXPECT_EQ(bound.code(), StatusCode::kNotFound) << bound;
}

TEST_F(DashboardRoutesTest, OverviewJoinsValidityAndProposalsInColumns) {
  // Validity for two tiles, one flagged; a proposed version of a third.
  ASSERT_TRUE(map_.store->put_validity(map_.map.id, TileValidity{{1, 1}, 0.2, true, "{}", 1}).ok());
  ASSERT_TRUE(map_.store->put_validity(map_.map.id, TileValidity{{3, 2}, 0.9, false, "{}", 1}).ok());
  CommitRequest proposal;
  proposal.key = {2, 0};
  proposal.based_on_version = 1;
  proposal.blob = testing::make_blob(proposal.key, 50, 9);
  proposal.point_count = 50;
  proposal.author = "repair-bot";
  proposal.source = VersionSource::kRepair;
  proposal.state = VersionState::kProposed;
  ASSERT_TRUE(map_.store->commit(map_.map.id, proposal).ok());
  start();
  auto c = server_->client(map_.reader);

  auto res = c.Get("/api/v1/maps/demo/overview");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const json j = body(res);
  ASSERT_EQ(j["count"], 12);
  EXPECT_EQ(j["flagged_count"], 1);
  EXPECT_EQ(j["proposed_count"], 1);
  EXPECT_EQ(j["tile_size_m"], 20.0);
  EXPECT_EQ(j["extent_m"], json({{"min_x", 0.0}, {"min_y", 0.0}, {"max_x", 80.0}, {"max_y", 60.0}}));
  for (const char* column : {"ix", "iy", "version", "revision", "point_count", "score", "flagged", "proposed"}) {
    ASSERT_EQ(j[column].size(), 12u) << column;
  }
  std::set<std::pair<int, int>> keys;
  for (std::size_t i = 0; i < 12; ++i) {
    const int ix = j["ix"][i], iy = j["iy"][i];
    keys.insert({ix, iy});
    EXPECT_EQ(j["version"][i], 1);
    EXPECT_EQ(j["point_count"][i], 200);
    if (ix == 1 && iy == 1) {
      EXPECT_DOUBLE_EQ(j["score"][i].get<double>(), 0.2);
      EXPECT_EQ(j["flagged"][i], 1);
    } else if (ix == 3 && iy == 2) {
      EXPECT_DOUBLE_EQ(j["score"][i].get<double>(), 0.9);
      EXPECT_EQ(j["flagged"][i], 0);
    } else {
      EXPECT_TRUE(j["score"][i].is_null()) << ix << "," << iy;
    }
    EXPECT_EQ(j["proposed"][i], ix == 2 && iy == 0 ? 1 : 0);
  }
  EXPECT_EQ(keys.size(), 12u);

  // A box: x in [25, 45], y in [5, 15] covers tiles ix 1..2, iy 0.
  res = c.Get("/api/v1/maps/demo/overview?min_x=25&min_y=5&max_x=45&max_y=15");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(body(res)["count"], 2);
  EXPECT_EQ(body(res)["ix"], json({1, 2}));

  for (const char* bad : {"/api/v1/maps/demo/overview?min_x=0&min_y=0&max_x=10",
                          "/api/v1/maps/demo/overview?min_x=10&min_y=0&max_x=0&max_y=10",
                          "/api/v1/maps/demo/overview?min_x=a&min_y=0&max_x=10&max_y=10"}) {
    auto r = c.Get(bad);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << bad;
  }
  // Reads need a token here.
  auto anonymous = server_->client().Get("/api/v1/maps/demo/overview");
  ASSERT_TRUE(anonymous);
  EXPECT_EQ(anonymous->status, 401);
}

TEST_F(DashboardRoutesTest, EmptyMapOverviewHasNoExtent) {
  MapInfo info;
  info.name = "empty";
  info.origin = {31.0, 121.0, 0.0};
  ASSERT_TRUE(map_.store->create_map(info).ok());
  start();
  auto res = server_->client(map_.reader).Get("/api/v1/maps/empty/overview");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  EXPECT_EQ(body(res)["count"], 0);
  EXPECT_TRUE(body(res)["extent_m"].is_null());
  EXPECT_TRUE(body(res)["ix"].empty());
}

TEST_F(DashboardRoutesTest, OperatorSetsValidityAndIsRecordedAsItsAuthor) {
  start();
  const std::string path = "/api/v1/maps/demo/tiles/2/1/validity";
  const std::string verdict = R"({"score": 0.0, "flagged": true, "reason": "building demolished"})";
  auto reader = server_->client(map_.reader).Put(path, verdict, "application/json");
  ASSERT_TRUE(reader);
  EXPECT_EQ(reader->status, 403);
  auto robot = server_->client(map_.robot).Put(path, verdict, "application/json");
  ASSERT_TRUE(robot);
  EXPECT_EQ(robot->status, 403);

  auto op = server_->client(map_.op);
  auto res = op.Put(path, verdict, "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  auto stored = map_.store->validity(map_.map.id, {2, 1});
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_DOUBLE_EQ(stored->score, 0.0);
  EXPECT_TRUE(stored->flagged);
  const json evidence = json::parse(stored->evidence_json);
  EXPECT_EQ(evidence["source"], "operator");
  EXPECT_EQ(evidence["author"], "alice");
  EXPECT_EQ(evidence["reason"], "building demolished");
  EXPECT_GT(stored->updated_unix_ms, 0);

  for (const char* bad : {"", "[]", R"({"score": 1.5, "flagged": false})", R"({"score": 0.5})",
                          R"({"score": "high", "flagged": false})", R"({"score": 0.5, "flagged": 1})"}) {
    auto r = op.Put(path, bad, "application/json");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << bad;
  }
  auto unknown = op.Put("/api/v1/maps/demo/tiles/40/40/validity", verdict, "application/json");
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->status, 404);
}

}  // namespace
}  // namespace fleetmap::api
