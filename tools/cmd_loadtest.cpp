// fleetmap loadtest --server URL --robots N --duration S [--operators K]:
// a simulated fleet against a running `fleetmap serve` (or a cluster behind
// nginx), then a check of the server's state against what it acknowledged.
//
// Robots are schedules, not threads: every robot's next action (window query
// with blob fetches, mismatch report, change-feed poll) is an event in one
// time-ordered queue that a bounded pool of workers (--workers, each with its
// own keep-alive connection) executes, so N = 1000 robots need 1000 small
// records, not 1000 blocked threads. When the pool cannot keep up, events run
// late; the report says how late (schedule lag), which is the saturation
// signal. Operators are K threads committing and publishing repairs on a
// small hot set of tiles, so some of them collide; each also sends one commit
// on a stale base now and then, which must be refused with 409.
//
// Invariants, read back from the server at the end (docs/scale.md):
//   every acknowledged commit is in its tile's history exactly once, with its
//   content hash; each tile's published versions form one unbroken chain
//   (each parent is the previous head); stale commits got 409 and nothing
//   else; the change feed from the start revision is complete (revisions
//   contiguous, every acknowledged publication in it) and ordered; every
//   acknowledged report is stored exactly once, and each reported tile's
//   validity evidence counts every stored report of that tile.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <queue>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "storage/tile_codec.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/loadtest_checks.hpp"
#include "tools/loadtest_run.hpp"
#include "tools/process_tree_sample.hpp"

namespace fleetmap::tools {
namespace {

using namespace loadtest;  // NOLINT(google-build-using-namespace): the run's shared types

// --- measurements ---

double percentile(std::vector<double>& v, double q) {
  if (v.empty()) return 0.0;
  const std::size_t i = std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
  return v[i];
}

// CPU and memory of a watched tree over the run; null when it was not
// sampled at both ends (no such process, or it died).
json watched_report(const ProcessTreeWatch& w, double wall_s) {
  if (!w.complete()) return json();
  return {{"pid", w.pid},
          {"processes_end", w.last.processes},
          {"processes_peak", w.peak_processes},
          {"cpu_s", w.cpu_s()},
          {"cpu_cores", w.cpu_s() / wall_s},
          {"rss_mib_end", w.last.rss_mib},
          {"rss_mib_peak", w.peak_rss_mib},
          {"pss_mib_end", w.last.pss_mib},
          {"pss_mib_peak", w.peak_pss_mib}};
}

// --- the fleet ---

struct Robot {
  int id = 0;
  double ax = 0, ay = 0, bx = 0, by = 0;  // the route: back and forth from a to b
  std::map<TileRef, std::string> etags;   // what the robot holds, by tile
  std::int64_t feed_since = 0;
  std::uint64_t report_seq = 0;
};

enum class Action { kQuery, kReport, kFeed };

struct Event {
  Clock::time_point due;
  int robot;
  Action action;
  bool operator>(const Event& o) const { return due > o.due; }
};

struct Position {
  double x, y;
};

Position robot_position(const Robot& r, double t_s, double speed) {
  const double dx = r.bx - r.ax, dy = r.by - r.ay;
  const double length = std::max(1.0, std::hypot(dx, dy));
  double s = std::fmod(t_s * speed, 2.0 * length);
  if (s > length) s = 2.0 * length - s;
  return {r.ax + dx * s / length, r.ay + dy * s / length};
}

TileRef tile_at(const MapShape& shape, Position p) {
  return {static_cast<std::int32_t>(std::floor(p.x / shape.tile_size_m)),
          static_cast<std::int32_t>(std::floor(p.y / shape.tile_size_m))};
}

class Fleet {
 public:
  Fleet(const LoadOptions& o, Target target, MapShape shape, std::string run_id)
      : o_(o), target_(std::move(target)), shape_(std::move(shape)), run_id_(std::move(run_id)) {
    std::mt19937 rng(o.seed);
    std::uniform_int_distribution<std::size_t> pick(0, shape_.tiles.size() - 1);
    for (int i = 0; i < o.robots; ++i) {
      Robot r;
      r.id = i;
      const TileRef a = shape_.tiles[pick(rng)], b = shape_.tiles[pick(rng)];
      r.ax = (a.ix + 0.5) * shape_.tile_size_m;
      r.ay = (a.iy + 0.5) * shape_.tile_size_m;
      r.bx = (b.ix + 0.5) * shape_.tile_size_m;
      r.by = (b.iy + 0.5) * shape_.tile_size_m;
      r.feed_since = shape_.start_revision;
      robots_.push_back(std::move(r));
    }
    // Staggered starts: the fleet does not act in lockstep.
    std::uniform_real_distribution<double> phase(0.0, 1.0);
    start_ = Clock::now();
    end_ = start_ + std::chrono::milliseconds(static_cast<std::int64_t>(o.duration_s * 1000));
    for (int i = 0; i < o.robots; ++i) {
      push({at(phase(rng) * o.query_period_s), i, Action::kQuery});
      push({at(phase(rng) * o.report_period_s), i, Action::kReport});
      push({at(phase(rng) * o.feed_period_s), i, Action::kFeed});
    }
    robot_locks_ = std::vector<std::mutex>(static_cast<std::size_t>(o.robots));
  }

