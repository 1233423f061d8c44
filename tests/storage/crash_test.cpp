// Nothing acknowledged is lost: a writer process is killed with SIGKILL in
// the middle of a stream of commits; every commit it acknowledged must be in
// the reopened database with the right content hash, and the file must pass
// PRAGMA integrity_check.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include "storage/sqlite_tile_store.hpp"
#include "tests/storage/store_test_util.hpp"

namespace fleetmap {
namespace {

struct Ack {
  TileKey key;
  std::int64_t version = 0;
  std::string content_hash;
};

// Starts the crash writer on `db`, reads acknowledgements until `kill_after`
// have arrived, SIGKILLs it, then drains what it wrote before dying.
std::vector<Ack> run_and_kill(const std::string& db, std::size_t kill_after) {
  int fds[2];
  EXPECT_EQ(::pipe(fds), 0);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(fds[1], STDOUT_FILENO);
    ::close(fds[0]);
    ::close(fds[1]);
    ::execl(FLEETMAP_CRASH_WRITER, FLEETMAP_CRASH_WRITER, db.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::close(fds[1]);
  std::vector<Ack> acks;
  std::string pending;
  bool killed = false;
  char buf[4096];
  while (true) {
    const ssize_t n = ::read(fds[0], buf, sizeof(buf));
    if (n <= 0) break;  // EOF: the writer is dead and its output drained
    pending.append(buf, static_cast<std::size_t>(n));
    std::size_t eol;
    while ((eol = pending.find('\n')) != std::string::npos) {
      std::istringstream line(pending.substr(0, eol));
      pending.erase(0, eol + 1);
      std::string word;
      Ack a;
      line >> word >> a.key.ix >> a.key.iy >> a.version >> a.content_hash;
      EXPECT_EQ(word, "ack");
      acks.push_back(a);
    }
    if (!killed && acks.size() >= kill_after) {
      ::kill(pid, SIGKILL);  // mid-stream: the writer is inside its next commit
      killed = true;
    }
  }
  ::close(fds[0]);
  int wstatus = 0;
  EXPECT_EQ(::waitpid(pid, &wstatus, 0), pid);
  EXPECT_TRUE(WIFSIGNALED(wstatus) && WTERMSIG(wstatus) == SIGKILL)
      << "the writer ended on its own (status " << wstatus << ") after " << acks.size() << " acks";
  EXPECT_TRUE(pending.empty()) << "partial line: " << pending;
  return acks;
}

TEST(SqliteTileStoreCrash, SigkillMidStreamLosesNoAcknowledgedCommit) {
  testing::TempDir dir;
  const std::string db = dir.file("crash.db");
  std::size_t total = 0;
  // Three rounds on the same file: each reopens a database left by a kill.
  for (std::size_t kill_after : {25u, 60u, 41u}) {
    const std::vector<Ack> acks = run_and_kill(db, kill_after);
    ASSERT_GE(acks.size(), kill_after);
    total += acks.size();

    SqliteStoreOptions options;
    options.path = db;
    auto store = SqliteTileStore::open(options);
    ASSERT_TRUE(store.ok()) << store.status();
    auto map = (*store)->map_info("crash");
    ASSERT_TRUE(map.ok()) << map.status();
    for (const Ack& a : acks) {
      auto v = (*store)->version_info(map->id, a.key, a.version);
      ASSERT_TRUE(v.ok()) << "acknowledged " << a.key << " v" << a.version << " lost: " << v.status();
      EXPECT_EQ(v->content_hash, a.content_hash);
      EXPECT_EQ(v->state, VersionState::kPublished);
      auto blob = (*store)->read_version(map->id, a.key, a.version);
      ASSERT_TRUE(blob.ok()) << blob.status();
      EXPECT_EQ(sha256_hex(blob->bytes), a.content_hash);
    }
    // Revisions are gap-free: every publication on disk is complete.
    const std::int64_t revision = (*store)->current_revision(map->id).value();
    EXPECT_GE(revision, static_cast<std::int64_t>(total));
    EXPECT_EQ((*store)->changes_since(map->id, 0, 1u << 20)->size(), static_cast<std::size_t>(revision));
    store->reset();
    EXPECT_EQ(testing::RawDb(db).text_rows("PRAGMA integrity_check"), "ok\n");
    EXPECT_EQ(testing::RawDb(db).text_rows("PRAGMA foreign_key_check"), "");
  }
}

}  // namespace
}  // namespace fleetmap
