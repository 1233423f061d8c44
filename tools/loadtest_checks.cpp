#include "tools/loadtest_checks.hpp"

#include <map>
#include <set>
#include <string>
#include <vector>

namespace fleetmap::tools::loadtest {

Result<json> get_json(Http& http, const std::string& path, const std::string& token) {
  std::string body;
  const int s = http.get(path, token, &body);
  if (s != 200) return Unavailable("GET " + path + " answered " + std::to_string(s) + ": " + body.substr(0, 200));
  json j = json::parse(body, nullptr, false);
  if (j.is_discarded()) return DataLoss("GET " + path + ": not JSON");
  return j;
}

Result<MapShape> read_shape(Http& http, const Target& t, const std::string& token) {
  MapShape shape;
  FLEETMAP_ASSIGN_OR_RETURN(const json map, get_json(http, t.api, token));
  shape.tile_size_m = map.value("tile_size_m", 20.0);
  shape.start_revision = map.value("current_revision", std::int64_t{0});
  FLEETMAP_ASSIGN_OR_RETURN(const json overview, get_json(http, t.api + "/overview", token));
  const json& ix = overview["ix"];
  const json& iy = overview["iy"];
  for (std::size_t i = 0; i < ix.size() && i < iy.size(); ++i) shape.tiles.push_back({ix[i], iy[i]});
  if (shape.tiles.empty()) return FailedPrecondition("map has no tiles to drive over");
  return shape;
}

// Each check appends what it found wrong; an empty list is a pass.
void check_commits(Http& http, const Target& t, const LoadOptions& o, RunState& state, const std::string& run_id,
                   std::vector<std::string>& violations) {
  for (const TileRef& key : state.committed_tiles) {
    auto history = get_json(http, tile_path(t, key) + "/history", o.operator_token);
    if (!history.ok()) {
      violations.push_back(history.status().message());
      continue;
    }
    const json& versions = history->contains("versions") ? (*history)["versions"] : *history;
    std::map<std::int64_t, int> seen;
    std::vector<std::pair<std::int64_t, std::pair<std::int64_t, std::optional<std::int64_t>>>> published;
    std::int64_t expect_version = 1;
    for (const json& v : versions) {
      const std::int64_t n = v.value("version", std::int64_t{0});
      if (n != expect_version) {
        violations.push_back("tile " + std::to_string(key.ix) + "," + std::to_string(key.iy) + ": version " +
                             std::to_string(n) + " where " + std::to_string(expect_version) + " was due");
      }
      expect_version = n + 1;
      ++seen[n];
      const auto acked = state.acked_commits[key].find(n);
      if (acked != state.acked_commits[key].end() && acked->second != v.value("content_hash", "")) {
        violations.push_back("tile " + std::to_string(key.ix) + "," + std::to_string(key.iy) + " version " +
                             std::to_string(n) + " has another content hash than acknowledged");
      }
      const std::string message = v.value("message", "");
      if (message.find("-stale") != std::string::npos && message.rfind(run_id, 0) == 0) {
        violations.push_back("a stale commit was stored: " + message);
      }
      if (v.value("state", "") == "published" && v["revision"].is_number_integer()) {
        std::optional<std::int64_t> parent;
        if (v["parent_version"].is_number_integer()) parent = v["parent_version"].get<std::int64_t>();
        published.push_back({v["revision"].get<std::int64_t>(), {n, parent}});
      }
    }
    for (const auto& [version, hash] : state.acked_commits[key]) {
      if (seen[version] != 1) {
        violations.push_back("acknowledged version " + std::to_string(version) + " of tile " + std::to_string(key.ix) +
                             "," + std::to_string(key.iy) + " appears " + std::to_string(seen[version]) + " times");
      }
    }
    for (const auto& [version, revision] : state.acked_revisions[key]) {
      const bool found = std::any_of(published.begin(), published.end(),
                                     [&](const auto& p) { return p.second.first == version && p.first == revision; });
      if (!found) violations.push_back("acknowledged publication of version " + std::to_string(version) + " missing");
    }
    std::sort(published.begin(), published.end());
    for (std::size_t i = 1; i < published.size(); ++i) {
      if (published[i].second.second != published[i - 1].second.first) {
        violations.push_back("tile " + std::to_string(key.ix) + "," + std::to_string(key.iy) + ": version " +
                             std::to_string(published[i].second.first) + " is not based on the previous head " +
                             std::to_string(published[i - 1].second.first));
      }
    }
  }
  // No answer (the connection or the server behind nginx died) is an unknown
  // outcome, not an answer; the history check above shows none was stored.
  for (const auto& [status, n] : state.stale_statuses) {
    if (status != 409 && !no_server_answer(status)) {
      violations.push_back(std::to_string(n) + " stale commits answered " + std::to_string(status) + " instead of 409");
    }
  }
}

void check_feed(Http& http, const Target& t, const LoadOptions& o, const MapShape& shape, RunState& state,
                std::vector<std::string>& violations, std::int64_t& end_revision) {
  std::int64_t since = shape.start_revision;
  std::set<std::pair<std::int64_t, std::pair<TileRef, std::int64_t>>> feed;
  for (int page = 0; page < 100000; ++page) {
    auto j = get_json(http, t.api + "/changes?since=" + std::to_string(since) + "&limit=500", o.robot_token);
    if (!j.ok()) {
      violations.push_back(j.status().message());
      return;
    }
    for (const json& c : (*j)["changes"]) {
      const std::int64_t rev = c.value("revision", std::int64_t{-1});
      if (rev != since + 1) {
        violations.push_back("change feed: revision " + std::to_string(rev) + " after " + std::to_string(since));
      }
      since = rev;
      feed.insert({rev, {TileRef{c.value("ix", 0), c.value("iy", 0)}, c.value("version", std::int64_t{0})}});
    }
    end_revision = since;
    if (!j->value("has_more", false)) break;
  }
  for (const auto& [key, versions] : state.acked_revisions) {
    for (const auto& [version, revision] : versions) {
      if (feed.count({revision, {key, version}}) == 0) {
        violations.push_back("change feed lacks revision " + std::to_string(revision) + " (tile " +
                             std::to_string(key.ix) + "," + std::to_string(key.iy) + " version " +
                             std::to_string(version) + ")");
      }
    }
  }
  for (const std::string& v : state.feed_violations) violations.push_back("robot feed poll: " + v);
}

void check_reports(Http& http, const Target& t, const LoadOptions& o, RunState& state, const std::string& run_id,
                   std::vector<std::string>& violations, std::uint64_t& acked_total) {
  auto validity = get_json(http, t.api + "/validity", o.robot_token);
  std::map<TileRef, json> evidence;
  if (validity.ok()) {
    for (const json& v : (*validity)["tiles"]) {
      evidence[{v.value("ix", 0), v.value("iy", 0)}] =
          json::parse(v.value("evidence_json", std::string("{}")), nullptr, false);
    }
  }
  for (const auto& [key, uids] : state.acked_reports) {
    acked_total += uids.size();
    std::map<std::string, int> stored;
    std::int64_t total_stored = 0;
    std::int64_t after = 0;
    for (int page = 0; page < 10000; ++page) {
      auto j = get_json(http,
                        t.api + "/reports?ix=" + std::to_string(key.ix) + "&iy=" + std::to_string(key.iy) +
                            "&after_id=" + std::to_string(after) + "&limit=1000",
                        o.robot_token);
      if (!j.ok()) {
        violations.push_back(j.status().message());
        break;
      }
      for (const json& r : (*j)["reports"]) {
        ++total_stored;
        const std::string uid = r.value("report_uid", "");
        if (uid.rfind(run_id, 0) == 0) ++stored[uid];
      }
      after = j->value("next_after_id", after);
      if (!j->value("has_more", false)) break;
    }
    for (const std::string& uid : uids) {
      if (stored[uid] != 1) {
        violations.push_back("report " + uid + " stored " + std::to_string(stored[uid]) + " times");
      }
    }
    const auto e = evidence.find(key);
    if (e == evidence.end() || !e->second.is_object() || !e->second.contains("reports")) {
      violations.push_back("tile " + std::to_string(key.ix) + "," + std::to_string(key.iy) +
                           " has acknowledged reports but no fused validity");
      continue;
    }
    const std::int64_t counted = e->second["reports"].value("total", std::int64_t{-1});
    if (counted != total_stored) {
      violations.push_back("tile " + std::to_string(key.ix) + "," + std::to_string(key.iy) + ": validity counts " +
                           std::to_string(counted) + " reports, the store holds " + std::to_string(total_stored));
    }
  }
}

}  // namespace fleetmap::tools::loadtest