  void run(Tally& total, RunState& state) {
    std::vector<Tally> tallies(static_cast<std::size_t>(o_.workers + o_.operators));
    std::vector<std::thread> threads;
    for (int w = 0; w < o_.workers; ++w) {
      threads.emplace_back([this, &tallies, &state, w] { work(tallies[static_cast<std::size_t>(w)], state); });
    }
    for (int k = 0; k < o_.operators; ++k) {
      threads.emplace_back(
          [this, &tallies, &state, k] { operate(k, tallies[static_cast<std::size_t>(o_.workers + k)], state); });
    }
    for (auto& t : threads) t.join();
    for (Tally& t : tallies) total.merge(t);
  }

  double elapsed_s() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }

 private:
  Clock::time_point at(double s) const {
    return start_ + std::chrono::microseconds(static_cast<std::int64_t>(s * 1e6));
  }
  void push(Event e) {
    std::lock_guard<std::mutex> lock(queue_mutex_);
    queue_.push(e);
    queue_cv_.notify_one();
  }

  void work(Tally& tally, RunState& state) {
    Http http(target_.scheme_host_port);
    http.count_read_sources(&tally.read_from);
    while (true) {
      Event e;
      {
        std::unique_lock<std::mutex> lock(queue_mutex_);
        while (true) {
          // The run ends on time: what a saturated pool did not reach by then
          // stays undone and shows as executed < offered in the report.
          if (queue_.empty() || queue_.top().due >= end_ || Clock::now() >= end_) return;
          if (queue_.top().due <= Clock::now()) break;
          queue_cv_.wait_until(lock, queue_.top().due);
        }
        e = queue_.top();
        queue_.pop();
      }
      const double lag = std::max(0.0, ms_since(e.due));
      tally.lag_sum_ms += lag;
      tally.lag_max_ms = std::max(tally.lag_max_ms, lag);
      ++tally.events;
      // One action per robot at a time (its tile cache is not shared).
      std::lock_guard<std::mutex> robot_lock(robot_locks_[static_cast<std::size_t>(e.robot)]);
      Robot& robot = robots_[static_cast<std::size_t>(e.robot)];
      double period = o_.query_period_s;
      switch (e.action) {
        case Action::kQuery: query(http, robot, tally); break;
        case Action::kReport:
          report(http, robot, tally, state);
          period = o_.report_period_s;
          break;
        case Action::kFeed:
          feed(http, robot, tally, state);
          period = o_.feed_period_s;
          break;
      }
      push({e.due + std::chrono::microseconds(static_cast<std::int64_t>(period * 1e6)), e.robot, e.action});
    }
  }

