// `fleetmap repair --server URL --token T` end to end: the real binary
// (FLEETMAP_BINARY_DIR/tools/fleetmap) rebuilds a tile of a short simulated
// run against a real server in this process and commits it over HTTP; a
// robot's token is refused before any work; a second repair of the tile from
// the same recording confirms the head the first one published; a server
// that is not there is a clear error. The rebuild uses the true poses
// (--pose-source trajectory) so that the test is about the wiring, in
// seconds, not about LOAM.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "api_test_support.hpp"
#include "tests/sim/cli_test_run.hpp"
#include "tools/sim/dataset_simulation.hpp"

namespace fleetmap::api {
namespace {

namespace fs = std::filesystem;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";

using sim::testing::read_text;
using sim::testing::run_command;
using sim::testing::short_cli_run;

// The 20 m tile under the robot halfway through the ground truth (TUM lines).
TileKey tile_halfway(const fs::path& tum) {
  std::ifstream in(tum);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line[0] != '#') lines.push_back(line);
  }
  EXPECT_FALSE(lines.empty());
  if (lines.empty()) return {};
  std::istringstream row(lines[lines.size() / 2]);
  double t = 0, x = 0, y = 0;
  row >> t >> x >> y;
  return {static_cast<std::int32_t>(std::floor(x / 20.0)), static_cast<std::int32_t>(std::floor(y / 20.0))};
}

TEST(RepairServerCli, CommitsThroughTheServerConfirmsARightHeadAndRefusesARobotToken) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  testing::TempDir dir;
  const fs::path dataset = fs::path(dir.path()) / "sim";
  auto sim = sim::run_simulation(short_cli_run(dataset.string()));
  ASSERT_TRUE(sim.ok()) << sim.status();
  // The store of tests/api (tokens per role), with the run's prior map beside its demo map.
  const std::string db = dir.file("map.db");
  testing::TestMap t = testing::make_test_map(db);
  ASSERT_EQ(run_command(kFleetmap.string() + " import --dataset " + dataset.string() + " --db " + db + " --map sim > " +
                        dir.file("import.txt") + " 2>&1"),
            0)
      << read_text(dir.file("import.txt"));
  ApiServerSettings settings;
  settings.cache_metadata_ttl_ms = 0;
  auto server = std::make_unique<testing::RunningServer>(t.store, settings);
  auto map = t.store->map_info("sim");
  ASSERT_TRUE(map.ok()) << map.status();
  const TileKey key = tile_halfway(dataset / "ground_truth.tum");
  auto head_before = t.store->head(map->id, key);
  ASSERT_TRUE(head_before.ok()) << "the route's tile " << key << " has no head: " << head_before.status();
  const std::int64_t revision_before = *t.store->current_revision(map->id);

  const std::string repair = kFleetmap.string() + " repair --dataset " + dataset.string() + " --map sim --tiles " +
                             std::to_string(key.ix) + "," + std::to_string(key.iy) + " --trajectory " +
                             (dataset / "ground_truth.tum").string() + " --pose-source trajectory --server ";

  // A robot's token: refused before the rebuild, in words, nothing written.
  const std::string refused = dir.file("refused.txt");
  EXPECT_EQ(run_command(repair + server->url() + " --token " + t.robot + " > " + refused + " 2>&1"), 1);
  EXPECT_NE(read_text(refused).find("needs the operator role"), std::string::npos) << read_text(refused);
  EXPECT_EQ(t.store->history(map->id, key)->size(), 1u);

  // The operator's token from the environment, as an operator runs it.
  const std::string out = dir.file("repair.json");
  ASSERT_EQ(run_command("FLEETMAP_TOKEN=" + t.op + " " + repair + server->url() + " --json > " + out + " 2>" +
                        dir.file("repair.err")),
            0)
      << read_text(dir.file("repair.err"));
  const auto report = nlohmann::json::parse(read_text(out));
  ASSERT_EQ(report["committed"].size(), 1u) << report.dump(2);
  const auto history = t.store->history(map->id, key);
  ASSERT_TRUE(history.ok());
  ASSERT_EQ(history->size(), 2u);
  const TileVersionInfo& v = history->back();
  EXPECT_EQ(v.source, VersionSource::kRepair);
  EXPECT_EQ(v.author, "alice");  // the operator token's name
  EXPECT_EQ(v.parent_version, head_before->version);
  const auto evidence = nlohmann::json::parse(v.evidence_json);
  EXPECT_TRUE(evidence.contains("heldout")) << v.evidence_json;
  EXPECT_TRUE(evidence.contains("gate")) << v.evidence_json;
  EXPECT_EQ(evidence["key"], nlohmann::json({key.ix, key.iy}));
  // Published when the gate passed (then it is in the change feed), proposed otherwise.
  auto changes = t.store->changes_since(map->id, revision_before, 10);
  ASSERT_TRUE(changes.ok());
  if (evidence["gate"]["publish"].get<bool>()) {
    EXPECT_EQ(v.state, VersionState::kPublished);
    ASSERT_EQ(changes->size(), 1u);
    EXPECT_EQ(changes->front().version, v.version);
  } else {
    EXPECT_EQ(v.state, VersionState::kProposed);
    EXPECT_TRUE(changes->empty());
  }

  // The tile is flagged again (say a false flag of the next robot's
  // detector) and repaired from the same recording: the rebuild is what the
  // head already is, so the head explains the recording as well and is
  // confirmed through the server instead of replaced (repair/head_confirmation.hpp).
  ASSERT_EQ(v.state, VersionState::kPublished) << "the gate held the rebuild back: " << v.evidence_json;
  TileValidity flag;
  flag.key = key;
  flag.score = 0.1;
  flag.flagged = true;
  ASSERT_TRUE(t.store->put_validity(map->id, flag).ok());
  const std::string again = dir.file("again.json");
  ASSERT_EQ(run_command("FLEETMAP_TOKEN=" + t.op + " " + repair + server->url() + " --json > " + again + " 2>" +
                        dir.file("again.err")),
            0)
      << read_text(dir.file("again.err"));
  const auto confirmed = nlohmann::json::parse(read_text(again));
  ASSERT_EQ(confirmed["confirmed"].size(), 1u) << confirmed.dump(2);
  EXPECT_EQ(confirmed["confirmed"][0]["key"], nlohmann::json({key.ix, key.iy}));
  EXPECT_EQ(confirmed["confirmed"][0]["version"], v.version);
  EXPECT_TRUE(confirmed["committed"].empty()) << confirmed.dump(2);
  EXPECT_EQ(t.store->history(map->id, key)->size(), 2u);  // nothing committed
  const auto validity = t.store->validity(map->id, key);
  ASSERT_TRUE(validity.ok()) << validity.status();
  EXPECT_FALSE(validity->flagged);
  EXPECT_DOUBLE_EQ(validity->score, 1.0);
  const auto recorded = nlohmann::json::parse(validity->evidence_json);
  EXPECT_EQ(recorded["source"], "repair");
  EXPECT_EQ(recorded["outcome"], "confirmed");
  EXPECT_EQ(recorded["tile_version"], v.version);
  EXPECT_EQ(recorded["author"], "alice");
  EXPECT_EQ(recorded["evidence"]["head"]["confirm"], true) << validity->evidence_json;

  // No server any more: a clear error, no report of success.
  const std::string url = server->url();
  server.reset();
  const std::string gone = dir.file("gone.txt");
  EXPECT_EQ(run_command("FLEETMAP_TOKEN=" + t.op + " " + repair + url + " > " + gone + " 2>&1"), 1);
  EXPECT_NE(read_text(gone).find("UNAVAILABLE"), std::string::npos) << read_text(gone);
  EXPECT_NE(read_text(gone).find("unreachable"), std::string::npos) << read_text(gone);
  EXPECT_EQ(t.store->history(map->id, key)->size(), 2u);
}

