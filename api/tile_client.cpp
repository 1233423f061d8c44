#include "api/tile_client.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <unordered_set>

#include "api/json_io.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap::api {
namespace {

std::string percent_decode(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '%' && i + 2 < text.size()) {
      const std::string hex = text.substr(i + 1, 2);
      char* end = nullptr;
      const long v = std::strtol(hex.c_str(), &end, 16);
      if (end == hex.c_str() + 2) {
        out.push_back(static_cast<char>(v));
        i += 2;
        continue;
      }
    }
    out.push_back(text[i]);
  }
  return out;
}

std::int64_t header_int(const HttpResponse& r, const char* name, std::int64_t fallback) {
  const std::string v = r.header(name);
  if (v.empty()) return fallback;
  char* end = nullptr;
  const long long parsed = std::strtoll(v.c_str(), &end, 10);
  return end == v.c_str() + v.size() ? parsed : fallback;
}

// The strong ETag "\"<sha256>\"" back to the hash; empty when malformed.
std::string hash_from_etag(const std::string& etag) {
  if (etag.size() != 66 || etag.front() != '"' || etag.back() != '"') return {};
  return etag.substr(1, 64);
}

std::optional<TileValidity> validity_from_headers(const HttpResponse& r, TileKey key) {
  const std::string score = r.header("X-Fleetmap-Validity-Score");
  if (score.empty()) return std::nullopt;
  TileValidity v;
  v.key = key;
  char* end = nullptr;
  v.score = std::strtod(score.c_str(), &end);
  if (end != score.c_str() + score.size() || !std::isfinite(v.score)) return std::nullopt;
  v.flagged = r.header("X-Fleetmap-Flagged") == "1";
  v.updated_unix_ms = header_int(r, "X-Fleetmap-Validity-Updated-Ms", 0);
  return v;
}

bool same_validity(const std::optional<TileValidity>& a, const std::optional<TileValidity>& b) {
  if (a.has_value() != b.has_value()) return false;
  if (!a) return true;
  return a->score == b->score && a->flagged == b->flagged && a->updated_unix_ms == b->updated_unix_ms;
}

}  // namespace

std::vector<TileKey> keys_along_path(const TileGrid& grid, const Eigen::Vector2d& position,
                                     const Eigen::Vector2d& velocity, double horizon_s, double corridor_m,
                                     std::size_t max_tiles) {
  std::vector<TileKey> out;
  if (!position.allFinite() || !velocity.allFinite() || !std::isfinite(horizon_s) || horizon_s < 0.0 ||
      !std::isfinite(corridor_m) || corridor_m < 0.0) {
    return out;
  }
  const Eigen::Vector2d travel = velocity * horizon_s;
  const double length = travel.norm();
  // Samples closer than half a tile (and than the corridor) miss no tile the corridor touches.
  const double step = std::max(1e-3, std::min(grid.tile_size_m() * 0.5, std::max(corridor_m, 1e-3)));
  const auto samples = static_cast<std::size_t>(std::min(1e5, std::ceil(length / step))) + 1;
  std::unordered_set<TileKey, TileKeyHash> seen;
  for (std::size_t i = 0; i < samples && out.size() < max_tiles; ++i) {
    const double t = samples == 1 ? 0.0 : static_cast<double>(i) / static_cast<double>(samples - 1);
    const Eigen::Vector2d p = position + t * travel;
    auto keys = grid.keys_in_disk(p.x(), p.y(), corridor_m, max_tiles);
    if (!keys.ok()) continue;
    // Nearest first within a sample, so the tile under the robot comes first.
    std::sort(keys->begin(), keys->end(), [&](TileKey a, TileKey b) {
      const Box2d ba = grid.bounds(a), bb = grid.bounds(b);
      const double da = std::hypot(0.5 * (ba.min_x + ba.max_x) - p.x(), 0.5 * (ba.min_y + ba.max_y) - p.y());
      const double db = std::hypot(0.5 * (bb.min_x + bb.max_x) - p.x(), 0.5 * (bb.min_y + bb.max_y) - p.y());
      return da < db;
    });
    for (const TileKey& k : *keys) {
      if (out.size() >= max_tiles) break;
      if (seen.insert(k).second) out.push_back(k);
    }
  }
  return out;
}

