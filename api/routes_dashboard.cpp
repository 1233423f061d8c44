// The dashboard's files: / (index.html) and /assets/NAME (the content-hashed
// bundle), from the embedded bundle or --assets DIR (api/dashboard_assets.hpp).
// The page itself holds no data: every read it makes goes through the API
// with the operator's token, so these routes are open.
#include <memory>
#include <string>

#include "api/dashboard_assets.hpp"
#include "api/http_error.hpp"
#include "api/internal/dashboard_routes.hpp"

namespace fleetmap::api::internal {
namespace {

// The page loads only its own bundle and talks only to this server.
// style-src needs no 'unsafe-inline': styles are set through the CSSOM.
constexpr const char* kContentSecurityPolicy =
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; "
    "object-src 'none'; base-uri 'none'; frame-ancestors 'none'; form-action 'none'";

std::string html_escape(const std::string& text) {
  std::string out;
  for (const char c : text) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      default: out.push_back(c);
    }
  }
  return out;
}

void send_not_built(httplib::Response& res, const std::string& reason) {
  res.status = 404;
  res.set_header("Cache-Control", "no-store");
  res.set_content(
      "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>fleetmap: dashboard not built</title>"
      "</head><body style=\"font-family:sans-serif;max-width:40em;margin:3em auto\">"
      "<h1>fleetmap map server</h1><p><strong>The operator dashboard was not built into this binary</strong>: " +
          html_escape(reason) +
          ".</p><p>Install Node.js and npm, re-run CMake and rebuild, or serve a bundled dashboard with "
          "<code>fleetmap serve --assets DIR</code>.</p><p>The API is available: "
          "<a href=\"/api/v1/openapi.json\">/api/v1/openapi.json</a> &middot; <a href=\"/metrics\">/metrics</a>"
          " &middot; <a href=\"/readyz\">/readyz</a></p></body></html>",
      "text/html; charset=utf-8");
}

void serve_asset(const httplib::Request& req, httplib::Response& res, const DashboardAssets& assets,
                 const std::string& url_path) {
  if (!assets.available()) return send_not_built(res, assets.not_built_reason());
  auto asset = assets.find(url_path, req.get_header_value("Accept-Encoding"));
  if (!asset.ok()) return send_error(res, asset.status());
  res.set_header("ETag", asset->etag);
  // Hashed bundle names are immutable; index.html names them, so it is revalidated every time.
  res.set_header("Cache-Control", asset->immutable ? "public, max-age=31536000, immutable" : "no-cache");
  res.set_header("X-Content-Type-Options", "nosniff");
  res.set_header("Vary", "Accept-Encoding");
  if (!asset->content_encoding.empty()) res.set_header("Content-Encoding", asset->content_encoding);
  if (asset->content_type.rfind("text/html", 0) == 0) {
    res.set_header("Content-Security-Policy", kContentSecurityPolicy);
    res.set_header("Referrer-Policy", "no-referrer");
    res.set_header("X-Frame-Options", "DENY");
  }
  const std::string if_none_match = req.get_header_value("If-None-Match");
  if (!if_none_match.empty() && if_none_match_hits(if_none_match, asset->etag)) {
    res.status = 304;
    return;
  }
  // text/* types are compressed by cpp-httplib per response (they are small);
  // the bundle's script comes pre-compressed (web/scripts/build.mjs).
  res.set_content(std::move(asset->body), asset->content_type);
}

}  // namespace

Status register_dashboard_routes(RouteTable& routes, ServerState& state) {
  std::shared_ptr<const DashboardAssets> assets;
  if (state.settings.assets_dir.empty()) {
    assets = std::make_shared<DashboardAssets>(DashboardAssets::embedded());
  } else {
    FLEETMAP_ASSIGN_OR_RETURN(DashboardAssets dir, DashboardAssets::from_directory(state.settings.assets_dir));
    assets = std::make_shared<DashboardAssets>(std::move(dir));
  }
  routes.add("GET", "/", "getDashboard", Access::kOpen, false,
             [assets](const httplib::Request& req, httplib::Response& res, RequestContext&) {
               serve_asset(req, res, *assets, "/index.html");
             });
  // One path segment, no leading dot: the pattern alone keeps requests inside assets/.
  routes.add("GET", "/assets/([A-Za-z0-9_-][A-Za-z0-9._-]{0,127})", "getDashboardAsset", Access::kOpen, false,
             [assets](const httplib::Request& req, httplib::Response& res, RequestContext&) {
               serve_asset(req, res, *assets, "/assets/" + req.matches[1].str());
             });
  return Status::Ok();
}

}  // namespace fleetmap::api::internal
