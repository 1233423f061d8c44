#include "api/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace fleetmap::api {

struct ServerMetrics::RouteCounters {
  std::array<std::atomic<std::uint64_t>, kMaxStatus - kMinStatus + 1> by_status{};
  std::array<std::atomic<std::uint64_t>, kLatencyBucketsS.size() + 1> buckets{};  // last = +Inf
  std::atomic<std::uint64_t> latency_sum_ns{0};
};

ServerMetrics::ServerMetrics(std::vector<std::string> routes) : routes_(std::move(routes)) {
  routes_.push_back("unmatched");
  counters_ = std::make_unique<RouteCounters[]>(routes_.size());
}

ServerMetrics::~ServerMetrics() = default;

std::size_t ServerMetrics::route_index(const std::string& route) const {
  const auto it = std::find(routes_.begin(), routes_.end(), route);
  return it == routes_.end() ? unmatched_route() : static_cast<std::size_t>(it - routes_.begin());
}

void ServerMetrics::observe_request(std::size_t route, int http_status, double seconds) {
  if (route >= routes_.size()) route = unmatched_route();
  RouteCounters& c = counters_[route];
  const int status = std::clamp(http_status, kMinStatus, kMaxStatus);
  c.by_status[static_cast<std::size_t>(status - kMinStatus)].fetch_add(1, std::memory_order_relaxed);
  // Cumulative buckets are formed at exposition time; here one bucket per observation.
  const auto bucket = static_cast<std::size_t>(
      std::lower_bound(kLatencyBucketsS.begin(), kLatencyBucketsS.end(), seconds) - kLatencyBucketsS.begin());
  c.buckets[bucket].fetch_add(1, std::memory_order_relaxed);
  const double ns = std::max(0.0, seconds) * 1e9;
  c.latency_sum_ns.fetch_add(static_cast<std::uint64_t>(std::llround(ns)), std::memory_order_relaxed);
}

void ServerMetrics::add_reports(std::uint64_t stored, std::uint64_t duplicates) {
  reports_stored_.fetch_add(stored, std::memory_order_relaxed);
  reports_duplicate_.fetch_add(duplicates, std::memory_order_relaxed);
}

