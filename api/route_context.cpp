#include "api/internal/route_context.hpp"

#include <charconv>
#include <cmath>
#include <cstdlib>

#include "api/content_encoding.hpp"
#include "api/http_error.hpp"
#include "api/internal/bounded_http_server.hpp"
#include "api/json_io.hpp"
#include "mapserver/validity_confirmation.hpp"

namespace fleetmap::api::internal {

ServerState::ServerState(std::shared_ptr<TileStore> s, ApiServerSettings cfg)
    : store(std::move(s)),
      settings(std::move(cfg)),
      catalog(*store),
      auth(*store, AuthSettings{settings.token_cache_ttl_s}) {}

RequestScratch& request_scratch() {
  thread_local RequestScratch scratch;
  return scratch;
}

namespace {

// The evidence and the JSON around it ({"evidence": ...}).
constexpr std::size_t kMaxVerdictBodyBytes = kMaxConfirmationEvidenceBytes + 4096;

// Authenticates the caller and finds the map: false when `res` already holds the refusal.
bool admit(const httplib::Request& req, httplib::Response& res, RequestContext& ctx, ServerState& state, Access access,
           bool map_in_path) {
  const std::string map_name = map_in_path && req.matches.size() > 1 ? req.matches[1].str() : std::string();
  // Authenticate before looking the map up, so that an anonymous caller
  // cannot probe which maps exist.
  const std::string authorization = req.get_header_value("Authorization");
  const bool open = access == Access::kOpen || (access == Access::kRead && map_in_path && state.reads_open(map_name)) ||
                    (access == Access::kRead && !map_in_path && state.settings.open_reads);
  if (!open || !authorization.empty()) {
    auto token = state.auth.authenticate(authorization);
    if (!token.ok()) {
      state.metrics->add_auth_failure();
      res.set_header("WWW-Authenticate", "Bearer realm=\"fleetmap\"");
      send_error(res, token.status());
      return false;
    }
    const Role need = access == Access::kOperator ? Role::kOperator
                      : access == Access::kRobot  ? Role::kRobot
                                                  : Role::kReader;
    if (const Status allowed = TokenAuthenticator::authorize(*token, need); !allowed.ok()) {
      state.metrics->add_auth_failure();
      send_error(res, allowed);
      return false;
    }
    request_scratch().author = token->name;
    ctx.token = std::move(*token);
  }
  if (map_in_path) {
    auto map = state.catalog.find(map_name);
    if (!map.ok()) {
      send_error(res, map.status());
      return false;
    }
    ctx.map = std::move(*map);
  }
  return true;
}

// Reads the body through cpp-httplib's content reader, which hands over
// decoded bytes (chunked framing removed, gzip / deflate / br inflated): the
// limit bounds what the server holds, whatever the encoding, and reading
// stops at the first byte beyond it.
Status read_body(const httplib::Request& req, const httplib::ContentReader& reader, std::size_t limit,
                 std::string& out) {
  const auto too_large = [limit] {
    return ResourceExhausted("request body exceeds the server's limit of " + std::to_string(limit) +
                             " bytes (after decoding)");
  };
  if (req.has_header("Content-Length")) {
    const std::string text = req.get_header_value("Content-Length");
    std::uint64_t declared = 0;
    const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), declared);
    if (ec != std::errc() || end != text.data() + text.size()) return InvalidArgument("malformed Content-Length");
    if (declared > limit) return too_large();
    if (!req.has_header("Content-Encoding")) out.reserve(static_cast<std::size_t>(declared));
  }
  bool exceeded = false;
  const bool complete = reader([&](const char* data, std::size_t n) {
    if (n > limit - out.size()) {
      exceeded = true;
      return false;
    }
    out.append(data, n);
    return true;
  });
  if (exceeded) return too_large();
  if (!complete) {
    return InvalidArgument("request body could not be read: truncated, too slow, or a malformed encoding");
  }
  return Status::Ok();
}

}  // namespace

