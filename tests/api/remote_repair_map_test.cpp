// The repair engine's commit path through a real server (`fleetmap repair
// --server`): a rebuilt tile is proposed with its evidence, the gated publish
// reaches the change feed, a conflict is re-validated and retried on the new
// head, writes without the operator role are refused in words, and a server
// that goes away leaves nothing half done; a head the repair found right is
// confirmed through the server.
#include "api/remote_repair_map.hpp"

#include <nlohmann/json.hpp>

#include "api_test_support.hpp"
#include "repair/repair_commit.hpp"

namespace fleetmap::api {
namespace {

using testing::RunningServer;
using testing::TempDir;

class RemoteRepairMapTest : public ::testing::Test {
 protected:
  void SetUp() override {
    map_ = testing::make_test_map(dir_.file("map.db"));
    ApiServerSettings s;
    s.threads = 4;
    // Some tests write into the store behind the server's back (another
    // operator on another server of the fleet) and expect the next request
    // to see it.
    s.cache_metadata_ttl_ms = 0;
    server_ = std::make_unique<RunningServer>(map_.store, s);
  }

  RemoteRepairMapSettings settings(const std::string& token) const {
    RemoteRepairMapSettings s;
    s.server_url = server_->url();
    s.map_name = "demo";
    s.token = token;
    s.connect_timeout_s = 0.3;
    s.request_timeout_s = 2.0;
    s.backoff_initial_s = 0.01;
    s.backoff_max_s = 0.05;
    return s;
  }

  std::unique_ptr<RemoteRepairMap> connect(const std::string& token) {
    auto m = RemoteRepairMap::connect(settings(token));
    EXPECT_TRUE(m.ok()) << m.status();
    return m.ok() ? std::move(*m) : nullptr;
  }

  RepairCommitRequest repair_of(TileKey key, std::int64_t based_on, bool publish) const {
    RepairCommitRequest r;
    r.key = key;
    r.cloud = testing::make_cloud(key, 300, 9);
    r.based_on_version = based_on;
    r.author = "ignored-by-the-server";
    r.message = "repair from sim_pass1 (gate passed)";
    r.evidence_json = R"({"seam_step_m": 0.012, "heldout": {"sweeps": 12}})";
    r.publish = publish;
    return r;
  }

  nlohmann::json get_json(const std::string& path) const {
    auto c = server_->client(map_.reader);
    auto res = c.Get(path.c_str());
    EXPECT_TRUE(res);
    if (!res) return {};
    EXPECT_EQ(res->status, 200) << res->body;
    return nlohmann::json::parse(res->body);
  }

  // Another operator's commit, straight into the store (another server of the fleet).
  void commit_by_bob(TileKey key, std::int64_t based_on, std::size_t points, unsigned seed) const {
    CommitRequest c;
    c.key = key;
    c.based_on_version = based_on;
    c.blob = testing::make_blob(key, points, seed);
    c.point_count = points;
    c.author = "bob";
    const auto committed = map_.store->commit(map_.map.id, c);
    ASSERT_TRUE(committed.ok()) << committed.status();
  }

  std::size_t versions_in_store(TileKey key) const {
    auto h = map_.store->history(map_.map.id, key);
    EXPECT_TRUE(h.ok());
    return h.ok() ? h->size() : 0;
  }