Result<std::unique_ptr<TileClient>> TileClient::connect(TileClientSettings settings) {
  if (settings.map_name.empty()) return InvalidArgument("map name is required");
  if (!(settings.revalidate_after_s >= 0.0) || !(settings.offline_probe_interval_s >= 0.0)) {
    return InvalidArgument("revalidate_after_s and offline_probe_interval_s must be >= 0");
  }
  HttpTransportSettings transport_settings;
  transport_settings.server_url = settings.server_url;
  transport_settings.token = settings.token;
  transport_settings.connect_timeout_s = settings.connect_timeout_s;
  transport_settings.request_timeout_s = settings.request_timeout_s;
  transport_settings.max_attempts = settings.max_attempts;
  transport_settings.backoff_initial_s = settings.backoff_initial_s;
  transport_settings.backoff_max_s = settings.backoff_max_s;
  transport_settings.max_response_bytes = settings.max_response_bytes;
  FLEETMAP_ASSIGN_OR_RETURN(auto transport, HttpTransport::create(transport_settings));
  std::unique_ptr<DiskTileCache> disk;
  if (!settings.disk_cache_dir.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(disk, DiskTileCache::open(settings.disk_cache_dir));
  }

  MapInfo map;
  bool online = true;
  std::string why;
  auto response = transport->get("/api/v1/maps/" + settings.map_name);
  if (response.ok() && response->status == 200) {
    FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, parse_json(response->body));
    FLEETMAP_ASSIGN_OR_RETURN(map, map_info_from_json(j));
    if (disk) {
      // Best effort: a full disk must not stop a robot that is online.
      (void)disk->put_map(map);
    }
  } else if (response.ok()) {
    return status_from_response(*response, "map '" + settings.map_name + "'");
  } else {
    // Unreachable: start offline on the cached map, if there is one.
    if (!disk) return response.status();
    auto cached = disk->get_map(settings.map_name);
    if (!cached.ok()) {
      return Unavailable(response.status().message() + "; and no cached copy of map '" + settings.map_name + "'");
    }
    map = std::move(*cached);
    online = false;
    why = response.status().message();
  }
  FLEETMAP_ASSIGN_OR_RETURN(const TileGrid grid, TileGrid::create(map.tile_size_m));
  std::unique_ptr<TileClient> client(
      new TileClient(std::move(settings), std::move(map), grid, std::move(transport), std::move(disk)));
  if (!online) client->mark_offline(why);
  return client;
}

TileClient::TileClient(TileClientSettings settings, MapInfo map, TileGrid grid,
                       std::unique_ptr<HttpTransport> transport, std::unique_ptr<DiskTileCache> disk)
    : settings_(std::move(settings)),
      map_(std::move(map)),
      grid_(grid),
      tile_prefix_("/api/v1/maps/" + map_.name + "/tiles/"),
      transport_(std::move(transport)),
      disk_(std::move(disk)),
      memory_(settings_.memory_cache_bytes) {
  prefetch_thread_ = std::thread([this] { prefetch_loop(); });
}

TileClient::~TileClient() {
  {
    std::lock_guard<std::mutex> lock(prefetch_mutex_);
    stopping_ = true;
    prefetch_pending_.reset();
  }
  prefetch_cv_.notify_all();
  if (prefetch_thread_.joinable()) prefetch_thread_.join();
}

bool TileClient::network_allowed(int& attempts) {
  std::lock_guard<std::mutex> lock(state_mutex_);
  if (online_.load()) {
    attempts = settings_.max_attempts;
    return true;
  }
  const auto now = std::chrono::steady_clock::now();
  if (now < next_probe_) return false;
  // One quick probe per interval; the other callers keep serving the cache.
  next_probe_ = now + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                          std::chrono::duration<double>(settings_.offline_probe_interval_s));
  attempts = 1;
  return true;
}

void TileClient::mark_online() {
  if (online_.load()) return;
  std::lock_guard<std::mutex> lock(state_mutex_);
  online_ = true;
  last_error_.clear();
}

void TileClient::mark_offline(const std::string& why) {
  std::lock_guard<std::mutex> lock(state_mutex_);
  online_ = false;
  last_error_ = why;
  next_probe_ = std::chrono::steady_clock::now() +
                std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                    std::chrono::duration<double>(settings_.offline_probe_interval_s));
}

