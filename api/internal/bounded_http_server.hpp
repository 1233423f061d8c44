// BoundedHttpServer: cpp-httplib's server with each connection's time and
// header bytes bounded per request, not per read.
//
// cpp-httplib 0.11 times out each read on its own (read_timeout), so a client
// that sends one header byte every few seconds holds a worker for as long as
// it likes, and ~threads such clients lock everyone else out (slowloris). Here
// each request has one deadline for its request line and headers and another
// for its body; past either the connection is closed. To keep a share of the
// workers for new connections, while fewer than `reserved_workers` are free
// ("under pressure") every request's header deadline, and a new or idle
// connection's wait for its first byte, is the short
// `pressured_header_timeout` (clients that send their headers in one go, as
// every real one does, never notice) and no connection is kept alive after
// its response. This is the idea of Apache's mod_reqtimeout and nginx's
// client_header_timeout, applied to cpp-httplib's worker-per-connection model.
//
// The server replaces cpp-httplib's connection loop (its virtual
// process_and_close_socket) and reuses its request parsing (process_request).
// Each connection has one stream for its life: reads are buffered across
// requests (bytes sent ahead belong to the next one), a response's writes
// are gathered into one send, and a socket is waited on only when a read or
// send would block, so a keep-alive request costs one recv and one send.
// The route layer tells it, through the thread-local calls below, when a
// request's headers are in (the pre-routing hook) and when a handler answered
// without reading the body; such a connection is closed after the response,
// draining a bounded amount of the unread body first so that the client reads
// the answer instead of a reset (nginx's lingering close).
//
// Thread safety: as httplib::Server; the static calls act on the calling
// worker's current connection.
#pragma once

#include <httplib.h>

#include <atomic>
#include <chrono>
#include <cstddef>

namespace fleetmap::api::internal {

struct ConnectionLimits {
  std::size_t workers = 64;                                   // the thread pool's size
  std::size_t reserved_workers = 8;                           // fewer free than this: under pressure
  std::chrono::milliseconds header_timeout{10'000};           // request line + headers
  std::chrono::milliseconds pressured_header_timeout{1'000};  // the same, under pressure
  std::chrono::milliseconds body_timeout{120'000};            // the whole body, from the end of the headers
  std::chrono::milliseconds read_timeout{10'000};             // one silent read
  std::chrono::milliseconds write_timeout{10'000};            // one blocked write
  std::chrono::milliseconds keep_alive_timeout{2'000};        // idle wait for the next request
  std::size_t keep_alive_max_requests = 100'000;
  std::size_t max_header_bytes = 64u << 10;  // request line + headers
  // Unread body drained before closing a connection answered early.
  std::size_t linger_max_bytes = 4u << 20;
  std::chrono::milliseconds linger_timeout{1'000};
};

class BoundedHttpServer : public httplib::Server {
 public:
  explicit BoundedHttpServer(ConnectionLimits limits);

  // The calling worker's request has its headers: its body deadline starts.
  static void headers_received();
  // The calling worker's response ends its connection (the body was not read,
  // or not all of it): "Connection: close", then a lingering close.
  static void close_after_response();

  // Connections being served (workers busy), for metrics and tests.
  std::size_t active_connections() const { return active_.load(std::memory_order_relaxed); }

 private:
  bool process_and_close_socket(socket_t sock) override;
  bool under_pressure() const;

  ConnectionLimits limits_;
  std::atomic<std::size_t> active_{0};

  friend class BoundedSocketStream;
};

}  // namespace fleetmap::api::internal