// Issue 17: a stored message may hold any bytes a client sent; the
// operator's `tiles ls --json` must still print valid JSON (U+FFFD for them).
TEST(TilesCli, JsonOutputSurvivesInvalidUtf8InAStoredMessage) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  testing::TempDir dir;
  const std::string db = dir.file("map.db");
  testing::TestMap t = testing::make_test_map(db);
  CommitRequest c;
  c.key = {0, 0};
  c.based_on_version = 1;
  c.blob = testing::make_blob(c.key, 50, 2);
  c.point_count = 50;
  c.author = "alice";
  c.message = "fixed \xff\xfe the wall";
  ASSERT_TRUE(t.store->commit(t.map.id, c).ok());
  t.store.reset();
  const std::string out = dir.file("ls.json");
  ASSERT_EQ(run_command(kFleetmap.string() + " tiles ls --db " + db + " --map demo --json > " + out + " 2>&1"), 0)
      << read_text(out);
  const auto j = nlohmann::json::parse(read_text(out), nullptr, false);
  ASSERT_TRUE(j.is_object()) << read_text(out);
  bool found = false;
  for (const auto& tile : j["tiles"]) {
    if (tile["version"] == 2) found = tile["message"] == "fixed \xEF\xBF\xBD\xEF\xBF\xBD the wall";
  }
  EXPECT_TRUE(found) << read_text(out);
}

}  // namespace
}  // namespace fleetmap::api
