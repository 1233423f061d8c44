// PUT /maps/{map}/tiles/{ix}/{iy}/validity (operator): an operator's verdict
// on a tile, e.g. "checked on site, the map is right" (score 1, not flagged)
// or "flag it for repair now". It stands until the validity model scores the
// tile again from new evidence; the evidence records who set it and why.
#include <chrono>
#include <cmath>

#include "api/http_error.hpp"
#include "api/internal/dashboard_routes.hpp"
#include "api/json_io.hpp"

namespace fleetmap::api::internal {
namespace {

using nlohmann::json;

std::int64_t now_unix_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

Result<TileValidity> override_from_body(const RequestContext& ctx, const ServerState& state, TileKey key) {
  if (ctx.body.empty()) return InvalidArgument("body must be JSON {\"score\", \"flagged\", \"reason\"}");
  FLEETMAP_ASSIGN_OR_RETURN(const json body, parse_json_body(ctx, state, false));
  if (!body.is_object()) return InvalidArgument("body must be a JSON object");
  if (!body.contains("score") || !body["score"].is_number()) return InvalidArgument("'score' must be a number");
  if (!body.contains("flagged") || !body["flagged"].is_boolean()) return InvalidArgument("'flagged' must be a boolean");
  const double score = body["score"].get<double>();
  if (!std::isfinite(score) || score < 0.0 || score > 1.0) return InvalidArgument("'score' must be in [0, 1]");
  std::string reason;
  if (body.contains("reason")) {
    if (!body["reason"].is_string()) return InvalidArgument("'reason' must be a string");
    reason = body["reason"].get<std::string>();
    if (reason.size() > 2000) return InvalidArgument("'reason' must be at most 2000 bytes");
  }
  TileValidity v;
  v.key = key;
  v.score = score;
  v.flagged = body["flagged"].get<bool>();
  v.updated_unix_ms = now_unix_ms();
  v.evidence_json = dump_json({{"source", "operator"}, {"author", ctx.author()}, {"reason", reason}});
  return v;
}

}  // namespace

void register_validity_override_routes(RouteTable& routes, ServerState& state) {
  const std::string tile =
      std::string(kApiPrefix) + "/maps/" + kMapGroup + "/tiles/" + kIntGroup + "/" + kIntGroup;
  routes.add("PUT", tile + "/validity", "setTileValidity", Access::kOperator, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto key = parse_key(req.matches[2], req.matches[3]);
               if (!key.ok()) return send_error(res, key.status());
               // Only tiles of the map can be judged.
               auto head = state.store->head(ctx.map->info.id, *key);
               if (!head.ok()) return send_error(res, head.status());
               auto validity = override_from_body(ctx, state, *key);
               if (!validity.ok()) return send_error(res, validity.status());
               if (const Status put = state.store->put_validity(ctx.map->info.id, *validity); !put.ok()) {
                 return send_error(res, put);
               }
               send_json(res, 200, to_json(*validity));
             });
}

}  // namespace fleetmap::api::internal