void RouteTable::add(const char* method, const std::string& pattern, const char* operation_id, Access access,
                     bool map_in_path, RouteHandler handler, BodyLimit body_limit) {
  const std::size_t route_index = routes_.size();
  routes_.push_back({method, pattern, operation_id});
  ServerState& state = state_;
  const std::string m = method;
  if (m == "GET") {
    server_.Get(pattern, [&state, route_index, access, map_in_path, handler = std::move(handler)](
                             const httplib::Request& req, httplib::Response& res) {
      request_scratch().route = route_index;
      RequestContext ctx;
      if (!admit(req, res, ctx, state, access, map_in_path)) return;
      handler(req, res, ctx);
      compress_json_response(req, res);
    });
    return;
  }
  auto with_body = [&state, route_index, access, map_in_path, body_limit, handler = std::move(handler)](
                       const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& reader) {
    request_scratch().route = route_index;
    RequestContext ctx;
    if (!admit(req, res, ctx, state, access, map_in_path)) return close_connection_after(res);
    const std::size_t json_limit = std::min(state.settings.max_body_bytes, state.settings.max_json_body_bytes);
    const std::size_t limit = body_limit == BodyLimit::kBlob      ? state.settings.max_body_bytes
                              : body_limit == BodyLimit::kVerdict ? std::min(json_limit, kMaxVerdictBodyBytes)
                                                                  : json_limit;
    if (const Status read = read_body(req, reader, limit, ctx.body); !read.ok()) {
      send_error(res, read);
      // The same code as cpp-httplib's own 413 (error_code_for_http), which clients know.
      if (read.code() == StatusCode::kResourceExhausted) {
        res.set_content(error_body(error_code_for_http(413), read.message()), "application/json");
      }
      return close_connection_after(res);
    }
    handler(req, res, ctx);
    compress_json_response(req, res);
  };
  if (m == "POST") {
    server_.Post(pattern, std::move(with_body));
  } else if (m == "PUT") {
    server_.Put(pattern, std::move(with_body));
  } else if (m == "DELETE") {
    server_.Delete(pattern, std::move(with_body));
  } else {
    assert(false && "unsupported method");
  }
}

void RouteTable::add_unmatched_body_guard() {
  // cpp-httplib would otherwise read an unmatched request's whole body
  // (unbounded when chunked or compressed) before answering 404.
  const auto unmatched = [](const httplib::Request&, httplib::Response& res, const httplib::ContentReader&) {
    send_error(res, NotFound("no such route"));
    close_connection_after(res);
  };
  server_.Post(".*", unmatched);
  server_.Put(".*", unmatched);
  server_.Patch(".*", unmatched);
  server_.Delete(".*", unmatched);
}

void close_connection_after(httplib::Response& res) {
  res.set_header("Connection", "close");
  BoundedHttpServer::close_after_response();
}

Result<nlohmann::json> parse_json_body(const RequestContext& ctx, const ServerState& state, bool allow_empty) {
  if (ctx.body.empty()) {
    if (allow_empty) return nlohmann::json::object();
    return InvalidArgument("request body must be JSON");
  }
  JsonLimits limits;
  limits.max_depth = state.settings.max_json_depth;
  limits.max_values = state.settings.max_json_values;
  FLEETMAP_ASSIGN_OR_RETURN(nlohmann::json body, parse_json(ctx.body, limits));
  if (!body.is_object() && !body.is_array()) return InvalidArgument("request body must be a JSON object or array");
  return body;
}

void send_json(httplib::Response& res, int http_status, const nlohmann::json& body) {
  res.status = http_status;
  // Route handlers' JSON is compressed by compress_json_response (content_encoding.hpp).
  res.set_content(dump_json(body), "application/json");
}

void send_error(httplib::Response& res, const Status& status) {
  res.status = http_status_for(status.code());
  res.set_content(error_body(status), "application/json");
}

void send_conflict(httplib::Response& res, const Status& status, TileStore& store, MapId map, TileKey key) {
  nlohmann::json body;
  body["error"] = {{"code", status_code_name(status.code())}, {"message", status.message()}};
  auto head = store.head(map, key);
  body["current_head"] = head.ok() ? to_json(*head) : nlohmann::json(nullptr);
  send_json(res, 409, body);
}

