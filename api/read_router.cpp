#include "api/read_router.hpp"

#include <spdlog/spdlog.h>

#include <thread>

namespace fleetmap::api {

ReadRouter::ReadRouter(TileStore& primary, std::shared_ptr<TileStore> replica, ReadRouterSettings settings)
    : primary_(primary), replica_(std::move(replica)), settings_(settings) {}

ReadTarget ReadRouter::primary() {
  ++primary_reads_;
  return {&primary_, false};
}

std::optional<std::int64_t> ReadRouter::replica_revision(MapId map, std::int64_t want) {
  const Clock::time_point now = Clock::now();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (now < replica_down_until_) return std::nullopt;
    const auto it = probes_.find(map);
    if (it != probes_.end() && now - it->second.at < settings_.revision_ttl && it->second.revision >= want) {
      return it->second.revision;
    }
  }
  // Probed outside the lock: a slow replica must not serialise every read.
  auto revision = replica_->current_revision(map);
  std::lock_guard<std::mutex> lock(mutex_);
  if (!revision.ok()) {
    // A map not yet replicated is "behind", not a failed replica.
    if (revision.status().code() == StatusCode::kNotFound) return std::int64_t{-1};
    ++replica_errors_;
    replica_down_until_ = Clock::now() + settings_.replica_retry;
    spdlog::warn("read replica failed ({}); reads go to the primary for {} ms", revision.status().to_string(),
                 settings_.replica_retry.count());
    return std::nullopt;
  }
  Probe& p = probes_[map];
  p.revision = std::max(p.revision, *revision);
  p.at = Clock::now();
  return p.revision;
}

ReadTarget ReadRouter::choose(MapId map, std::optional<std::int64_t> min_revision) {
  if (!replica_) return primary();
  const std::int64_t want = min_revision.value_or(0);
  const Clock::time_point deadline = Clock::now() + settings_.max_wait;
  for (;;) {
    const auto revision = replica_revision(map, want);
    if (!revision) return primary();
    if (*revision >= want) {
      ++replica_reads_;
      return {replica_.get(), true};
    }
    if (Clock::now() >= deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ++behind_;
  return primary();
}

ReadRouterStats ReadRouter::stats() const {
  return {replica_reads_.load(), primary_reads_.load(), behind_.load(), replica_errors_.load()};
}

}  // namespace fleetmap::api