TileClientHealth TileClient::health() const {
  std::lock_guard<std::mutex> lock(state_mutex_);
  return {online_.load(), last_error_};
}

TileClientStats TileClient::stats() const {
  TileClientStats s;
  s.memory_hits = counters_.memory_hits.load();
  s.revalidated = counters_.revalidated.load();
  s.downloads = counters_.downloads.load();
  s.disk_hits = counters_.disk_hits.load();
  s.offline_served = counters_.offline_served.load();
  s.failures = counters_.failures.load();
  s.prefetched = counters_.prefetched.load();
  s.bytes_downloaded = counters_.bytes_downloaded.load();
  return s;
}

Result<std::shared_ptr<const LoadedTile>> TileClient::load_from_disk(TileKey key) {
  if (!disk_) return NotFound("no disk cache");
  FLEETMAP_ASSIGN_OR_RETURN(CachedHead head, disk_->get_head(map_.name, key));
  FLEETMAP_ASSIGN_OR_RETURN(const std::string blob, disk_->get_blob(head.info.content_hash));
  FLEETMAP_ASSIGN_OR_RETURN(TileCloud cloud, decode_tile(blob));
  auto tile = std::make_shared<const LoadedTile>(LoadedTile{std::move(head.info), std::move(cloud), head.validity});
  // Never validated in this run: the next online fetch asks the server.
  memory_.put(key, tile, SteadyTime{});
  counters_.disk_hits.fetch_add(1);
  return std::shared_ptr<const LoadedTile>(tile);
}

Result<std::shared_ptr<const LoadedTile>> TileClient::serve_cached(TileKey key, const std::optional<CachedTile>& memory,
                                                                   const Status& why) {
  if (memory) {
    counters_.offline_served.fetch_add(1);
    return memory->tile;
  }
  auto from_disk = load_from_disk(key);
  if (from_disk.ok()) {
    counters_.offline_served.fetch_add(1);
    return from_disk;
  }
  std::ostringstream k;
  k << key;
  return Unavailable("tile " + k.str() + " is not cached and the server is unreachable: " + why.message());
}