  // A window query around the robot, then the blobs of tiles it does not
  // hold yet (immutable version URLs) and a revalidation of the tile under it.
  void query(Http& http, Robot& robot, Tally& tally) {
    const Position p = robot_position(robot, elapsed_s(), o_.speed_mps);
    std::string body;
    auto t0 = Clock::now();
    const int status = http.get(target_.api + "/tiles?x=" + std::to_string(p.x) + "&y=" + std::to_string(p.y) +
                                    "&radius_m=" + std::to_string(o_.radius_m),
                                o_.robot_token, &body);
    tally.record("window_query", status, ms_since(t0));
    if (status != 200) return;
    const json j = json::parse(body, nullptr, false);
    if (!j.is_object() || !j.contains("tiles")) return;
    for (const json& tile : j["tiles"]) {
      const TileRef key{tile.value("ix", 0), tile.value("iy", 0)};
      const std::string hash = tile.value("content_hash", "");
      auto held = robot.etags.find(key);
      if (held != robot.etags.end() && held->second.find(hash) != std::string::npos) continue;
      t0 = Clock::now();
      std::string etag;
      const int s = http.get(tile.value("blob_url", ""), o_.robot_token, nullptr, "", &etag);
      tally.record("version_blob", s, ms_since(t0));
      if (s == 200) robot.etags[key] = etag;
    }
    const TileRef here = tile_at(shape_, p);
    auto held = robot.etags.find(here);
    if (held == robot.etags.end()) return;
    t0 = Clock::now();
    std::string etag;
    const int s = http.get(tile_path(target_, here) + "/blob", o_.robot_token, nullptr, held->second, &etag);
    tally.record(s == 304 ? "head_blob_304" : "head_blob", s, ms_since(t0));
    if (s == 200) held->second = etag;
  }

  void report(Http& http, Robot& robot, Tally& tally, RunState& state) {
    const Position p = robot_position(robot, elapsed_s(), o_.speed_mps);
    const TileRef key = tile_at(shape_, p);
    const std::string uid = run_id_ + "-r" + std::to_string(robot.id) + "-" + std::to_string(robot.report_seq++);
    const json r = {{"report_uid", uid},
                    {"ix", key.ix},
                    {"iy", key.iy},
                    {"robot_id", "loadtest-" + std::to_string(robot.id)},
                    {"observed_unix_ms", std::chrono::duration_cast<std::chrono::milliseconds>(
                                             std::chrono::system_clock::now().time_since_epoch())
                                             .count()},
                    {"points_in_tile", 500},
                    {"inlier_ratio", 0.9},
                    {"unexplained_ratio", 0.05}};
    // A retry after no answer is safe: report_uid makes it idempotent.
    for (int attempt = 0; attempt < 3; ++attempt) {
      std::string body;
      const auto t0 = Clock::now();
      const int s = http.post(target_.api + "/reports", o_.robot_token, r.dump(), "application/json", &body);
      tally.record("report", s, ms_since(t0));
      if (s == 200) {
        std::lock_guard<std::mutex> lock(state.mutex);
        state.acked_reports[key].insert(uid);
        return;
      }
      if (s != 0 && s != 502 && s != 503) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(100 << attempt));
    }
  }

  // Pages through the feed since the robot's last revision; each page must
  // continue exactly where the last ended (revisions are dense per map).
  void feed(Http& http, Robot& robot, Tally& tally, RunState& state) {
    for (int page = 0; page < 20; ++page) {
      std::string body;
      const auto t0 = Clock::now();
      const int s = http.get(target_.api + "/changes?since=" + std::to_string(robot.feed_since), o_.robot_token, &body);
      tally.record("changes", s, ms_since(t0));
      if (s != 200) return;
      const json j = json::parse(body, nullptr, false);
      if (!j.is_object()) return;
      std::int64_t expect = robot.feed_since + 1;
      for (const json& c : j.value("changes", json::array())) {
        const std::int64_t rev = c.value("revision", std::int64_t{-1});
        if (rev != expect) {
          std::lock_guard<std::mutex> lock(state.mutex);
          state.feed_violations.push_back("robot " + std::to_string(robot.id) + " expected revision " +
                                          std::to_string(expect) + ", got " + std::to_string(rev));
        }
        expect = rev + 1;
      }
      robot.feed_since = j.value("next_since", robot.feed_since);
      if (!j.value("has_more", false)) return;
    }
  }

