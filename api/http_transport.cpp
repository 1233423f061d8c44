#include "api/http_transport.hpp"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <mutex>
#include <random>
#include <thread>

#include <httplib.h>

#include "api/json_io.hpp"

namespace fleetmap::api {

std::string HttpResponse::header(const std::string& name) const {
  for (const auto& [k, v] : headers) {
    if (k.size() == name.size() &&
        std::equal(k.begin(), k.end(), name.begin(), [](char a, char b) { return std::tolower(a) == std::tolower(b); })) {
      return v;
    }
  }
  return {};
}

struct HttpTransport::Pool {
  std::mutex mutex;
  std::vector<std::unique_ptr<httplib::Client>> idle;
  std::mt19937_64 rng{std::random_device{}()};
};

HttpTransport::HttpTransport(HttpTransportSettings settings)
    : settings_(std::move(settings)), pool_(std::make_unique<Pool>()) {}

HttpTransport::~HttpTransport() = default;

Result<std::unique_ptr<HttpTransport>> HttpTransport::create(HttpTransportSettings settings) {
  const std::string& url = settings.server_url;
  if (url.rfind("http://", 0) != 0) return InvalidArgument("server URL must start with http:// : '" + url + "'");
  if (url.size() <= 7 || url.find('/', 7) != std::string::npos) {
    return InvalidArgument("server URL must be http://HOST:PORT without a path: '" + url + "'");
  }
  if (settings.max_attempts < 1) return InvalidArgument("max_attempts must be >= 1");
  if (!(settings.connect_timeout_s > 0.0) || !(settings.request_timeout_s > 0.0)) {
    return InvalidArgument("timeouts must be > 0");
  }
  if (settings.max_response_bytes == 0) return InvalidArgument("max_response_bytes must be > 0");
  return std::unique_ptr<HttpTransport>(new HttpTransport(std::move(settings)));
}

namespace {

bool retryable(int status) { return status == 429 || status == 502 || status == 503 || status == 504; }

std::chrono::microseconds to_us(double s) {
  return std::chrono::microseconds(static_cast<std::int64_t>(std::llround(s * 1e6)));
}

}  // namespace

void HttpTransport::note_revision(const HttpResponse& response) {
  const std::string text = response.header("X-Fleetmap-Revision");
  std::int64_t revision = -1;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), revision);
  if (ec != std::errc() || end != text.data() + text.size() || revision < 0) return;
  std::int64_t seen = seen_revision_.load();
  while (revision > seen && !seen_revision_.compare_exchange_weak(seen, revision)) {
  }
}