Result<std::shared_ptr<const LoadedTile>> TileClient::fetch(TileKey key) {
  if (!key.valid()) return InvalidArgument("tile key out of range");
  const auto now = std::chrono::steady_clock::now();
  const auto fresh_for = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(settings_.revalidate_after_s));
  const std::optional<CachedTile> memory = memory_.get(key);
  if (memory && now - memory->validated < fresh_for) {
    counters_.memory_hits.fetch_add(1);
    return memory->tile;
  }
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    const auto it = missing_.find(key);
    if (it != missing_.end() && now - it->second < fresh_for) return NotFound("the map has no such tile");
  }
  int attempts = 0;
  if (!network_allowed(attempts)) return serve_cached(key, memory, Unavailable(health().last_error));

  // What we hold decides the conditional request. A second pass, without
  // If-None-Match, happens only when a 304 pointed at a cached blob that
  // turned out unreadable (corrupt or deleted under us).
  for (int pass = 0; pass < 2; ++pass) {
    std::string known_hash;
    if (pass > 0) {
      // unconditional
    } else if (memory) {
      known_hash = memory->tile->info.content_hash;
    } else if (disk_) {
      auto head = disk_->get_head(map_.name, key);
      if (head.ok() && disk_->has_blob(head->info.content_hash)) known_hash = head->info.content_hash;
    }
    HttpHeaders headers;
    if (!known_hash.empty()) headers.emplace_back("If-None-Match", "\"" + known_hash + "\"");
    const std::string path = tile_prefix_ + std::to_string(key.ix) + "/" + std::to_string(key.iy) + "/blob";
    auto response = transport_->get(path, headers, attempts);
    if (!response.ok()) {
      counters_.failures.fetch_add(1);
      mark_offline(response.status().message());
      return serve_cached(key, memory, response.status());
    }
    mark_online();

    if (response->status == 304 && !known_hash.empty()) {
      counters_.revalidated.fetch_add(1);
      std::shared_ptr<const LoadedTile> tile;
      if (memory) {
        tile = memory->tile;
      } else {
        auto from_disk = load_from_disk(key);
        if (!from_disk.ok()) {
          if (disk_) (void)disk_->erase_head(map_.name, key);
          continue;
        }
        tile = *from_disk;
      }
      const std::optional<TileValidity> validity = validity_from_headers(*response, key);
      if (!same_validity(validity, tile->validity)) {
        // Validity lives beside the blob: a new score is a new LoadedTile over the same points.
        auto updated = std::make_shared<LoadedTile>(*tile);
        updated->validity = validity;
        tile = std::move(updated);
        if (disk_) (void)disk_->put_head(map_.name, CachedHead{tile->info, tile->validity});
      }
      memory_.put(key, tile, now);
      return tile;
    }
    if (response->status == 404) {
      memory_.erase(key);
      if (disk_) (void)disk_->erase_head(map_.name, key);
      std::lock_guard<std::mutex> lock(state_mutex_);
      missing_[key] = now;
      return NotFound("the map has no such tile");
    }
    if (response->status != 200) {
      counters_.failures.fetch_add(1);
      return status_from_response(*response, "fetch tile");
    }

    const std::string hash = hash_from_etag(response->header("ETag"));
    if (hash.empty()) return DataLoss("server sent a tile without a content-hash ETag");
    if (sha256_hex(response->body) != hash) return DataLoss("tile body does not match its ETag");
    FLEETMAP_ASSIGN_OR_RETURN(TileCloud cloud, decode_tile(response->body));
    if (cloud.key != key) return DataLoss("server sent another tile than asked for");

    TileVersionInfo info;
    info.key = key;
    info.version = header_int(*response, "X-Fleetmap-Version", 0);
    if (const std::int64_t r = header_int(*response, "X-Fleetmap-Revision", -1); r >= 0) info.revision = r;
    info.author = percent_decode(response->header("X-Fleetmap-Author"));
    info.source = parse_version_source(response->header("X-Fleetmap-Source")).value_or(VersionSource::kSurvey);
    info.state = parse_version_state(response->header("X-Fleetmap-State")).value_or(VersionState::kPublished);
    info.created_unix_ms = header_int(*response, "X-Fleetmap-Created-Ms", 0);
    info.point_count = cloud.points.size();
    info.content_hash = hash;
    info.blob_bytes = response->body.size();

    auto tile = std::make_shared<const LoadedTile>(
        LoadedTile{std::move(info), std::move(cloud), validity_from_headers(*response, key)});
    if (disk_) {
      // Blob first, head second: a head on disk always names a blob that is there.
      if (disk_->put_blob(hash, response->body).ok()) {
        (void)disk_->put_head(map_.name, CachedHead{tile->info, tile->validity});
      }
    }
    memory_.put(key, tile, now);
    counters_.downloads.fetch_add(1);
    counters_.bytes_downloaded.fetch_add(response->body.size());
    return std::shared_ptr<const LoadedTile>(tile);
  }
  return DataLoss("the server's 304 named a cached blob that cannot be read");
}