  // An operator: repairs on the hot tiles, half published at once, half
  // proposed then published; every fifth round also a commit on a stale base.
  void operate(int k, Tally& tally, RunState& state) {
    Http http(target_.scheme_host_port);
    http.count_read_sources(&tally.read_from);
    std::mt19937 rng(o_.seed * 7919u + static_cast<unsigned>(k));
    const std::size_t hot =
        std::min<std::size_t>(static_cast<std::size_t>(std::max(1, o_.hot_tiles)), shape_.tiles.size());
    std::uniform_int_distribution<std::size_t> pick(0, hot - 1);
    for (std::uint64_t round = 0; Clock::now() < end_; ++round) {
      const auto next = Clock::now() + std::chrono::microseconds(static_cast<std::int64_t>(o_.commit_period_s * 1e6));
      const TileRef key = shape_.tiles[pick(rng)];
      commit_once(http, tally, state, key, k, round, /*stale=*/false, rng);
      if (round % 5 == 4) commit_once(http, tally, state, key, k, round, /*stale=*/true, rng);
      std::this_thread::sleep_until(std::min(next, end_));
    }
  }

  void commit_once(Http& http, Tally& tally, RunState& state, TileRef key, int k, std::uint64_t round, bool stale,
                   std::mt19937& rng) {
    std::string body;
    auto t0 = Clock::now();
    int s = http.get(tile_path(target_, key), o_.operator_token, &body);
    tally.record("operator_read", s, ms_since(t0));
    if (s != 200) return;
    const json head = json::parse(body, nullptr, false);
    const json& info = head.contains("head") ? head["head"] : head;
    const std::int64_t version = info.value("version", std::int64_t{0});
    if (version < 1 || (stale && version < 2)) return;
    std::string blob;
    t0 = Clock::now();
    s = http.get(tile_path(target_, key) + "/versions/" + std::to_string(version) + "/blob", o_.operator_token, &blob);
    tally.record("operator_read", s, ms_since(t0));
    if (s != 200) return;
    auto cloud = decode_tile(blob);
    if (!cloud.ok() || cloud->points.empty()) return;
    // A "repair": one point moved by a millimetre or two, so the content differs.
    std::uniform_int_distribution<std::size_t> which(0, cloud->points.size() - 1);
    cloud->points[which(rng)].z_m += 0.002f;
    auto encoded = encode_tile(*cloud);
    if (!encoded.ok()) return;
    const bool propose = !stale && round % 2 == 1;
    const std::int64_t based_on = stale ? version - 1 : version;
    const std::string path = tile_path(target_, key) + "/versions?based_on_version=" + std::to_string(based_on) +
                             "&state=" + (propose ? "proposed" : "published") + "&source=repair&message=" + run_id_ +
                             "-op" + std::to_string(k) + "-" + std::to_string(round) + (stale ? "-stale" : "");
    t0 = Clock::now();
    s = http.post(path, o_.operator_token, *encoded, "application/octet-stream", &body);
    tally.record(stale ? "commit_stale" : "commit", s, ms_since(t0));
    std::unique_lock<std::mutex> lock(state.mutex);
    state.committed_tiles.insert(key);
    ++state.commits_attempted;
    if (stale) {
      ++state.stale_sent;
      ++state.stale_statuses[s];
    }
    if (s == 409) ++state.commits_conflicted;
    if (no_server_answer(s)) ++state.commits_unknown;
    if (s != 201) return;
    const json v = json::parse(body, nullptr, false);
    const std::int64_t made = v.value("version", std::int64_t{0});
    state.acked_commits[key][made] = v.value("content_hash", "");
    if (v.contains("revision") && v["revision"].is_number_integer()) {
      state.acked_revisions[key][made] = v["revision"].get<std::int64_t>();
    }
    if (!propose) return;
    lock.unlock();
    t0 = Clock::now();
    std::string published;
    s = http.post(tile_path(target_, key) + "/versions/" + std::to_string(made) + "/publish", o_.operator_token, "",
                  "application/json", &published);
    tally.record("publish", s, ms_since(t0));
    lock.lock();
    if (s == 409) ++state.commits_conflicted;
    if (s != 200) return;
    const json p = json::parse(published, nullptr, false);
    if (p.contains("revision") && p["revision"].is_number_integer()) {
      state.acked_revisions[key][made] = p["revision"].get<std::int64_t>();
    }
  }

