#include "api/validity_backlog_sweeper.hpp"

#include <spdlog/spdlog.h>

#include "mapserver/validity_updater.hpp"

namespace fleetmap::api {

ValidityBacklogSweeper::ValidityBacklogSweeper(TileStore& store, std::chrono::milliseconds interval,
                                               std::size_t max_tiles_per_pass)
    : store_(store), interval_(interval), max_tiles_per_pass_(std::max<std::size_t>(1, max_tiles_per_pass)) {}

ValidityBacklogSweeper::~ValidityBacklogSweeper() { stop(); }

void ValidityBacklogSweeper::start() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (thread_.joinable()) return;
  stopping_ = false;
  thread_ = std::thread([this] { loop(); });
}

void ValidityBacklogSweeper::stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void ValidityBacklogSweeper::wake() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    woken_ = true;
  }
  cv_.notify_all();
}

ValidityBacklogSweeperStats ValidityBacklogSweeper::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

void ValidityBacklogSweeper::loop() {
  for (;;) {
    pass();
    std::unique_lock<std::mutex> lock(mutex_);
    auto ready = [this] { return stopping_ || woken_; };
    if (interval_.count() > 0) {
      cv_.wait_for(lock, interval_, ready);
    } else {
      cv_.wait(lock, ready);
    }
    if (stopping_) return;
    woken_ = false;
  }
}

void ValidityBacklogSweeper::pass() {
  std::uint64_t fused = 0, failed = 0;
  bool left = false;
  auto maps = store_.list_maps();
  if (!maps.ok()) {
    spdlog::warn("validity backlog: cannot list maps: {}", maps.status().to_string());
    left = true;
  } else {
    for (const MapInfo& m : *maps) {
      auto done = fuse_validity_backlog(store_, m.id, ValidityFusionSettings{}, max_tiles_per_pass_);
      if (!done.ok()) {
        spdlog::warn("validity backlog of map '{}': {}", m.name, done.status().to_string());
        left = true;
        continue;
      }
      fused += done->fused;
      failed += done->failed;
      if (done->failed > 0) {
        spdlog::warn("validity backlog of map '{}': {} tiles still unfused: {}", m.name, done->failed,
                     done->first_error.to_string());
      }
      left = left || done->failed > 0 || done->fused >= max_tiles_per_pass_;
    }
  }
  pending_ = left;
  std::lock_guard<std::mutex> lock(mutex_);
  ++stats_.passes;
  stats_.tiles_fused += fused;
  stats_.tiles_failed += failed;
}

}  // namespace fleetmap::api
