// Write endpoints: mismatch reports (robot role), commits, publish/reject and
// rollback (operator role). Every write is attributed to the token's name.
#include <chrono>
#include <cmath>
#include <unordered_set>

#include "api/http_error.hpp"
#include "api/internal/route_context.hpp"
#include "api/json_io.hpp"
#include "mapserver/validity_updater.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap::api::internal {
namespace {

using nlohmann::json;

std::int64_t now_unix_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

Result<TileKey> key_from_path(const httplib::Request& req) { return parse_key(req.matches[2], req.matches[3]); }

// Re-fuses the validity of tiles whose reports or head changed
// (mapserver/validity_updater.hpp). The reports or the version are already
// stored when this runs, and their tiles are on the store's fusion backlog,
// so a failure here is reported beside the answer instead of failing the
// request, and the backlog sweeper retries it.
json refresh_validity(ServerState& state, const RequestContext& ctx, std::vector<TileKey> keys) {
  auto updated = update_tile_validity(*state.store, ctx.map->info.id, std::move(keys), ValidityFusionSettings{});
  // Also on success while an earlier pass left work: this request finds the store answering again.
  if (!updated.ok() || state.validity_sweeper->pending()) state.validity_sweeper->wake();
  if (!updated.ok()) return {{"error", updated.status().to_string()}, {"retried_later", true}};
  json tiles = json::array();
  for (const TileValidityChange& c : updated->tiles) {
    tiles.push_back({{"ix", c.validity.key.ix},
                     {"iy", c.validity.key.iy},
                     {"score", c.validity.score},
                     {"flagged", c.validity.flagged}});
  }
  return {{"tiles", tiles}, {"newly_flagged", updated->newly_flagged}, {"unflagged", updated->unflagged}};
}

// Outcome of a versioning call for metrics and the response.
void respond_version(httplib::Response& res, ServerState& state, const RequestContext& ctx, TileKey key,
                     const Result<TileVersionInfo>& result, int ok_status) {
  if (!result.ok()) {
    if (result.status().code() == StatusCode::kAborted) {
      state.metrics->add_commit_conflict();
      return send_conflict(res, result.status(), *state.store, ctx.map->info.id, key);
    }
    state.metrics->add_commit_error();
    return send_error(res, result.status());
  }
  state.metrics->add_commit_ok();
  // The revision to send back as X-Fleetmap-Min-Revision for read-your-writes.
  if (result->revision) res.set_header("X-Fleetmap-Revision", std::to_string(*result->revision));
  json j = to_json(*result);
  // A newly published version starts with no reports of its own: reset its validity.
  if (result->state == VersionState::kPublished) j["validity"] = refresh_validity(state, ctx, {key});
  j["blob_url"] = version_blob_url(ctx.map->info.name, key, result->version);
  res.set_header("Location", version_blob_url(ctx.map->info.name, key, result->version));
  send_json(res, ok_status, j);
}

// POST /maps/{map}/reports: one report object, an array, or {"reports": [...]}.
void post_reports(const httplib::Request&, httplib::Response& res, RequestContext& ctx, ServerState& state) {
  auto body = parse_json_body(ctx, state, false);
  if (!body.ok()) return send_error(res, body.status());
  const json* list = &*body;
  json single;
  if (body->is_object()) {
    const auto it = body->find("reports");
    if (it != body->end()) {
      list = &*it;
    } else {
      single = json::array({*body});
      list = &single;
    }
  }
  if (!list->is_array()) return send_error(res, InvalidArgument("'reports' must be an array"));
  if (list->empty()) return send_error(res, InvalidArgument("no reports given"));
  if (list->size() > state.settings.max_reports_per_batch) {
    return send_error(res, ResourceExhausted("at most " + std::to_string(state.settings.max_reports_per_batch) +
                                             " reports per request"));
  }
  // Validate the whole batch before storing any of it: a 400 stores nothing.
  const std::int64_t started_ms = now_unix_ms();
  const auto latest_observed_ms =
      started_ms + static_cast<std::int64_t>(std::llround(state.settings.max_report_clock_ahead_s * 1e3));
  std::vector<MismatchReport> reports;
  reports.reserve(list->size());
  for (std::size_t i = 0; i < list->size(); ++i) {
    auto report = report_from_json((*list)[i]);
    if (report.ok() && report->observed_unix_ms > latest_observed_ms) {
      report = InvalidArgument(
          "observed_unix_ms " + std::to_string(report->observed_unix_ms) + " is " +
          std::to_string((report->observed_unix_ms - started_ms) / 1000) + " s ahead of the server's clock (at most " +
          std::to_string(state.settings.max_report_clock_ahead_s) + " s allowed); check the robot's clock");
    }
    if (!report.ok()) return send_error(res, report.status().with_context("reports[" + std::to_string(i) + "]"));
    report->author = ctx.author();
    if (report->robot_id.empty()) report->robot_id = ctx.author();
    reports.push_back(std::move(*report));
  }
  json results = json::array();
  std::uint64_t stored = 0, duplicates = 0;
  std::unordered_set<std::string> uids_in_batch;
  for (const MismatchReport& report : reports) {
    auto saved = state.store->add_report(ctx.map->info.id, report);
    if (!saved.ok()) {
      // Reports before this one are stored; the sender retries the batch and
      // report_uid makes the retry harmless.
      state.metrics->add_reports(stored, duplicates);
      return send_error(res, saved.status().with_context("report '" + report.report_uid + "'"));
    }
    // A retried uid returns the earlier row unchanged: received before this
    // request, or earlier in this batch.
    const bool repeated_in_batch = !uids_in_batch.insert(report.report_uid).second;
    const bool duplicate = repeated_in_batch || saved->received_unix_ms < started_ms || saved->author != report.author;
    (duplicate ? duplicates : stored) += 1;
    results.push_back({{"report_uid", saved->report_uid}, {"id", saved->id}, {"duplicate", duplicate}});
  }
  state.metrics->add_reports(stored, duplicates);
  std::vector<TileKey> touched;
  touched.reserve(reports.size());
  for (const MismatchReport& report : reports) touched.push_back(report.key);
  send_json(res, 200,
            {{"stored", stored},
             {"duplicates", duplicates},
             {"results", results},
             {"validity", refresh_validity(state, ctx, std::move(touched))}});
}

// POST /maps/{map}/tiles/{ix}/{iy}/versions: the body is an encoded tile
// (application/octet-stream); the query names the head it was based on.
void post_version(const httplib::Request& req, httplib::Response& res, RequestContext& ctx, ServerState& state) {
  auto key = key_from_path(req);
  if (!key.ok()) return send_error(res, key.status());
  const auto based_on_text = query_param(req, "based_on_version");
  if (!based_on_text) {
    return send_error(res, InvalidArgument("'based_on_version' is required: the head's version, or 'none' for a "
                                           "tile that must not exist yet"));
  }
  CommitRequest commit;
  commit.key = *key;
  if (*based_on_text != "none") {
    auto v = parse_int(*based_on_text, "based_on_version");
    if (!v.ok()) return send_error(res, v.status());
    commit.based_on_version = *v;
  }
  if (const auto state_text = query_param(req, "state")) {
    const auto parsed = parse_version_state(*state_text);
    if (!parsed || *parsed == VersionState::kRejected) {
      return send_error(res, InvalidArgument("parameter 'state' must be 'published' or 'proposed'"));
    }
    commit.state = *parsed;
  }
  commit.source = VersionSource::kManual;
  if (const auto source_text = query_param(req, "source")) {
    const auto parsed = parse_version_source(*source_text);
    if (!parsed) return send_error(res, InvalidArgument("parameter 'source' must be survey, repair or manual"));
    commit.source = *parsed;
  }
  commit.message = query_param(req, "message").value_or("");
  commit.evidence_json = query_param(req, "evidence_json").value_or("");
  if (!commit.evidence_json.empty()) {
    if (auto parsed = parse_json(commit.evidence_json); !parsed.ok()) {
      return send_error(res, parsed.status().with_context("evidence_json"));
    }
  }
  if (ctx.body.empty()) return send_error(res, InvalidArgument("the body must be an encoded tile"));
  // The header (checksums included) here; the store decodes the points and
  // checks they lie in the tile (storage/store_validation.hpp), after the
  // point count is known to be within what this server decodes.
  auto header = peek_tile_header(ctx.body);
  if (!header.ok()) return send_error(res, InvalidArgument("body is not a valid tile: " + header.status().message()));
  if (header->key != *key) {
    return send_error(res, InvalidArgument("the blob encodes another tile than the URL names"));
  }
  if (header->point_count > state.settings.max_commit_points) {
    return send_error(res, ResourceExhausted("the blob holds " + std::to_string(header->point_count) +
                                             " points, this server takes at most " +
                                             std::to_string(state.settings.max_commit_points) + " per tile"));
  }
  commit.point_count = header->point_count;
  commit.blob = std::move(ctx.body);
  commit.author = ctx.author();
  respond_version(res, state, ctx, *key, state.store->commit(ctx.map->info.id, commit), 201);
}

}  // namespace

