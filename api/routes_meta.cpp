// Operational endpoints: liveness, readiness, metrics, the OpenAPI document,
// whoami. The dashboard at / is api/routes_dashboard.cpp.
#include "api/internal/route_context.hpp"
#include "api/json_io.hpp"
#include "api/openapi.hpp"

namespace fleetmap::api::internal {

void register_meta_routes(RouteTable& routes, ServerState& state) {
  routes.add("GET", "/healthz", "healthz", Access::kOpen, false,
             [](const httplib::Request&, httplib::Response& res, RequestContext&) {
               res.set_header("Cache-Control", "no-store");
               send_json(res, 200, {{"status", "ok"}});
             });

  routes.add("GET", "/readyz", "readyz", Access::kOpen, false,
             [&state](const httplib::Request&, httplib::Response& res, RequestContext&) {
               res.set_header("Cache-Control", "no-store");
               if (state.draining.load()) return send_error(res, Unavailable("shutting down"));
               auto maps = state.store->list_maps();
               if (!maps.ok()) return send_error(res, Unavailable("store unreachable: " + maps.status().message()));
               send_json(res, 200, {{"status", "ready"}, {"maps", maps->size()}});
             });

  routes.add("GET", "/metrics", "metrics", Access::kOpen, false,
             [&state](const httplib::Request&, httplib::Response& res, RequestContext&) {
               res.set_header("Cache-Control", "no-store");
               res.set_content(state.metrics->exposition(), "text/plain; version=0.0.4");
             });

  routes.add("GET", std::string(kApiPrefix) + "/openapi.json", "getOpenApi", Access::kOpen, false,
             [](const httplib::Request&, httplib::Response& res, RequestContext&) {
               res.set_header("Cache-Control", "public, max-age=60");
               res.set_content(openapi_document(), "application/json");
             });

  routes.add("GET", std::string(kApiPrefix) + "/auth/whoami", "whoami", Access::kRead, false,
             [](const httplib::Request&, httplib::Response& res, RequestContext& ctx) {
               if (!ctx.token) return send_json(res, 200, {{"name", nullptr}, {"role", nullptr}, {"open_reads", true}});
               send_json(res, 200, {{"name", ctx.token->name}, {"role", to_string(ctx.token->role)}});
             });
}

}  // namespace fleetmap::api::internal
