// What the route files (api/routes_*.cpp) share with the server core
// (api/api_server.cpp): the server's state, the route table that wraps every
// handler with auth, map lookup and metrics, and small response helpers.
// Private to api/: nothing outside this folder includes it.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

// Eigen (through map_catalog.hpp) must come before httplib.h: httplib pulls
// <resolv.h>, whose `_res` macro breaks Eigen's templates if seen first.
#include "api/api_server.hpp"
#include "api/auth.hpp"
#include "api/blob_cache.hpp"
#include "api/map_catalog.hpp"
#include "api/metrics.hpp"
#include "api/read_router.hpp"
#include "api/validity_backlog_sweeper.hpp"
#include "storage/tile_store.hpp"

#include <httplib.h>
#include <nlohmann/json.hpp>

namespace fleetmap::api::internal {

// What a route needs from the caller's token.
enum class Access {
  kOpen,      // health, metrics, the OpenAPI document
  kRead,      // reader token, or none when reads are open for the map
  kRobot,     // mismatch reports
  kOperator,  // commits, publish/reject, rollback
};

struct RequestContext {
  std::optional<ApiToken> token;
  std::shared_ptr<const MapContext> map;  // set for routes under /maps/{map}
  // The request body (POST, PUT, DELETE), read after authentication and
  // bounded by the route's BodyLimit after decoding. httplib's req.body stays empty.
  std::string body;
  // The token's name, recorded as the author of every write.
  const std::string& author() const { return token->name; }
};

using RouteHandler = std::function<void(const httplib::Request&, httplib::Response&, RequestContext&)>;

struct ServerState {
  ServerState(std::shared_ptr<TileStore> s, ApiServerSettings cfg);

  std::shared_ptr<TileStore> store;
  ApiServerSettings settings;
  MapCatalog catalog;
  TokenAuthenticator auth;
  std::unique_ptr<ServerMetrics> metrics;  // created once every route is registered
  std::unique_ptr<BlobCache> blob_cache;   // the blob routes' cache in front of the store
  std::unique_ptr<ValidityBacklogSweeper> validity_sweeper;
  std::unique_ptr<ReadRouter> read_router;  // the primary, or the read replica
  std::atomic<bool> draining{false};

  bool reads_open(const std::string& map_name) const {
    return settings.open_reads || settings.open_read_maps.count(map_name) > 0;
  }
};

// Which limit bounds a route's body (ApiServerSettings).
enum class BodyLimit {
  kJson,  // max_json_body_bytes
  kBlob,  // max_body_bytes (tile blobs)
  // A repair's confirmation: its evidence is kept whole with the tile's
  // validity (mapserver/validity_confirmation.hpp), so the body is bounded
  // by that, not by max_json_body_bytes.
  kVerdict,
};

struct RouteInfo {
  std::string method;
  std::string pattern;       // the regex given to cpp-httplib
  std::string operation_id;  // also the metrics' route label
};

class RouteTable {
 public:
  RouteTable(httplib::Server& server, ServerState& state) : server_(server), state_(state) {}

  // `map_in_path`: the first regex group is a map name, looked up before the handler.
  // Bodies of POST, PUT and DELETE requests are read into RequestContext::body
  // only after the caller is authenticated and the map found.
  void add(const char* method, const std::string& pattern, const char* operation_id, Access access, bool map_in_path,
           RouteHandler handler, BodyLimit body_limit = BodyLimit::kJson);
  // Answers 404 to any body-carrying request no route matched, without
  // reading its body; registered after every route.
  void add_unmatched_body_guard();

  const std::vector<RouteInfo>& routes() const { return routes_; }

 private:
  httplib::Server& server_;
  ServerState& state_;
  std::vector<RouteInfo> routes_;
};

// Per-request scratch shared by the pre-routing hook, the route wrapper and
// the logger. cpp-httplib handles a request on one worker thread from
// routing to logging, so a thread_local is exact here.
struct RequestScratch {
  bool started = false;
  std::int64_t start_ns = 0;
  std::size_t route = static_cast<std::size_t>(-1);
  std::string author;
};
RequestScratch& request_scratch();

// Regex fragments for paths.
inline constexpr const char* kMapGroup = "([A-Za-z0-9._-]{1,128})";
inline constexpr const char* kIntGroup = "(-?[0-9]{1,10})";
inline constexpr const char* kVersionGroup = "([0-9]{1,18})";
inline constexpr const char* kApiPrefix = "/api/v1";
// Read-your-writes by map revision (api/read_router.hpp).
inline constexpr const char* kMinRevisionHeader = "X-Fleetmap-Min-Revision";

// Ends the connection after this response ("Connection: close"): the
// request's body was not read, or not all of it.
void close_connection_after(httplib::Response& res);

// The route's JSON body: an object or array within the server's JSON limits
// (depth, values); `allow_empty` gives {} for an empty body.
Result<nlohmann::json> parse_json_body(const RequestContext& ctx, const ServerState& state, bool allow_empty);

// Response helpers.
void send_json(httplib::Response& res, int http_status, const nlohmann::json& body);
void send_error(httplib::Response& res, const Status& status);
// 409 with the tile's current head (or null when it has none) beside the error.
void send_conflict(httplib::Response& res, const Status& status, TileStore& store, MapId map, TileKey key);

// Strict parsers for path groups and query parameters: the whole text must be
// the number, otherwise kInvalidArgument naming the parameter.
Result<std::int64_t> parse_int(const std::string& text, const char* name);

// The store a read of the route's map is served from (api/read_router.hpp),
// given the request's X-Fleetmap-Min-Revision; named in the response's
// X-Fleetmap-Read-From. kInvalidArgument for a malformed header.
Result<TileStore*> read_store(ServerState& state, const httplib::Request& req, const RequestContext& ctx,
                              httplib::Response& res);
Result<double> parse_double(const std::string& text, const char* name);
Result<TileKey> parse_key(const std::string& ix, const std::string& iy);
// An optional query parameter; nullopt when absent.
std::optional<std::string> query_param(const httplib::Request& req, const char* name);
// A page size from ?limit= (default `fallback`), clamped to [1, max_page].
Result<std::size_t> page_limit(const httplib::Request& req, std::size_t fallback, std::size_t max_page);

// ETag helpers: strong tag of a content hash, and If-None-Match evaluation
// (weak comparison, lists and "*" as RFC 9110 section 13.1.2 asks).
std::string strong_etag(const std::string& content_hash, const char* variant = nullptr);
bool if_none_match_hits(const std::string& if_none_match, const std::string& etag);

// URL of a tile version's immutable blob.
std::string version_blob_url(const std::string& map, TileKey key, std::int64_t version);

void register_meta_routes(RouteTable& routes, ServerState& state);
void register_read_routes(RouteTable& routes, ServerState& state);
void register_write_routes(RouteTable& routes, ServerState& state);
void register_repair_confirmation_routes(RouteTable& routes, ServerState& state);

}  // namespace fleetmap::api::internal
