// `fleetmap migrate` as an operator runs it: a copy stopped half way
// (--stop-after-batches stands in for a kill) exits non-zero and says how to
// resume; the same command again finishes, verified, with the counts of the
// source. Backend coverage (SQLite <-> PostgreSQL) is in
// tests/storage/store_migration_test.cpp.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "storage/sqlite_tile_store.hpp"
#include "storage/tile_codec.hpp"
#include "tests/sim/cli_test_run.hpp"

namespace fleetmap {
namespace {

namespace fs = std::filesystem;
using sim::testing::read_text;
using sim::testing::run_command;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";

fs::path scratch_dir() {
  // One directory per test: ctest runs the cases as parallel processes.
  const fs::path dir = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "migrate_cli" /
                       ::testing::UnitTest::GetInstance()->current_test_info()->name();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

void make_source(const std::string& path, int tiles) {
  SqliteStoreOptions options;
  options.path = path;
  auto store = SqliteTileStore::open(options);
  ASSERT_TRUE(store.ok()) << store.status();
  MapInfo info;
  info.name = "district";
  const MapId map = (*store)->create_map(info).value().id;
  for (int i = 0; i < tiles; ++i) {
    TileCloud cloud;
    cloud.key = {i, -i};
    cloud.points.push_back({1.0f + 0.01f * static_cast<float>(i), 2.0f, 0.5f, 0.0f});
    CommitRequest r;
    r.key = cloud.key;
    r.blob = encode_tile(cloud).value();
    r.point_count = 1;
    r.author = "survey";
    ASSERT_TRUE((*store)->commit(map, r).ok());
  }
}

TEST(MigrateCli, StoppedCopyResumesAndVerifies) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dir = scratch_dir();
  const std::string from = (dir / "from.db").string();
  const std::string to = (dir / "to.db").string();
  make_source(from, 9);
  const std::string base = kFleetmap.string() + " migrate --from " + from + " --to sqlite:" + to + " --batch-rows 2";
  const fs::path log = dir / "stopped.txt";
  EXPECT_NE(run_command(base + " --stop-after-batches 2 > " + log.string() + " 2>&1"), 0);
  EXPECT_NE(read_text(log).find("run the same migration again to resume"), std::string::npos) << read_text(log);

  const fs::path out = dir / "resumed.json";
  ASSERT_EQ(run_command(base + " --json > " + out.string() + " 2>&1"), 0) << read_text(out);
  const auto j = nlohmann::json::parse(read_text(out));
  EXPECT_TRUE(j["verified"].get<bool>());
  EXPECT_GT(j["resumed_stages"].get<int>(), 0);
  EXPECT_EQ(j["sent"]["versions"].get<int>(), 9 - 2 * 2);  // two batches of two had committed
  EXPECT_EQ(j["destination"]["maps"][0]["versions"].get<int>(), 9);
  EXPECT_EQ(j["destination"]["maps"][0]["revision"].get<int>(), 9);
  EXPECT_EQ(j["destination"]["sha256"], j["source"]["sha256"]);
}

TEST(MigrateCli, RefusesAMissingSource) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dir = scratch_dir();
  const fs::path log = dir / "missing.txt";
  EXPECT_NE(run_command(kFleetmap.string() + " migrate --from " + (dir / "nope.db").string() + " --to " +
                        (dir / "to.db").string() + " > " + log.string() + " 2>&1"),
            0);
  EXPECT_NE(read_text(log).find("does not exist"), std::string::npos) << read_text(log);
  EXPECT_FALSE(fs::exists(dir / "nope.db"));
}

}  // namespace
}  // namespace fleetmap