  const LoadOptions& o_;
  const Target target_;
  const MapShape shape_;
  const std::string run_id_;
  std::vector<Robot> robots_;
  std::vector<std::mutex> robot_locks_;
  Clock::time_point start_, end_;
  std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::priority_queue<Event, std::vector<Event>, std::greater<Event>> queue_;
};

// --- the run ---

// The robot actions the schedule asks for in the run (what an unsaturated
// pool executes).
std::uint64_t offered_events(const LoadOptions& o) {
  const double per_robot =
      o.duration_s / o.query_period_s + o.duration_s / o.report_period_s + o.duration_s / o.feed_period_s;
  return static_cast<std::uint64_t>(per_robot * o.robots);
}

// One line per database server process tree (text report).
void print_databases(const json& out) {
  if (!out.contains("databases")) return;
  for (const json& d : out["databases"]) {
    if (d.is_null()) {
      std::printf("database: not sampled (process missing at the start or the end)\n");
      continue;
    }
    std::printf(
        "database pid %d (%d processes, peak %d): %.2f CPU cores, PSS %.0f MiB (peak %.0f), RSS sum peak %.0f MiB\n",
        d["pid"].get<int>(), d["processes_end"].get<int>(), d["processes_peak"].get<int>(),
        d["cpu_cores"].get<double>(), d["pss_mib_end"].get<double>(), d["pss_mib_peak"].get<double>(),
        d["rss_mib_peak"].get<double>());
  }
}