void register_write_routes(RouteTable& routes, ServerState& state) {
  const std::string map = std::string(kApiPrefix) + "/maps/" + kMapGroup;
  const std::string tile = map + "/tiles/" + kIntGroup + "/" + kIntGroup;

  routes.add("POST", map + "/reports", "postReports", Access::kRobot, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               post_reports(req, res, ctx, state);
             });

  routes.add(
      "POST", tile + "/versions", "commitTileVersion", Access::kOperator, true,
      [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
        post_version(req, res, ctx, state);
      },
      BodyLimit::kBlob);

  routes.add("POST", tile + "/versions/" + kVersionGroup + "/publish", "publishTileVersion", Access::kOperator, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto key = key_from_path(req);
               if (!key.ok()) return send_error(res, key.status());
               auto version = parse_int(req.matches[4], "version");
               if (!version.ok()) return send_error(res, version.status());
               respond_version(res, state, ctx, *key,
                               state.store->publish_version(ctx.map->info.id, *key, *version, ctx.author()), 200);
             });

  routes.add("POST", tile + "/versions/" + kVersionGroup + "/reject", "rejectTileVersion", Access::kOperator, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto key = key_from_path(req);
               if (!key.ok()) return send_error(res, key.status());
               auto version = parse_int(req.matches[4], "version");
               if (!version.ok()) return send_error(res, version.status());
               auto body = parse_json_body(ctx, state, true);
               if (!body.ok()) return send_error(res, body.status());
               std::string reason;
               if (body->is_object() && body->contains("reason")) {
                 if (!(*body)["reason"].is_string())
                   return send_error(res, InvalidArgument("'reason' must be a string"));
                 reason = (*body)["reason"].get<std::string>();
               }
               auto result = state.store->reject_version(ctx.map->info.id, *key, *version, ctx.author(), reason);
               if (!result.ok()) return send_error(res, result.status());
               send_json(res, 200, to_json(*result));
             });

  routes.add("POST", tile + "/rollback", "rollbackTile", Access::kOperator, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto key = key_from_path(req);
               if (!key.ok()) return send_error(res, key.status());
               auto body = parse_json_body(ctx, state, false);
               if (!body.ok()) return send_error(res, body.status());
               if (!body->is_object()) return send_error(res, InvalidArgument("body must be a JSON object"));
               const json& b = *body;
               if (!b.contains("to_version") || !b["to_version"].is_number_integer() ||
                   !b.contains("based_on_version") || !b["based_on_version"].is_number_integer()) {
                 return send_error(res, InvalidArgument("body needs integer 'to_version' and 'based_on_version'"));
               }
               std::string message = "rollback";
               if (b.contains("message")) {
                 if (!b["message"].is_string()) return send_error(res, InvalidArgument("'message' must be a string"));
                 message = b["message"].get<std::string>();
               }
               respond_version(res, state, ctx, *key,
                               state.store->rollback(ctx.map->info.id, *key, b["to_version"].get<std::int64_t>(),
                                                     b["based_on_version"].get<std::int64_t>(), ctx.author(), message),
                               201);
             });
}

}  // namespace fleetmap::api::internal