Result<std::int64_t> parse_int(const std::string& text, const char* name) {
  std::int64_t value = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (text.empty() || ec != std::errc() || ptr != end) {
    return InvalidArgument(std::string("parameter '") + name + "' must be an integer, got '" + text + "'");
  }
  return value;
}

Result<double> parse_double(const std::string& text, const char* name) {
  // strtod (not from_chars: GCC 12's libstdc++ has it, but locale-free strtod is enough here).
  if (text.empty() || text.size() > 64) {
    return InvalidArgument(std::string("parameter '") + name + "' must be a number");
  }
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (end != text.c_str() + text.size() || !std::isfinite(value)) {
    return InvalidArgument(std::string("parameter '") + name + "' must be a finite number, got '" + text + "'");
  }
  return value;
}

Result<TileKey> parse_key(const std::string& ix, const std::string& iy) {
  FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t x, parse_int(ix, "ix"));
  FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t y, parse_int(iy, "iy"));
  if (std::llabs(x) > TileKey::kMaxTileIndex || std::llabs(y) > TileKey::kMaxTileIndex) {
    return InvalidArgument("tile index out of range");
  }
  return TileKey{static_cast<std::int32_t>(x), static_cast<std::int32_t>(y)};
}

std::optional<std::string> query_param(const httplib::Request& req, const char* name) {
  if (!req.has_param(name)) return std::nullopt;
  return req.get_param_value(name);
}

Result<std::size_t> page_limit(const httplib::Request& req, std::size_t fallback, std::size_t max_page) {
  const auto text = query_param(req, "limit");
  if (!text) return std::min(fallback, max_page);
  FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t limit, parse_int(*text, "limit"));
  if (limit < 1) return InvalidArgument("parameter 'limit' must be >= 1");
  return std::min(static_cast<std::size_t>(limit), max_page);
}

std::string strong_etag(const std::string& content_hash, const char* variant) {
  std::string tag = "\"" + content_hash;
  if (variant) tag.append(".").append(variant);
  tag.push_back('"');
  return tag;
}

bool if_none_match_hits(const std::string& header, const std::string& etag) {
  std::size_t i = 0;
  while (i < header.size()) {
    while (i < header.size() && (header[i] == ' ' || header[i] == '\t' || header[i] == ',')) ++i;
    if (i >= header.size()) break;
    if (header[i] == '*') return true;
    if (header.compare(i, 2, "W/") == 0) i += 2;               // weak comparison ignores the weakness flag
    if (i >= header.size() || header[i] != '"') return false;  // malformed: do not match
    const std::size_t close = header.find('"', i + 1);
    if (close == std::string::npos) return false;
    if (header.compare(i, close - i + 1, etag) == 0) return true;
    i = close + 1;
  }
  return false;
}

std::string version_blob_url(const std::string& map, TileKey key, std::int64_t version) {
  return std::string(kApiPrefix) + "/maps/" + map + "/tiles/" + std::to_string(key.ix) + "/" + std::to_string(key.iy) +
         "/versions/" + std::to_string(version) + "/blob";
}

Result<TileStore*> read_store(ServerState& state, const httplib::Request& req, const RequestContext& ctx,
                              httplib::Response& res) {
  std::optional<std::int64_t> min_revision;
  if (req.has_header(kMinRevisionHeader)) {
    auto parsed = parse_int(req.get_header_value(kMinRevisionHeader), kMinRevisionHeader);
    if (!parsed.ok()) return parsed.status();
    if (*parsed < 0) return InvalidArgument(std::string(kMinRevisionHeader) + " must be >= 0");
    min_revision = *parsed;
  }
  const ReadTarget target = state.read_router->choose(ctx.map->info.id, min_revision);
  if (state.read_router->has_replica()) res.set_header("X-Fleetmap-Read-From", target.replica ? "replica" : "primary");
  return target.store;
}

}  // namespace fleetmap::api::internal
