// HttpTransport: the robot side's HTTP calls to a fleetmap server, with
// timeouts, a small pool of keep-alive connections, and retries with
// exponential backoff and jitter for failures that a retry can fix (no answer,
// 429, 502, 503, 504). Any other answer, 4xx included, is returned as is.
//
// Thread safety: safe to call from many threads (each call borrows a pooled
// connection; cpp-httplib clients are not shared between concurrent calls).
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap::api {

struct HttpTransportSettings {
  std::string server_url;  // "http://127.0.0.1:8080"
  std::string token;       // bearer secret; empty for none
  double connect_timeout_s = 1.0;
  double request_timeout_s = 5.0;  // read and write timeouts
  int max_attempts = 3;
  double backoff_initial_s = 0.05;
  double backoff_max_s = 1.0;
  std::size_t max_idle_connections = 4;
  // Longest response body accepted, after decompression; a longer one is
  // kResourceExhausted (not retried) and its connection dropped. The server
  // takes tile blobs of up to 64 MB by default (ApiServerSettings::max_body_bytes).
  std::size_t max_response_bytes = 64u << 20;
  // Read-your-writes for a transport that talks about one map: remember the
  // highest X-Fleetmap-Revision any answer carried (a commit's new revision,
  // a blob's publication) and send it as X-Fleetmap-Min-Revision, so a
  // server reading from a standby never answers with an older state
  // (api/read_router.hpp).
  bool read_your_writes = false;
};

using HttpHeaders = std::vector<std::pair<std::string, std::string>>;

struct HttpResponse {
  int status = 0;
  std::string body;
  HttpHeaders headers;
  // Case-insensitive header lookup; empty when absent.
  std::string header(const std::string& name) const;
};

class HttpTransport {
 public:
  static Result<std::unique_ptr<HttpTransport>> create(HttpTransportSettings settings);
  ~HttpTransport();

  // kUnavailable when no attempt got an answer (or every answer was retryable);
  // kResourceExhausted when the answer is longer than max_response_bytes.
  // `max_attempts` < 1 uses the settings' value.
  Result<HttpResponse> get(const std::string& path, const HttpHeaders& headers = {}, int max_attempts = 0);
  Result<HttpResponse> post(const std::string& path, const std::string& body, const std::string& content_type,
                            const HttpHeaders& headers = {}, int max_attempts = 0);

  const HttpTransportSettings& settings() const { return settings_; }
  // The highest map revision seen (read_your_writes), -1 before any.
  std::int64_t seen_revision() const { return seen_revision_.load(); }

 private:
  struct Pool;
  explicit HttpTransport(HttpTransportSettings settings);
  void note_revision(const HttpResponse& response);
  Result<HttpResponse> send(bool post, const std::string& path, const std::string& body,
                            const std::string& content_type, const HttpHeaders& headers, int max_attempts);

  HttpTransportSettings settings_;
  std::unique_ptr<Pool> pool_;
  std::atomic<std::int64_t> seen_revision_{-1};
};

// Turns a non-2xx answer's JSON error body into a Status (code from the HTTP status).
Status status_from_response(const HttpResponse& response, const std::string& context);

}  // namespace fleetmap::api