namespace {

void family(std::ostringstream& out, const char* name, const char* type, const char* help) {
  out << "# HELP " << name << ' ' << help << "\n# TYPE " << name << ' ' << type << '\n';
}

std::string format_le(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

std::string ServerMetrics::exposition() const {
  std::ostringstream out;
  family(out, "fleetmap_http_requests_total", "counter", "HTTP requests by route (OpenAPI operationId) and status.");
  for (std::size_t r = 0; r < routes_.size(); ++r) {
    for (int s = kMinStatus; s <= kMaxStatus; ++s) {
      const auto n = counters_[r].by_status[static_cast<std::size_t>(s - kMinStatus)].load(std::memory_order_relaxed);
      if (n == 0) continue;
      out << "fleetmap_http_requests_total{route=\"" << routes_[r] << "\",status=\"" << s << "\"} " << n << '\n';
    }
  }
  family(out, "fleetmap_http_request_duration_seconds", "histogram",
         "Time from routing to the response written, by route.");
  for (std::size_t r = 0; r < routes_.size(); ++r) {
    const RouteCounters& c = counters_[r];
    std::uint64_t cumulative = 0;
    for (std::size_t b = 0; b < kLatencyBucketsS.size(); ++b) {
      cumulative += c.buckets[b].load(std::memory_order_relaxed);
      out << "fleetmap_http_request_duration_seconds_bucket{route=\"" << routes_[r] << "\",le=\""
          << format_le(kLatencyBucketsS[b]) << "\"} " << cumulative << '\n';
    }
    cumulative += c.buckets[kLatencyBucketsS.size()].load(std::memory_order_relaxed);
    out << "fleetmap_http_request_duration_seconds_bucket{route=\"" << routes_[r] << "\",le=\"+Inf\"} " << cumulative
        << '\n';
    out << "fleetmap_http_request_duration_seconds_sum{route=\"" << routes_[r] << "\"} "
        << static_cast<double>(c.latency_sum_ns.load(std::memory_order_relaxed)) * 1e-9 << '\n';
    out << "fleetmap_http_request_duration_seconds_count{route=\"" << routes_[r] << "\"} " << cumulative << '\n';
  }
  family(out, "fleetmap_http_in_flight_requests", "gauge", "Requests being handled right now.");
  out << "fleetmap_http_in_flight_requests " << in_flight_.load(std::memory_order_relaxed) << '\n';
  family(out, "fleetmap_tile_bytes_served_total", "counter", "Bytes of tile blobs and PCD bodies sent.");
  out << "fleetmap_tile_bytes_served_total " << tile_bytes_.load(std::memory_order_relaxed) << '\n';
  family(out, "fleetmap_http_not_modified_total", "counter", "Conditional requests answered 304 (client cache hits).");
  out << "fleetmap_http_not_modified_total " << not_modified_.load(std::memory_order_relaxed) << '\n';
  family(out, "fleetmap_reports_total", "counter", "Mismatch reports received, by outcome.");
  out << "fleetmap_reports_total{outcome=\"stored\"} " << reports_stored_.load(std::memory_order_relaxed) << '\n';
  out << "fleetmap_reports_total{outcome=\"duplicate\"} " << reports_duplicate_.load(std::memory_order_relaxed)
      << '\n';
  family(out, "fleetmap_commits_total", "counter", "Tile commits, publishes and rollbacks, by outcome.");
  out << "fleetmap_commits_total{outcome=\"ok\"} " << commits_ok_.load(std::memory_order_relaxed) << '\n';
  out << "fleetmap_commits_total{outcome=\"conflict\"} " << commits_conflict_.load(std::memory_order_relaxed) << '\n';
  out << "fleetmap_commits_total{outcome=\"error\"} " << commits_error_.load(std::memory_order_relaxed) << '\n';
  family(out, "fleetmap_commit_conflicts_total", "counter", "Commits refused because the tile moved on (409).");
  out << "fleetmap_commit_conflicts_total " << commits_conflict_.load(std::memory_order_relaxed) << '\n';
  family(out, "fleetmap_auth_failures_total", "counter", "Requests refused with 401 or 403.");
  out << "fleetmap_auth_failures_total " << auth_failures_.load(std::memory_order_relaxed) << '\n';
  if (tile_cache_source_) {
    const TileCacheCounters c = tile_cache_source_();
    family(out, "fleetmap_tile_cache_requests_total", "counter",
           "Tile cache lookups by table (blob bytes, version metadata) and result.");
    out << "fleetmap_tile_cache_requests_total{table=\"blob\",result=\"hit\"} " << c.blob_hits << '\n';
    out << "fleetmap_tile_cache_requests_total{table=\"blob\",result=\"miss\"} " << c.blob_misses << '\n';
    out << "fleetmap_tile_cache_requests_total{table=\"metadata\",result=\"hit\"} " << c.metadata_hits << '\n';
    out << "fleetmap_tile_cache_requests_total{table=\"metadata\",result=\"miss\"} " << c.metadata_misses << '\n';
    family(out, "fleetmap_tile_cache_evictions_total", "counter", "Blobs evicted from the tile cache for room.");
    out << "fleetmap_tile_cache_evictions_total " << c.blob_evictions << '\n';
    family(out, "fleetmap_tile_cache_bytes", "gauge", "Blob bytes held by the tile cache.");
    out << "fleetmap_tile_cache_bytes " << c.blob_bytes << '\n';
    family(out, "fleetmap_tile_cache_entries", "gauge", "Blobs held by the tile cache.");
    out << "fleetmap_tile_cache_entries " << c.blob_entries << '\n';
    family(out, "fleetmap_tile_cache_invalidations_total", "counter",
           "Times the cached tile metadata was dropped (writes through the server, revision changes seen).");
    out << "fleetmap_tile_cache_invalidations_total " << c.invalidations << '\n';
  }
  return out.str();
}

}  // namespace fleetmap::api
