// What one `fleetmap loadtest` run shares between its fleet (cmd_loadtest.cpp)
// and the read-back of the server's state (loadtest_checks.cpp): the options,
// the per-worker tallies, the HTTP client, the map's shape and the
// acknowledged writes the checks hold the server to.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "tools/cli_args.hpp"

// After Eigen (through tools/cli_args.hpp): <resolv.h>, which httplib pulls in,
// defines a macro `_res` that clashes with Eigen's parameter names.
#include <httplib.h>

namespace fleetmap::tools::loadtest {

using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

struct LoadOptions {
  std::string server;
  std::string map;
  std::string robot_token;
  std::string operator_token;
  int robots = 10;
  int operators = 2;
  double duration_s = 10.0;
  int workers = 16;
  double query_period_s = 1.0;
  double report_period_s = 0.5;
  double feed_period_s = 5.0;
  double commit_period_s = 1.0;
  double radius_m = 60.0;
  double speed_mps = 5.0;
  int hot_tiles = 4;
  int server_pid = 0;
  std::vector<int> db_pids;  // database server processes (a postmaster: its backends too)
  unsigned seed = 1;
  bool json_out = false;
};

// --- measurements ---

struct RouteStats {
  std::vector<double> latency_ms;
  std::map<int, std::uint64_t> statuses;  // 0: no answer (connection error)
};

// Per-worker counters, merged once at the end (no lock on the hot path).
struct Tally {
  std::map<std::string, RouteStats> routes;
  double lag_sum_ms = 0;
  double lag_max_ms = 0;
  std::uint64_t events = 0;
  std::map<std::string, std::uint64_t> read_from;  // X-Fleetmap-Read-From of the answers: replica | primary
  void record(const std::string& route, int status, double ms) {
    RouteStats& r = routes[route];
    r.latency_ms.push_back(ms);
    ++r.statuses[status];
  }
  void merge(Tally& other) {
    for (auto& [name, r] : other.routes) {
      RouteStats& mine = routes[name];
      mine.latency_ms.insert(mine.latency_ms.end(), r.latency_ms.begin(), r.latency_ms.end());
      for (auto [status, n] : r.statuses) mine.statuses[status] += n;
    }
    for (auto [source, n] : other.read_from) read_from[source] += n;
    lag_sum_ms += other.lag_sum_ms;
    lag_max_ms = std::max(lag_max_ms, other.lag_max_ms);
    events += other.events;
  }
};

// --- HTTP ---

struct Target {
  std::string scheme_host_port;
  std::string api;  // "/api/v1/maps/<map>"
};

class Http {
 public:
  explicit Http(const std::string& server) : client_(server) {
    client_.set_keep_alive(true);
    client_.set_connection_timeout(5);
    client_.set_read_timeout(30);
    client_.set_write_timeout(30);
  }
  // Status 0 when no answer came (connection refused, reset, timeout).
  int get(const std::string& path, const std::string& token, std::string* body = nullptr,
          const std::string& if_none_match = "", std::string* etag = nullptr) {
    httplib::Headers h = headers(token);
    if (!if_none_match.empty()) h.emplace("If-None-Match", if_none_match);
    auto r = client_.Get(path, h);
    if (!r) return 0;
    note_revision(*r);
    note_read_source(*r);
    if (body != nullptr) *body = std::move(r->body);
    if (etag != nullptr) *etag = r->get_header_value("ETag");
    return r->status;
  }
  int post(const std::string& path, const std::string& token, const std::string& payload, const char* type,
           std::string* body) {
    auto r = client_.Post(path, headers(token), payload, type);
    if (!r) return 0;
    note_revision(*r);
    if (body != nullptr) *body = std::move(r->body);
    return r->status;
  }

  // Read-your-writes on a server that reads from a standby (docs/scale.md):
  // every request states the highest revision this client has seen.
  void raise_min_revision(std::int64_t revision) { min_revision_ = std::max(min_revision_, revision); }

  // Counts which store served each read (a server with a read replica says
  // so per answer), into `counts` (one per thread: no lock).
  void count_read_sources(std::map<std::string, std::uint64_t>* counts) { read_sources_ = counts; }

 private:
  httplib::Headers headers(const std::string& token) const {
    httplib::Headers h;
    if (!token.empty()) h.emplace("Authorization", "Bearer " + token);
    if (min_revision_ >= 0) h.emplace("X-Fleetmap-Min-Revision", std::to_string(min_revision_));
    return h;
  }
  void note_revision(const httplib::Response& r) {
    if (r.status < 200 || r.status >= 300 || !r.has_header("X-Fleetmap-Revision")) return;
    try {
      raise_min_revision(std::stoll(r.get_header_value("X-Fleetmap-Revision")));
    } catch (const std::exception&) {
      // A malformed header only costs read-your-writes, not the run.
    }
  }
  void note_read_source(const httplib::Response& r) {
    if (read_sources_ != nullptr && r.has_header("X-Fleetmap-Read-From")) {
      ++(*read_sources_)[r.get_header_value("X-Fleetmap-Read-From")];
    }
  }

  httplib::Client client_;
  std::int64_t min_revision_ = -1;
  std::map<std::string, std::uint64_t>* read_sources_ = nullptr;
};

inline double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// 0: no HTTP answer at all; 502/504: nginx found no server to answer.
inline bool no_server_answer(int status) { return status == 0 || status == 502 || status == 504; }

// --- the map and what the server acknowledged ---

struct TileRef {
  std::int32_t ix = 0;
  std::int32_t iy = 0;
  bool operator<(const TileRef& o) const { return std::tie(ix, iy) < std::tie(o.ix, o.iy); }
};

struct MapShape {
  double tile_size_m = 20.0;
  std::vector<TileRef> tiles;
  std::int64_t start_revision = 0;
};

// Shared by workers and operators; guarded by `mutex`.
struct RunState {
  std::mutex mutex;
  std::map<TileRef, std::set<std::string>> acked_reports;  // uids the server stored
  std::vector<std::string> feed_violations;
  // Acknowledged commits: tile -> (version -> content hash).
  std::map<TileRef, std::map<std::int64_t, std::string>> acked_commits;
  std::map<TileRef, std::map<std::int64_t, std::int64_t>> acked_revisions;  // published: version -> revision
  std::uint64_t commits_attempted = 0, commits_conflicted = 0, commits_unknown = 0, stale_sent = 0;
  std::map<int, std::uint64_t> stale_statuses;
  std::set<TileRef> committed_tiles;
};

inline std::string tile_path(const Target& t, TileRef k) {
  return t.api + "/tiles/" + std::to_string(k.ix) + "/" + std::to_string(k.iy);
}

}  // namespace fleetmap::tools::loadtest