Status run_loadtest(LoadOptions o) {
  if (o.robots < 1 || o.robots > 100000) return InvalidArgument("--robots must be within [1, 100000]");
  if (o.operators < 0 || o.operators > 64) return InvalidArgument("--operators must be within [0, 64]");
  if (o.workers < 1 || o.workers > 512) return InvalidArgument("--workers must be within [1, 512]");
  if (!(o.duration_s > 0 && o.duration_s <= 3600)) return InvalidArgument("--duration must be within (0, 3600] s");
  for (double p : {o.query_period_s, o.report_period_s, o.feed_period_s, o.commit_period_s}) {
    if (!(p >= 0.01 && p <= 3600)) return InvalidArgument("periods must be within [0.01, 3600] s");
  }
  for (int pid : o.db_pids) {
    if (pid <= 0) return InvalidArgument("--db-pid must be a process id");
  }
  if (o.server.rfind("http://", 0) != 0) return InvalidArgument("--server must be an http:// URL");
  if (o.robot_token.empty()) o.robot_token = token_or_environment("");
  if (o.operator_token.empty()) o.operator_token = o.robot_token;
  Target target{o.server, "/api/v1/maps/" + o.map};
  Http http(o.server);
  FLEETMAP_ASSIGN_OR_RETURN(const MapShape shape, read_shape(http, target, o.robot_token));
  const std::string run_id =
      "lt" + std::to_string(std::chrono::system_clock::now().time_since_epoch().count() % 100000000000LL);

  // The server first, then each database server: sampled as process trees.
  std::vector<ProcessTreeWatch> watched;
  if (o.server_pid > 0) watched.emplace_back(o.server_pid);
  for (int pid : o.db_pids) watched.emplace_back(pid);
  for (ProcessTreeWatch& w : watched) w.start();
  std::atomic<bool> sampling{true};
  std::thread sampler([&] {
    while (sampling.load()) {
      observe_all(watched);
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
  });
  RunState state;
  Tally tally;
  Fleet fleet(o, target, shape, run_id);
  fleet.run(tally, state);
  const double wall_s = fleet.elapsed_s();
  sampling = false;
  sampler.join();
  for (ProcessTreeWatch& w : watched) w.finish();

  std::vector<std::string> violations;
  std::int64_t end_revision = shape.start_revision;
  std::uint64_t acked_reports = 0;
  // The checks must see every acknowledged publication, also through a standby.
  for (const auto& [key, versions] : state.acked_revisions) {
    for (const auto& [version, revision] : versions) http.raise_min_revision(revision);
  }
  check_commits(http, target, o, state, run_id, violations);
  check_feed(http, target, o, shape, state, violations, end_revision);
  check_reports(http, target, o, state, run_id, violations, acked_reports);

  std::uint64_t requests = 0;
  json routes = json::object();
  std::map<int, std::uint64_t> errors;
  for (auto& [name, r] : tally.routes) {
    requests += r.latency_ms.size();
    json statuses = json::object();
    for (auto [status, n] : r.statuses) {
      statuses[std::to_string(status)] = n;
      if (status == 0 || status >= 500 || (status >= 400 && status != 409 && status != 404)) errors[status] += n;
    }
    routes[name] = {{"count", r.latency_ms.size()},
                    {"p50_ms", percentile(r.latency_ms, 0.5)},
                    {"p99_ms", percentile(r.latency_ms, 0.99)},
                    {"statuses", statuses}};
  }
  json errors_json = json::object();
  for (auto [status, n] : errors) errors_json[std::to_string(status)] = n;
  json out = {{"robots", o.robots},
              {"operators", o.operators},
              {"workers", o.workers},
              {"duration_s", wall_s},
              {"requests", requests},
              {"requests_per_s", static_cast<double>(requests) / wall_s},
              {"events", {{"offered", offered_events(o)}, {"executed", tally.events}}},
              {"schedule_lag_ms",
               {{"mean", tally.events ? tally.lag_sum_ms / static_cast<double>(tally.events) : 0.0},
                {"max", tally.lag_max_ms}}},
              {"routes", routes},
              {"errors_by_status", errors_json},
              {"reads_served_by", tally.read_from},
              {"commits",
               {{"attempted", state.commits_attempted},
                {"acknowledged",
                 [&] {
                   std::size_t n = 0;
                   for (auto& [k, v] : state.acked_commits) n += v.size();
                   return n;
                 }()},
                {"conflicts_409", state.commits_conflicted},
                {"stale_sent", state.stale_sent},
                {"unknown_outcome", state.commits_unknown}}},
              {"reports_acknowledged", acked_reports},
              {"revisions", {{"start", shape.start_revision}, {"end", end_revision}}},
              {"violations", violations},
              {"invariants_hold", violations.empty()}};
  std::size_t first_db = 0;
  if (o.server_pid > 0) {
    first_db = 1;
    if (json server = watched_report(watched[0], wall_s); !server.is_null()) out["server"] = server;
  }
  if (!o.db_pids.empty()) {
    out["databases"] = json::array();
    for (std::size_t i = first_db; i < watched.size(); ++i)
      out["databases"].push_back(watched_report(watched[i], wall_s));
  }
  if (o.json_out) {
    std::cout << out.dump(2) << "\n";
  } else {
    std::printf(
        "%d robots, %d operators, %.1f s: %llu requests, %.0f req/s; robot actions %llu of %llu offered, "
        "schedule lag mean %.1f ms, max %.0f ms\n",
        o.robots, o.operators, wall_s, static_cast<unsigned long long>(requests),
        static_cast<double>(requests) / wall_s, static_cast<unsigned long long>(tally.events),
        static_cast<unsigned long long>(offered_events(o)), out["schedule_lag_ms"]["mean"].get<double>(),
        tally.lag_max_ms);
    std::printf("%-16s %8s %9s %9s  statuses\n", "route", "count", "p50 ms", "p99 ms");
    for (auto& [name, r] : routes.items()) {
      std::printf("%-16s %8llu %9.2f %9.2f  %s\n", name.c_str(), r["count"].get<unsigned long long>(),
                  r["p50_ms"].get<double>(), r["p99_ms"].get<double>(), r["statuses"].dump().c_str());
    }
    if (out.contains("server")) {
      const json& v = out["server"];
      std::printf("server pid %d: %.2f CPU cores, RSS %.0f MiB (peak %.0f)\n", o.server_pid,
                  v["cpu_cores"].get<double>(), v["rss_mib_end"].get<double>(), v["rss_mib_peak"].get<double>());
    }
    print_databases(out);
    std::printf("commits %s\n", out["commits"].dump().c_str());
    if (!tally.read_from.empty()) std::printf("reads served by %s\n", out["reads_served_by"].dump().c_str());
    std::printf("invariants: %s\n", violations.empty() ? "hold" : "VIOLATED");
    for (const std::string& v : violations) std::printf("  %s\n", v.c_str());
  }
  if (!violations.empty()) return Aborted(std::to_string(violations.size()) + " invariant violations");
  return Status::Ok();
}

}  // namespace

