#include "api/api_server.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <thread>

#include <sys/socket.h>

#include <spdlog/spdlog.h>

#include "api/access_log.hpp"
#include "api/http_error.hpp"
#include "api/internal/dashboard_routes.hpp"
#include "api/internal/route_context.hpp"
// After route_context.hpp: httplib.h must follow Eigen (see there).
#include "api/internal/bounded_http_server.hpp"

namespace fleetmap::api {

using internal::request_scratch;

namespace {

std::int64_t steady_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

constexpr int kListenBacklog = 1024;

std::chrono::milliseconds to_ms(double seconds) {
  return std::chrono::milliseconds(static_cast<std::int64_t>(std::llround(std::max(0.0, seconds) * 1e3)));
}

internal::ConnectionLimits connection_limits(const ApiServerSettings& s) {
  internal::ConnectionLimits l;
  l.workers = s.threads;
  l.reserved_workers = s.reserved_workers > 0 ? s.reserved_workers : std::max<std::size_t>(1, s.threads / 8);
  l.header_timeout = to_ms(s.header_timeout_s);
  l.pressured_header_timeout = to_ms(s.pressured_header_timeout_s);
  l.body_timeout = to_ms(s.body_timeout_s);
  l.read_timeout = std::chrono::seconds(s.read_timeout_s);
  l.write_timeout = std::chrono::seconds(s.write_timeout_s);
  l.keep_alive_timeout = std::chrono::seconds(s.keep_alive_timeout_s);
  l.keep_alive_max_requests = std::max<std::size_t>(1, s.keep_alive_max_requests);
  l.max_header_bytes = s.max_header_bytes;
  return l;
}

// A request that carries a body on a method whose routes never read one.
bool has_unread_body(const httplib::Request& req) {
  if (req.method == "POST" || req.method == "PUT" || req.method == "PATCH" || req.method == "DELETE") return false;
  return req.has_header("Transfer-Encoding") ||
         (req.has_header("Content-Length") && req.get_header_value("Content-Length") != "0");
}

}  // namespace

struct ApiServer::Impl {
  Impl(std::shared_ptr<TileStore> store, std::shared_ptr<TileStore> replica, ApiServerSettings settings)
      : state(std::move(store), std::move(settings)),
        server(connection_limits(state.settings)),
        routes(server, state),
        read_replica(std::move(replica)) {}

  internal::ServerState state;
  internal::BoundedHttpServer server;
  internal::RouteTable routes;
  std::unique_ptr<AccessLog> access_log;
  std::atomic<int> port{-1};
  std::atomic<bool> running{false};
  Status setup_status;
  std::shared_ptr<TileStore> read_replica;  // handed to the ReadRouter by configure()
  // The listening socket, captured when cpp-httplib creates it, so that bind()
  // can raise its backlog (see kListenBacklog).
  int listen_socket = -1;