Result<std::vector<TileKey>> TileClient::keys_in(const TileKeyRange& range) {
  if (!range.min.valid() || !range.max.valid() || range.min.ix > range.max.ix || range.min.iy > range.max.iy) {
    return InvalidArgument("invalid tile key range");
  }
  auto cached_keys = [&]() {
    std::unordered_set<TileKey, TileKeyHash> set;
    for (const TileKey& k : memory_.keys()) set.insert(k);
    if (disk_) {
      for (const TileKey& k : disk_->head_keys(map_.name)) set.insert(k);
    }
    std::vector<TileKey> out;
    for (const TileKey& k : set) {
      if (k.ix >= range.min.ix && k.ix <= range.max.ix && k.iy >= range.min.iy && k.iy <= range.max.iy) {
        out.push_back(k);
      }
    }
    std::sort(out.begin(), out.end());
    return out;
  };
  int attempts = 0;
  if (!network_allowed(attempts)) return cached_keys();

  // The server bounds tiles per query; ask in chunks of kChunk x kChunk tiles.
  constexpr std::int64_t kChunk = 32;
  const double s = grid_.tile_size_m();
  const double inset = s * 1e-6;  // keep the box's max edge inside the last tile
  std::vector<TileKey> out;
  for (std::int64_t x0 = range.min.ix; x0 <= range.max.ix; x0 += kChunk) {
    for (std::int64_t y0 = range.min.iy; y0 <= range.max.iy; y0 += kChunk) {
      const std::int64_t x1 = std::min<std::int64_t>(range.max.ix, x0 + kChunk - 1);
      const std::int64_t y1 = std::min<std::int64_t>(range.max.iy, y0 + kChunk - 1);
      std::ostringstream q;
      q.precision(17);
      q << tile_prefix_.substr(0, tile_prefix_.size() - 1) << "?min_x=" << static_cast<double>(x0) * s
        << "&min_y=" << static_cast<double>(y0) * s << "&max_x=" << static_cast<double>(x1 + 1) * s - inset
        << "&max_y=" << static_cast<double>(y1 + 1) * s - inset;
      auto response = transport_->get(q.str(), {}, attempts);
      if (!response.ok()) {
        counters_.failures.fetch_add(1);
        mark_offline(response.status().message());
        return cached_keys();
      }
      mark_online();
      if (response->status != 200) return status_from_response(*response, "list tiles");
      FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, parse_json(response->body));
      if (!j.contains("tiles") || !j["tiles"].is_array()) return DataLoss("tile list without 'tiles'");
      for (const auto& t : j["tiles"]) {
        FLEETMAP_ASSIGN_OR_RETURN(const TileVersionInfo info, version_info_from_json(t));
        if (info.key.ix >= range.min.ix && info.key.ix <= range.max.ix && info.key.iy >= range.min.iy &&
            info.key.iy <= range.max.iy) {
          out.push_back(info.key);
        }
      }
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

void TileClient::prefetch_along(const Eigen::Vector2d& position_map, const Eigen::Vector2d& velocity_map_mps,
                                double horizon_s) {
  {
    std::lock_guard<std::mutex> lock(prefetch_mutex_);
    if (stopping_) return;
    prefetch_pending_ = PrefetchRequest{position_map, velocity_map_mps, horizon_s};
  }
  prefetch_cv_.notify_all();
}

void TileClient::wait_prefetch_idle() {
  std::unique_lock<std::mutex> lock(prefetch_mutex_);
  prefetch_cv_.wait(lock, [&] { return stopping_ || (!prefetch_pending_ && !prefetch_busy_); });
}

void TileClient::prefetch_loop() {
  for (;;) {
    PrefetchRequest request;
    {
      std::unique_lock<std::mutex> lock(prefetch_mutex_);
      prefetch_cv_.wait(lock, [&] { return stopping_ || prefetch_pending_.has_value(); });
      if (stopping_) return;
      request = *prefetch_pending_;
      prefetch_pending_.reset();
      prefetch_busy_ = true;
    }
    const std::vector<TileKey> path = keys_along_path(grid_, request.position, request.velocity, request.horizon_s,
                                                      settings_.prefetch_corridor_m, 256);
    if (!path.empty() && !degraded()) {
      // One index query tells which of the path's cells hold tiles.
      TileKeyRange range{path.front(), path.front()};
      for (const TileKey& k : path) {
        range.min.ix = std::min(range.min.ix, k.ix);
        range.min.iy = std::min(range.min.iy, k.iy);
        range.max.ix = std::max(range.max.ix, k.ix);
        range.max.iy = std::max(range.max.iy, k.iy);
      }
      auto existing = keys_in(range);
      if (existing.ok()) {
        std::sort(existing->begin(), existing->end());
        for (const TileKey& k : path) {
          {
            std::lock_guard<std::mutex> lock(prefetch_mutex_);
            // A newer request supersedes the rest of this one.
            if (stopping_ || prefetch_pending_) break;
          }
          if (!std::binary_search(existing->begin(), existing->end(), k)) continue;
          if (fetch(k).ok()) counters_.prefetched.fetch_add(1);
          if (degraded()) break;
        }
      }
    }
    {
      std::lock_guard<std::mutex> lock(prefetch_mutex_);
      prefetch_busy_ = false;
    }
    prefetch_cv_.notify_all();
  }
}

}  // namespace fleetmap::api
