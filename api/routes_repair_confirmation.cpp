// POST /maps/{map}/tiles/{ix}/{iy}/versions/{version}/confirm (operator): a
// repair engine's confirmation that head `version` of the tile is right
// (repair/head_confirmation.hpp): the head explained the repair's recording
// at least as well as its rebuild, so the flag was false. The server records
// it as a validity event (mapserver/validity_confirmation.hpp), attributed
// to the token's name and stamped with the server's clock, the clock that
// stamps the reports it cuts off. Body: {"evidence": {...}}, the comparison
// that cleared the flag, kept with the tile's validity.
//
// Answers: 200 with the stored validity; 409 with the current head when the
// tile's head is no longer `version` (the comparison was made on another
// head); 404 when the tile has no head; 400 for a body that is not as above.
// The route table authenticates before the body is read and bounds it
// (BodyLimit::kVerdict).
#include "api/http_error.hpp"
#include "api/internal/route_context.hpp"
#include "api/json_io.hpp"
#include "mapserver/validity_confirmation.hpp"

namespace fleetmap::api::internal {
namespace {

using nlohmann::json;

// The evidence object of the body, as JSON text for the store.
Result<std::string> evidence_from_body(const RequestContext& ctx, const ServerState& state) {
  if (ctx.body.empty()) return InvalidArgument("body must be JSON {\"evidence\": {...}}");
  FLEETMAP_ASSIGN_OR_RETURN(const json body, parse_json_body(ctx, state, false));
  if (!body.is_object()) return InvalidArgument("body must be a JSON object {\"evidence\": {...}}");
  if (!body.contains("evidence") || !body["evidence"].is_object()) {
    return InvalidArgument("'evidence' must be a JSON object");
  }
  std::string text = dump_json(body["evidence"]);
  if (text.size() > kMaxConfirmationEvidenceBytes) {
    return InvalidArgument("'evidence' takes " + std::to_string(text.size()) + " bytes, at most " +
                           std::to_string(kMaxConfirmationEvidenceBytes) + " are kept");
  }
  return text;
}

void post_confirmation(const httplib::Request& req, httplib::Response& res, RequestContext& ctx, ServerState& state) {
  auto key = parse_key(req.matches[2], req.matches[3]);
  if (!key.ok()) return send_error(res, key.status());
  auto version = parse_int(req.matches[4], "version");
  if (!version.ok()) return send_error(res, version.status());
  if (*version < 1) return send_error(res, InvalidArgument("parameter 'version' must be >= 1"));
  auto evidence = evidence_from_body(ctx, state);
  if (!evidence.ok()) return send_error(res, evidence.status());
  auto confirmed = confirm_tile_head(*state.store, ctx.map->info.id, *key, *version, ctx.author(), *evidence);
  if (!confirmed.ok()) {
    if (confirmed.status().code() == StatusCode::kAborted) {
      return send_conflict(res, confirmed.status(), *state.store, ctx.map->info.id, *key);
    }
    return send_error(res, confirmed.status());
  }
  send_json(res, 200, to_json(*confirmed));
}

}  // namespace

void register_repair_confirmation_routes(RouteTable& routes, ServerState& state) {
  const std::string tile = std::string(kApiPrefix) + "/maps/" + kMapGroup + "/tiles/" + kIntGroup + "/" + kIntGroup;
  routes.add(
      "POST", tile + "/versions/" + kVersionGroup + "/confirm", "confirmTileVersion", Access::kOperator, true,
      [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
        post_confirmation(req, res, ctx, state);
      },
      BodyLimit::kVerdict);
}

}  // namespace fleetmap::api::internal