  Status configure();
};

Status ApiServer::Impl::configure() {
  const ApiServerSettings& s = state.settings;
  if (s.threads == 0 || s.threads > 1024) return InvalidArgument("threads must be in [1, 1024]");
  if (s.reserved_workers >= s.threads && s.reserved_workers > 0) {
    return InvalidArgument("reserved_workers must be below threads");
  }
  if (!(s.header_timeout_s > 0.0) || !(s.pressured_header_timeout_s > 0.0) || !(s.body_timeout_s > 0.0)) {
    return InvalidArgument("header, pressured header and body timeouts must be > 0");
  }
  if (s.max_json_depth < 1 || s.max_json_values < 1 || s.max_header_bytes < 1024) {
    return InvalidArgument("max_json_depth and max_json_values must be >= 1, max_header_bytes >= 1024");
  }
  FLEETMAP_ASSIGN_OR_RETURN(access_log, AccessLog::open(s.access_log));

  if (s.cache_revision_poll_ms < 0 || s.cache_metadata_ttl_ms < 0) {
    return InvalidArgument("cache_revision_poll_ms and cache_metadata_ttl_ms must be >= 0");
  }
  BlobCacheSettings cache;
  cache.max_bytes = s.blob_cache_bytes;
  cache.revision_poll = std::chrono::milliseconds(s.cache_revision_poll_ms);
  cache.metadata_ttl = std::chrono::milliseconds(s.cache_metadata_ttl_ms);
  state.blob_cache = std::make_unique<BlobCache>(*state.store, cache);
  if (!(s.validity_sweep_interval_s >= 0.0)) return InvalidArgument("validity_sweep_interval_s must be >= 0");
  state.validity_sweeper = std::make_unique<ValidityBacklogSweeper>(*state.store, to_ms(s.validity_sweep_interval_s));
  if (s.replica_max_wait_ms < 0 || s.replica_max_wait_ms > 10000) {
    return InvalidArgument("replica_max_wait_ms must be in [0, 10000]");
  }
  ReadRouterSettings reads;
  reads.max_wait = std::chrono::milliseconds(s.replica_max_wait_ms);
  state.read_router = std::make_unique<ReadRouter>(*state.store, std::move(read_replica), reads);

  internal::register_meta_routes(routes, state);
  internal::register_read_routes(routes, state);
  internal::register_write_routes(routes, state);
  internal::register_repair_confirmation_routes(routes, state);
  internal::register_overview_routes(routes, state);
  internal::register_validity_override_routes(routes, state);
  // The dashboard at /: embedded bundle, or --assets DIR (kNotFound if missing).
  FLEETMAP_RETURN_IF_ERROR(internal::register_dashboard_routes(routes, state));
  routes.add_unmatched_body_guard();
  std::vector<std::string> labels;
  for (const auto& r : routes.routes()) labels.push_back(r.operation_id);
  state.metrics = std::make_unique<ServerMetrics>(std::move(labels));
  BlobCache* blob_cache = state.blob_cache.get();
  state.metrics->set_tile_cache_source([blob_cache] {
    const BlobCacheStats c = blob_cache->stats();
    TileCacheCounters out;
    out.metadata_hits = c.metadata_hits;
    out.metadata_misses = c.metadata_misses;
    out.blob_hits = c.blob_hits;
    out.blob_misses = c.blob_misses;
    out.blob_evictions = c.blob_evictions;
    out.blob_bytes = c.blob_bytes;
    out.blob_entries = c.blob_entries;
    out.invalidations = c.generation;
    return out;
  });

  const std::size_t threads = s.threads;
  server.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  // Routes read their bodies themselves, bounded after decoding (RouteTable);
  // this only backs that up for a declared Content-Length.
  server.set_payload_max_length(std::max(s.max_body_bytes, s.max_json_body_bytes));
  // Read, write and keep-alive timeouts are BoundedHttpServer's (connection_limits).
  server.set_tcp_nodelay(true);
  server.set_socket_options([this](socket_t sock) {
    httplib::default_socket_options(sock);
    listen_socket = static_cast<int>(sock);
  });

  ServerMetrics* metrics = state.metrics.get();
  server.set_pre_routing_handler([metrics](const httplib::Request& req, httplib::Response& res) {
    internal::BoundedHttpServer::headers_received();
    // cpp-httplib leaves such a body unread: the connection cannot carry another request.
    if (has_unread_body(req)) internal::close_connection_after(res);
    auto& scratch = request_scratch();
    scratch.started = true;
    scratch.start_ns = steady_now_ns();
    scratch.route = metrics->unmatched_route();
    scratch.author.clear();
    metrics->in_flight_delta(1);
    return httplib::Server::HandlerResponse::Unhandled;
  });

  // Runs after the handler, before the response is sent: once a client has
  // its write answered, no reader gets tile metadata cached before the write.
  // Any non-read request counts as a write (they are rare; a refused one only
  // costs a few cache misses).
  server.set_post_routing_handler([blob_cache](const httplib::Request& req, httplib::Response&) {
    if (req.method != "GET" && req.method != "HEAD" && req.method != "OPTIONS") blob_cache->invalidate_metadata();
  });

  // Every status >= 400 without a body (unknown route, 413 from the parser,
  // bad request line) gets the same JSON error shape as the handlers' errors.
  server.set_error_handler(httplib::Server::HandlerWithResponse([](const httplib::Request&, httplib::Response& res) {
    if (!res.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
    std::string message = res.status == 404   ? "no such route"
                          : res.status == 413 ? "request body exceeds the server's limit"
                                              : "HTTP status " + std::to_string(res.status);
    res.set_content(error_body(error_code_for_http(res.status), message), "application/json");
    return httplib::Server::HandlerResponse::Handled;
  }));

  server.set_exception_handler([](const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
    std::string what = "unknown exception";
    try {
      if (ep) std::rethrow_exception(ep);
    } catch (const std::exception& e) {
      what = e.what();
    } catch (...) {
    }
    spdlog::error("unhandled exception in {} {}: {}", req.method, req.path, what);
    res.status = 500;
    res.set_content(error_body("INTERNAL", "internal error: " + what), "application/json");
  });

  AccessLog* log = access_log.get();
  const std::vector<internal::RouteInfo>* route_infos = &routes.routes();
  server.set_logger([metrics, log, route_infos](const httplib::Request& req, const httplib::Response& res) {
    auto& scratch = request_scratch();
    double seconds = 0.0;
    if (scratch.started) {
      seconds = static_cast<double>(steady_now_ns() - scratch.start_ns) * 1e-9;
      metrics->in_flight_delta(-1);
    }
    const std::size_t route = scratch.started ? scratch.route : metrics->unmatched_route();
    metrics->observe_request(route, res.status, seconds);
    AccessLogEntry entry;
    entry.method = &req.method;
    entry.path = &req.path;
    entry.remote_addr = &req.remote_addr;
    entry.route = route < route_infos->size() ? (*route_infos)[route].operation_id.c_str() : "unmatched";
    entry.author = &scratch.author;
    entry.status = res.status;
    // Blobs from the cache are sent by a content provider, without a body copy.
    entry.body_bytes = res.body.empty() ? res.content_length_ : res.body.size();
    entry.duration_ms = seconds * 1e3;
    log->log(entry);
    scratch.started = false;
  });
  return Status::Ok();
}

ApiServer::ApiServer(std::shared_ptr<TileStore> store, ApiServerSettings settings)
    : ApiServer(std::move(store), nullptr, std::move(settings)) {}

ApiServer::ApiServer(std::shared_ptr<TileStore> store, std::shared_ptr<TileStore> read_replica,
                     ApiServerSettings settings)
    : impl_(std::make_unique<Impl>(std::move(store), std::move(read_replica), std::move(settings))) {
  impl_->setup_status = impl_->configure();
}

ApiServer::~ApiServer() {
  stop();
  if (impl_->access_log) impl_->access_log->flush();
}

Status ApiServer::bind() {
  FLEETMAP_RETURN_IF_ERROR(impl_->setup_status);
  const ApiServerSettings& s = impl_->state.settings;
  int port = -1;
  if (s.port == 0) {
    port = impl_->server.bind_to_any_port(s.host);
  } else if (impl_->server.bind_to_port(s.host, s.port)) {
    port = s.port;
  }
  if (port <= 0) {
    return Unavailable("cannot listen on " + s.host + ":" + std::to_string(s.port) + " (address in use or invalid)");
  }
  // cpp-httplib 0.11 listens with a backlog of 5: clients that open a
  // connection per request (no keep-alive) overflow it under load, and each
  // dropped SYN waits a 1 s retransmit. Linux lets listen() be called again
  // on a listening socket to change its backlog (capped by somaxconn).
  if (impl_->listen_socket >= 0 && ::listen(impl_->listen_socket, kListenBacklog) != 0) {
    spdlog::warn("could not raise the listen backlog to {}; keeping cpp-httplib's 5", kListenBacklog);
  }
  impl_->port = port;
  return Status::Ok();
}

Status ApiServer::run() {
  if (impl_->port.load() <= 0) FLEETMAP_RETURN_IF_ERROR(bind());
  impl_->running = true;
  if (impl_->state.draining.load()) {
    impl_->running = false;
    return Status::Ok();
  }
  // Its first pass fuses what earlier runs (of any server) left unfused.
  impl_->state.validity_sweeper->start();
  // Returns after stop(): the listener closes, then the pool finishes what it is serving.
  const bool ok = impl_->server.listen_after_bind();
  impl_->state.validity_sweeper->stop();
  impl_->running = false;
  if (impl_->access_log) impl_->access_log->flush();
  if (!ok && !impl_->state.draining.load()) return Unavailable("the HTTP server stopped unexpectedly");
  return Status::Ok();
}

void ApiServer::stop() {
  impl_->state.draining = true;
  // run() may be between its draining check and cpp-httplib's listen loop,
  // where httplib's stop() would be lost: wait (bounded) for the loop to start.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (impl_->running.load() && !impl_->server.is_running() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  impl_->server.stop();
}

int ApiServer::port() const { return impl_->port.load(); }

bool ApiServer::is_ready() const { return impl_->server.is_running() && !impl_->state.draining.load(); }

std::vector<std::string> ApiServer::operation_ids() const {
  std::vector<std::string> ids;
  for (const auto& r : impl_->routes.routes()) ids.push_back(r.operation_id);
  return ids;
}

}  // namespace fleetmap::api