  TempDir dir_;
  testing::TestMap map_;
  std::unique_ptr<RunningServer> server_;
};

TEST_F(RemoteRepairMapTest, ProposesWithEvidenceAndTheGatedPublishReachesTheChangeFeed) {
  auto remote = connect(map_.op);
  ASSERT_TRUE(remote);
  ASSERT_TRUE(remote->check_can_commit().ok());
  EXPECT_EQ(remote->token_name(), "alice");
  EXPECT_EQ(remote->info().name, "demo");
  const TileKey key{1, 1};
  auto head = remote->head(key);
  ASSERT_TRUE(head.ok()) << head.status();
  ASSERT_TRUE(head->has_value());
  EXPECT_EQ((*head)->version, 1);
  const std::int64_t revision_before = get_json("/api/v1/maps/demo")["current_revision"].get<std::int64_t>();

  auto out = commit_repair(*remote, repair_of(key, 1, /*publish=*/true));
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ(out->proposed.version, 2);
  EXPECT_EQ(out->proposed.state, VersionState::kProposed);
  EXPECT_EQ(out->proposed.source, VersionSource::kRepair);
  EXPECT_EQ(out->proposed.author, "alice");  // the token's name, not the request's
  ASSERT_TRUE(out->published.has_value()) << out->publish_error;
  ASSERT_TRUE(out->published->revision.has_value());

  // The fleet sees it through the change feed, as a repair by alice.
  const nlohmann::json changes = get_json("/api/v1/maps/demo/changes?since=" + std::to_string(revision_before));
  ASSERT_EQ(changes["changes"].size(), 1u) << changes.dump();
  const nlohmann::json& change = changes["changes"][0];
  EXPECT_EQ(change["ix"], 1);
  EXPECT_EQ(change["iy"], 1);
  EXPECT_EQ(change["version"], 2);
  EXPECT_EQ(change["source"], "repair");
  EXPECT_EQ(change["state"], "published");
  EXPECT_EQ(change["author"], "alice");
  // The evidence travelled intact, with the head it replaced.
  const nlohmann::json evidence = nlohmann::json::parse(change["evidence_json"].get<std::string>());
  EXPECT_DOUBLE_EQ(evidence["seam_step_m"].get<double>(), 0.012);
  EXPECT_EQ(evidence["heldout"]["sweeps"], 12);
  EXPECT_EQ(evidence["replaces_version"], 1);
  EXPECT_EQ(change["message"], "repair from sim_pass1 (gate passed)");

  // A failed gate: proposed for an operator, the head and the feed unchanged.
  auto held = commit_repair(*remote, repair_of({2, 1}, 1, /*publish=*/false));
  ASSERT_TRUE(held.ok()) << held.status();
  EXPECT_FALSE(held->published.has_value());
  const nlohmann::json proposed = get_json("/api/v1/maps/demo/proposed");
  ASSERT_EQ(proposed["versions"].size(), 1u);
  EXPECT_EQ(proposed["versions"][0]["ix"], 2);
  EXPECT_EQ(proposed["versions"][0]["source"], "repair");
  EXPECT_EQ(map_.store->head(map_.map.id, {2, 1})->version, 1);
  EXPECT_EQ(get_json("/api/v1/maps/demo/changes?since=" + std::to_string(revision_before))["changes"].size(), 1u);
}

TEST_F(RemoteRepairMapTest, AConflictIsRevalidatedAndRetriedOnTheNewHead) {
  auto remote = connect(map_.op);
  ASSERT_TRUE(remote);
  const TileKey key{2, 0};
  // The repair read v1; meanwhile another operator publishes v2.
  CommitRequest other;
  other.key = key;
  other.based_on_version = 1;
  other.blob = testing::make_blob(key, 150, 4);
  other.point_count = 150;
  other.author = "bob";
  other.source = VersionSource::kManual;
  ASSERT_TRUE(map_.store->commit(map_.map.id, other).ok());

  RepairCommitRequest r = repair_of(key, 1, /*publish=*/true);
  r.max_retries = 0;
  auto refused = commit_repair(*remote, r);
  ASSERT_EQ(refused.status().code(), StatusCode::kAborted);
  EXPECT_NE(refused.status().message().find("head is now v2 (by bob)"), std::string::npos) << refused.status();
  EXPECT_EQ(versions_in_store(key), 2u);  // nothing written

  r.max_retries = 1;
  std::vector<std::int64_t> revalidated_on;
  r.revalidate = [&](const std::optional<TileVersionInfo>& new_head) -> Result<RepairRevalidation> {
    EXPECT_TRUE(new_head.has_value());
    revalidated_on.push_back(new_head ? new_head->version : -1);
    // The gate, judged again on the map as it now is, still passes.
    return RepairRevalidation{R"({"seam_step_m": 0.02, "gate": {"publish": true}})", true};
  };
  auto retried = commit_repair(*remote, r);
  ASSERT_TRUE(retried.ok()) << retried.status();
  EXPECT_EQ(revalidated_on, std::vector<std::int64_t>{2});
  EXPECT_TRUE(retried->revalidated);
  EXPECT_EQ(retried->conflict_retries, 1);
  ASSERT_TRUE(retried->replaced_version.has_value());
  EXPECT_EQ(*retried->replaced_version, 2);
  ASSERT_TRUE(retried->published.has_value()) << retried->publish_error;
  EXPECT_EQ(map_.store->head(map_.map.id, key)->version, 3);
  const nlohmann::json evidence = nlohmann::json::parse(retried->proposed.evidence_json);
  EXPECT_DOUBLE_EQ(evidence["seam_step_m"].get<double>(), 0.02);  // the re-validation's figures
  EXPECT_EQ(evidence["revalidated_on_version"], 2);
  EXPECT_EQ(evidence["replaces_version"], 2);
  EXPECT_EQ(evidence["conflict_retries"], 1);

  // A re-validation whose gate now fails commits the repair as proposed only.
  RepairCommitRequest again = repair_of(key, 2, /*publish=*/true);
  again.revalidate = [](const std::optional<TileVersionInfo>&) -> Result<RepairRevalidation> {
    return RepairRevalidation{R"({"gate": {"publish": false}})", false};
  };
  auto held = commit_repair(*remote, again);
  ASSERT_TRUE(held.ok()) << held.status();
  EXPECT_FALSE(held->published.has_value());
  EXPECT_EQ(held->proposed.parent_version, 3);
  EXPECT_EQ(map_.store->head(map_.map.id, key)->version, 3);
}

// `fleetmap repair --db` and `--server` share commit_repair: the same
// conflict on the store itself ends the same way.
TEST_F(RemoteRepairMapTest, TheStoreItselfAnswersAConflictAlike) {
  auto local = StoreRepairMap::open(map_.store, "demo", "map.db");
  ASSERT_TRUE(local.ok()) << local.status();
  EXPECT_EQ((*local)->describe(), "map 'demo' in store map.db");
  auto remote = connect(map_.op);
  ASSERT_TRUE(remote);
  // Both repairs read v1 of their tile; another commit moves each head to v2.
  for (const TileKey key : {TileKey{0, 2}, TileKey{1, 2}}) {
    commit_by_bob(key, 1, 120, 5);
  }
  const auto revalidate = [](const std::optional<TileVersionInfo>&) -> Result<RepairRevalidation> {
    return RepairRevalidation{R"({"seam_step_m": 0.02})", true};
  };
  RepairCommitRequest r = repair_of({0, 2}, 1, true);
  r.author = "alice";
  r.revalidate = revalidate;
  auto on_store = commit_repair(**local, r);
  r.key = {1, 2};
  r.cloud = testing::make_cloud(r.key, 300, 9);
  auto on_server = commit_repair(*remote, r);
  ASSERT_TRUE(on_store.ok()) << on_store.status();
  ASSERT_TRUE(on_server.ok()) << on_server.status();
  for (const RepairCommitOutcome* o : {&*on_store, &*on_server}) {
    EXPECT_EQ(o->conflict_retries, 1);
    EXPECT_TRUE(o->revalidated);
    EXPECT_EQ(o->replaced_version, 2);
    EXPECT_EQ(o->proposed.parent_version, 2);
    EXPECT_EQ(o->proposed.author, "alice");
    ASSERT_TRUE(o->published.has_value());
    EXPECT_EQ(o->published->version, 3);
    EXPECT_EQ(nlohmann::json::parse(o->proposed.evidence_json)["revalidated_on_version"], 2);
  }
}

TEST_F(RemoteRepairMapTest, WritesWithoutTheOperatorRoleAreRefusedInWords) {
  const TileKey key{0, 0};
  // A robot token may read (and report) but not commit: refused before any work...
  auto robot = connect(map_.robot);
  ASSERT_TRUE(robot);
  const Status robot_check = robot->check_can_commit();
  EXPECT_EQ(robot_check.code(), StatusCode::kPermissionDenied);
  EXPECT_NE(robot_check.message().find("'robot-7' has the robot role"), std::string::npos) << robot_check;
  EXPECT_NE(robot_check.message().find("needs the operator role"), std::string::npos) << robot_check;
  // ...and by the server if it is tried anyway.
  auto robot_commit = commit_repair(*robot, repair_of(key, 1, true));
  EXPECT_EQ(robot_commit.status().code(), StatusCode::kPermissionDenied);
  EXPECT_NE(robot_commit.status().message().find("needs the operator role"), std::string::npos)
      << robot_commit.status();

  auto reader = connect(map_.reader);
  ASSERT_TRUE(reader);
  EXPECT_EQ(reader->check_can_commit().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(commit_repair(*reader, repair_of(key, 1, true)).status().code(), StatusCode::kPermissionDenied);

  // No token: this server does not even serve reads anonymously.
  auto anonymous = RemoteRepairMap::connect(settings(""));
  EXPECT_EQ(anonymous.status().code(), StatusCode::kUnauthenticated) << anonymous.status();
  // A revoked (unknown) token, likewise.
  auto unknown = RemoteRepairMap::connect(settings("not-a-token"));
  EXPECT_EQ(unknown.status().code(), StatusCode::kUnauthenticated) << unknown.status();

  EXPECT_EQ(versions_in_store(key), 1u);  // nothing was written
}

TEST_F(RemoteRepairMapTest, AnonymousWriteOnAnOpenServerIsRefusedInWords) {
  server_.reset();
  ApiServerSettings s;
  s.open_reads = true;
  server_ = std::make_unique<RunningServer>(map_.store, s);
  auto anonymous = connect("");
  ASSERT_TRUE(anonymous);
  const Status check = anonymous->check_can_commit();
  EXPECT_EQ(check.code(), StatusCode::kUnauthenticated);
  EXPECT_NE(check.message().find("--token"), std::string::npos) << check;
  auto commit = commit_repair(*anonymous, repair_of({0, 0}, 1, true));
  EXPECT_EQ(commit.status().code(), StatusCode::kUnauthenticated);
  EXPECT_NE(commit.status().message().find("operator token"), std::string::npos) << commit.status();
  EXPECT_EQ(versions_in_store({0, 0}), 1u);
}

TEST_F(RemoteRepairMapTest, ReadsSeeTheServersCurrentHeadsAndFlags) {
  auto remote = connect(map_.reader);
  ASSERT_TRUE(remote);
  const TileKey key{3, 2};
  auto first = remote->tiles().fetch(key);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ((*first)->info.version, 1);

  // The head moves on the server: the next read is the new head, not a cached one.
  commit_by_bob(key, 1, 80, 2);
  auto second = remote->tiles().fetch(key);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ((*second)->info.version, 2);
  EXPECT_EQ((*second)->cloud.points.size(), 80u);
  EXPECT_EQ((*remote->head(key))->version, 2);
  EXPECT_FALSE(remote->head({40, 40})->has_value());  // no such tile: no head, not an error
  EXPECT_TRUE(remote->verify_reads_current().ok());

  TileValidity v;
  v.key = {1, 2};
  v.score = 0.2;
  v.flagged = true;
  ASSERT_TRUE(map_.store->put_validity(map_.map.id, v).ok());
  auto flagged = remote->flagged();
  ASSERT_TRUE(flagged.ok()) << flagged.status();
  ASSERT_EQ(flagged->size(), 1u);
  EXPECT_EQ(flagged->front().key, (TileKey{1, 2}));
}

TEST_F(RemoteRepairMapTest, AServerThatGoesAwayLeavesNothingHalfDone) {
  auto remote = connect(map_.op);
  ASSERT_TRUE(remote);
  ASSERT_TRUE(remote->check_can_commit().ok());
  ASSERT_TRUE(remote->tiles().fetch({0, 1}).ok());
  auto first = commit_repair(*remote, repair_of({0, 1}, 1, true));
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_TRUE(first->published.has_value());

  server_->stop();
  // A tile read now is answered from the client's memory at best: flagged.
  (void)remote->tiles().fetch({0, 1});
  const Status reads = remote->verify_reads_current();
  EXPECT_EQ(reads.code(), StatusCode::kUnavailable);
  EXPECT_NE(reads.message().find("not against the current heads"), std::string::npos) << reads;

  const auto started = std::chrono::steady_clock::now();
  auto second = commit_repair(*remote, repair_of({1, 0}, 1, true));
  EXPECT_EQ(second.status().code(), StatusCode::kUnavailable);
  // The commit got no answer and the history could not be read: said so, with where to look.
  EXPECT_NE(second.status().message().find("commit of tile 1,0"), std::string::npos) << second.status();
  EXPECT_NE(second.status().message().find("unknown"), std::string::npos) << second.status();
  EXPECT_LT(std::chrono::steady_clock::now() - started, std::chrono::seconds(5));  // no hang

  // What the store holds: the first repair published, the second not there.
  EXPECT_EQ(map_.store->head(map_.map.id, {0, 1})->version, 2);
  EXPECT_EQ(map_.store->head(map_.map.id, {0, 1})->source, VersionSource::kRepair);
  EXPECT_EQ(versions_in_store({1, 0}), 1u);
}

// RemoteRepairMap::confirm_head through the real route: the flag clears, the
// server attributes it to the token, and the evidence comes back whole; a
// head that moved is kAborted with the head now; no head is kNotFound; a
// reader may not confirm; evidence that is not an object is never sent.
TEST_F(RemoteRepairMapTest, AConfirmedHeadRoundTripsAndAMovedHeadIsAborted) {
  const TileKey key{2, 1};
  TileValidity flag;
  flag.key = key;
  flag.score = 0.2;
  flag.flagged = true;
  ASSERT_TRUE(map_.store->put_validity(map_.map.id, flag).ok());
  auto remote = connect(map_.op);
  ASSERT_TRUE(remote);
  ASSERT_TRUE(remote->check_can_commit().ok());
  ASSERT_EQ(remote->flagged()->size(), 1u);

  const std::string evidence = R"({"head": {"confirm": true, "heldout": {"tile_inlier_fraction": 0.95}}})";
  auto confirmed = remote->confirm_head(key, 1, "ignored-by-the-server", evidence);
  ASSERT_TRUE(confirmed.ok()) << confirmed.status();
  EXPECT_EQ(confirmed->key, key);
  EXPECT_FALSE(confirmed->flagged);
  EXPECT_DOUBLE_EQ(confirmed->score, 1.0);
  const nlohmann::json e = nlohmann::json::parse(confirmed->evidence_json);
  EXPECT_EQ(e["author"], "alice");
  EXPECT_EQ(e["tile_version"], 1);
  EXPECT_EQ(e["evidence"], nlohmann::json::parse(evidence));
  // What the store holds is what came back, and the flag list knows it.
  auto stored = map_.store->validity(map_.map.id, key);
  ASSERT_TRUE(stored.ok());
  EXPECT_FALSE(stored->flagged);
  EXPECT_EQ(stored->evidence_json, confirmed->evidence_json);
  EXPECT_TRUE(remote->flagged()->empty());

  // The head moves (another operator) before the next confirmation lands.
  commit_by_bob(key, 1, 90, 4);
  auto moved = remote->confirm_head(key, 1, "repair", evidence);
  EXPECT_EQ(moved.status().code(), StatusCode::kAborted) << moved.status();
  EXPECT_NE(moved.status().message().find("the head is now v2"), std::string::npos) << moved.status();

  EXPECT_EQ(remote->confirm_head({40, 40}, 1, "repair", evidence).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(remote->confirm_head(key, 2, "repair", "[1]").status().code(), StatusCode::kInvalidArgument);
  auto reader = connect(map_.reader);
  ASSERT_TRUE(reader);
  auto refused = reader->confirm_head(key, 2, "repair", evidence);
  EXPECT_EQ(refused.status().code(), StatusCode::kPermissionDenied) << refused.status();
  EXPECT_EQ(map_.store->validity(map_.map.id, key)->evidence_json, confirmed->evidence_json);  // nothing else written
}

TEST_F(RemoteRepairMapTest, ConnectingToNoServerIsAClearError) {
  const RemoteRepairMapSettings s = settings(map_.op);
  server_.reset();  // nothing listens on its port now
  auto m = RemoteRepairMap::connect(s);
  EXPECT_EQ(m.status().code(), StatusCode::kUnavailable) << m.status();
  EXPECT_NE(m.status().message().find("unreachable"), std::string::npos) << m.status();
}

}  // namespace
}  // namespace fleetmap::api