Result<HttpResponse> HttpTransport::send(bool post, const std::string& path, const std::string& body,
                                         const std::string& content_type, const HttpHeaders& headers,
                                         int max_attempts) {
  const int attempts = max_attempts >= 1 ? max_attempts : settings_.max_attempts;
  httplib::Headers h;
  for (const auto& [k, v] : headers) h.emplace(k, v);
  if (!settings_.token.empty()) h.emplace("Authorization", "Bearer " + settings_.token);
  if (settings_.read_your_writes) {
    if (const std::int64_t seen = seen_revision_.load(); seen >= 0) {
      h.emplace("X-Fleetmap-Min-Revision", std::to_string(seen));
    }
  }

  std::string last_error = "no attempt made";
  for (int attempt = 0; attempt < attempts; ++attempt) {
    if (attempt > 0) {
      // Exponential backoff with "equal jitter": half fixed, half random, so
      // that robots that lost the server together do not return together.
      const double base = std::min(settings_.backoff_max_s, settings_.backoff_initial_s * std::pow(2.0, attempt - 1));
      double jitter = 0.0;
      {
        std::lock_guard<std::mutex> lock(pool_->mutex);
        jitter = std::uniform_real_distribution<double>(0.0, 0.5 * base)(pool_->rng);
      }
      std::this_thread::sleep_for(to_us(0.5 * base + jitter));
    }
    std::unique_ptr<httplib::Client> client;
    {
      std::lock_guard<std::mutex> lock(pool_->mutex);
      if (!pool_->idle.empty()) {
        client = std::move(pool_->idle.back());
        pool_->idle.pop_back();
      }
    }
    if (!client) {
      client = std::make_unique<httplib::Client>(settings_.server_url);
      client->set_connection_timeout(to_us(settings_.connect_timeout_s));
      client->set_read_timeout(to_us(settings_.request_timeout_s));
      client->set_write_timeout(to_us(settings_.request_timeout_s));
      client->set_keep_alive(true);
      client->set_decompress(true);
    }
    httplib::Request request;
    request.method = post ? "POST" : "GET";
    request.path = path;
    request.headers = h;
    if (post) {
      request.body = body;
      request.set_header("Content-Type", content_type);
    }
    // The body arrives through a receiver (decompressed), so that a hostile
    // or broken server cannot make the robot hold more than the limit.
    HttpResponse response;
    bool too_large = false;
    request.content_receiver = [&](const char* data, std::size_t n, std::uint64_t, std::uint64_t) {
      if (n > settings_.max_response_bytes - response.body.size()) {
        too_large = true;
        return false;
      }
      response.body.append(data, n);
      return true;
    };
    auto result = client->send(request);
    if (too_large) {
      return ResourceExhausted("server " + settings_.server_url + " answered " + path + " with more than " +
                               std::to_string(settings_.max_response_bytes) + " bytes");
    }
    if (!result) {
      last_error = httplib::to_string(result.error());
      continue;  // the connection is dropped, not returned to the pool
    }
    response.status = result->status;
    for (const auto& [k, v] : result->headers) response.headers.emplace_back(k, v);
    if (settings_.read_your_writes && response.status >= 200 && response.status < 300) note_revision(response);
    {
      std::lock_guard<std::mutex> lock(pool_->mutex);
      if (pool_->idle.size() < settings_.max_idle_connections) pool_->idle.push_back(std::move(client));
    }
    if (retryable(response.status) && attempt + 1 < attempts) {
      last_error = "HTTP " + std::to_string(response.status);
      continue;
    }
    if (retryable(response.status)) {
      return Unavailable("server answered HTTP " + std::to_string(response.status) + " after " +
                         std::to_string(attempts) + " attempts");
    }
    return response;
  }
  return Unavailable("server " + settings_.server_url + " unreachable after " + std::to_string(attempts) +
                     " attempts: " + last_error);
}

Result<HttpResponse> HttpTransport::get(const std::string& path, const HttpHeaders& headers, int max_attempts) {
  return send(false, path, {}, {}, headers, max_attempts);
}

Result<HttpResponse> HttpTransport::post(const std::string& path, const std::string& body,
                                         const std::string& content_type, const HttpHeaders& headers,
                                         int max_attempts) {
  return send(true, path, body, content_type, headers, max_attempts);
}

Status status_from_response(const HttpResponse& response, const std::string& context) {
  StatusCode code = StatusCode::kInternal;
  switch (response.status) {
    case 400: code = StatusCode::kInvalidArgument; break;
    case 401: code = StatusCode::kUnauthenticated; break;
    case 403: code = StatusCode::kPermissionDenied; break;
    case 404: code = StatusCode::kNotFound; break;
    case 409: code = StatusCode::kAborted; break;
    case 413: code = StatusCode::kResourceExhausted; break;
    case 501: code = StatusCode::kUnimplemented; break;
    case 503: code = StatusCode::kUnavailable; break;
    default: code = response.status >= 500 ? StatusCode::kInternal : StatusCode::kInvalidArgument;
  }
  std::string message = "HTTP " + std::to_string(response.status);
  auto body = parse_json(response.body);
  if (body.ok() && body->is_object() && body->contains("error") && (*body)["error"].is_object() &&
      (*body)["error"].contains("message") && (*body)["error"]["message"].is_string()) {
    message += ": " + (*body)["error"]["message"].get<std::string>();
  }
  return Status(code, context + ": " + message);
}

}  // namespace fleetmap::api