void add_loadtest_command(CLI::App& app, CommandContext& ctx) {
  auto o = std::make_shared<LoadOptions>();
  CLI::App* cmd = app.add_subcommand("loadtest", "Drive a simulated fleet against a server and check its state");
  cmd->add_option("--server", o->server, "Server base URL (http://HOST:PORT)")->required();
  cmd->add_option("--map", o->map, "Map name")->required();
  cmd->add_option("--robots", o->robots, "Simulated robots")->capture_default_str();
  cmd->add_option("--operators", o->operators, "Operators committing repairs")->capture_default_str();
  cmd->add_option("--duration", o->duration_s, "Seconds of load")->capture_default_str();
  cmd->add_option("--workers", o->workers, "Connections executing the robots' schedule")->capture_default_str();
  cmd->add_option("--robot-token", o->robot_token, "Token of the robots (default $FLEETMAP_TOKEN)");
  cmd->add_option("--operator-token", o->operator_token, "Token of the operators (default: the robots')");
  cmd->add_option("--query-period", o->query_period_s, "Seconds between a robot's window queries")
      ->capture_default_str();
  cmd->add_option("--report-period", o->report_period_s, "Seconds between a robot's reports")->capture_default_str();
  cmd->add_option("--feed-period", o->feed_period_s, "Seconds between a robot's change-feed polls")
      ->capture_default_str();
  cmd->add_option("--commit-period", o->commit_period_s, "Seconds between an operator's commits")
      ->capture_default_str();
  cmd->add_option("--radius", o->radius_m, "Window query radius (m)")->capture_default_str();
  cmd->add_option("--hot-tiles", o->hot_tiles, "Tiles the operators share (collisions)")->capture_default_str();
  cmd->add_option("--server-pid", o->server_pid, "Process to sample CPU and RSS of (/proc)");
  cmd->add_option("--db-pid", o->db_pids,
                  "Database server process to sample with its children (a postmaster; repeat for a standby)");
  cmd->add_option("--seed", o->seed, "Routes and choices")->capture_default_str();
  cmd->add_flag("--json", o->json_out, "Print the report as JSON");
  cmd->callback([o, &ctx] {
    const Status s = run_loadtest(*o);
    if (!s.ok()) ctx.exit_code = report_failure("loadtest", s);
  });
}

}  // namespace fleetmap::tools
