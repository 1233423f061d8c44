// The access log (api/access_log.hpp): every line is one JSON object, hostile
// paths included, nothing is lost when many threads log, and flush() makes
// everything logged so far visible in the file.
#include <fstream>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "api/access_log.hpp"
#include "api_test_support.hpp"

namespace fleetmap::api {
namespace {

std::vector<std::string> read_lines(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

TEST(AccessLog, EscapesEveryStringIntoValidJson) {
  std::string out;
  append_json_escaped(out, std::string("a\"b\\c\n\t\x01\x7f") + "\xc3\xa9" + "\xff" + "\xe2\x82" + "z");
  // é stays, 0xff and the truncated 3-byte sequence become U+FFFD.
  EXPECT_EQ(out, "a\\\"b\\\\c\\n\\t\\u0001\\u007f\xc3\xa9\\ufffd\\ufffd\\ufffdz");
  const auto parsed = nlohmann::json::parse("\"" + out + "\"");
  EXPECT_EQ(parsed.get<std::string>().substr(0, 3), "a\"b");
  std::string surrogate;
  append_json_escaped(surrogate, "\xed\xa0\x80");  // an encoded UTF-16 surrogate is not UTF-8
  EXPECT_EQ(surrogate, "\\ufffd\\ufffd\\ufffd");
}

TEST(AccessLog, LinesFromManyThreadsAreCompleteAndFlushed) {
  testing::TempDir dir;
  const std::string path = dir.file("access.log");
  auto log = AccessLog::open(path);
  ASSERT_TRUE(log.ok()) << log.status();
  const std::string method = "GET", remote = "127.0.0.1", author = "robot-7";
  constexpr int kThreads = 4, kPerThread = 3000;  // > 64 KiB: the writer thread wakes on size too
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < kPerThread; ++i) {
        const std::string p = "/api/v1/maps/demo/tiles/" + std::to_string(t) + "/" + std::to_string(i) + "/blob\"\xff";
        AccessLogEntry e;
        e.method = &method;
        e.path = &p;
        e.remote_addr = &remote;
        e.route = "getTileBlob";
        e.author = i % 2 ? &author : nullptr;
        e.status = 200;
        e.body_bytes = static_cast<std::uint64_t>(i);
        e.duration_ms = 0.25;
        (*log)->log(e);
      }
    });
  }
  for (auto& t : threads) t.join();
  (*log)->flush();
  const auto lines = read_lines(path);
  ASSERT_EQ(lines.size(), static_cast<std::size_t>(kThreads * kPerThread));
  std::vector<int> per_thread(kThreads, 0);
  for (const std::string& line : lines) {
    const auto j = nlohmann::json::parse(line);  // throws (fails the test) on a torn line
    EXPECT_EQ(j["method"], "GET");
    EXPECT_EQ(j["route"], "getTileBlob");
    EXPECT_EQ(j["status"], 200);
    EXPECT_DOUBLE_EQ(j["duration_ms"].get<double>(), 0.25);
    const std::string p = j["path"];
    ASSERT_EQ(p.substr(p.size() - 4), "\"\xef\xbf\xbd");  // the quote escaped, 0xff replaced
    ++per_thread[p[24] - '0'];
    EXPECT_EQ(j.contains("token"), j["bytes"].get<int>() % 2 == 1);
  }
  for (int n : per_thread) EXPECT_EQ(n, kPerThread);
}

TEST(AccessLog, DestructorWritesWhatIsLeftAndOffWritesNothing) {
  testing::TempDir dir;
  const std::string path = dir.file("a.log");
  {
    auto log = AccessLog::open(path);
    ASSERT_TRUE(log.ok());
    const std::string m = "POST", p = "/x";
    AccessLogEntry e;
    e.method = &m;
    e.path = &p;
    e.status = 201;
    (*log)->log(e);
  }
  const auto lines = read_lines(path);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(nlohmann::json::parse(lines[0])["status"], 201);
  EXPECT_EQ(nlohmann::json::parse(lines[0])["remote"], "");

  auto off = AccessLog::open("off");
  ASSERT_TRUE(off.ok());
  AccessLogEntry e;
  (*off)->log(e);
  (*off)->flush();
  EXPECT_FALSE(AccessLog::open(dir.file("no/such/dir/a.log")).ok());
}

}  // namespace
}  // namespace fleetmap::api
