// ValidityBacklogSweeper: the server's retry of validity fusions that failed
// after their reports were stored (mapserver/validity_updater.hpp,
// fuse_validity_backlog). A thread fuses every map's backlog once when
// started, then every `interval`, and soon after wake() (a request's fusion
// failed, or a request found the last pass unfinished). Several servers on
// one store may all sweep: the backlog's generations make that safe.
//
// Thread safety: wake(), pending() and stats() may be called from any thread;
// start() and stop() from the owner's.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>

#include "storage/tile_store.hpp"

namespace fleetmap::api {

struct ValidityBacklogSweeperStats {
  std::uint64_t passes = 0;
  std::uint64_t tiles_fused = 0;
  std::uint64_t tiles_failed = 0;  // summed over passes: a tile failing twice counts twice
};

class ValidityBacklogSweeper {
 public:
  // `interval` <= 0: no timer (the pass at start and wake() still run). At
  // most `max_tiles_per_pass` tiles per map and pass bound one pass's work.
  ValidityBacklogSweeper(TileStore& store, std::chrono::milliseconds interval, std::size_t max_tiles_per_pass = 10000);
  ~ValidityBacklogSweeper();  // stops and joins
  ValidityBacklogSweeper(const ValidityBacklogSweeper&) = delete;
  ValidityBacklogSweeper& operator=(const ValidityBacklogSweeper&) = delete;

  void start();
  void stop();
  void wake();
  // The last pass failed or left tiles listed (or none has run yet).
  bool pending() const { return pending_.load(); }
  ValidityBacklogSweeperStats stats() const;

 private:
  void loop();
  void pass();

  TileStore& store_;
  const std::chrono::milliseconds interval_;
  const std::size_t max_tiles_per_pass_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool stopping_ = false;
  bool woken_ = false;
  std::atomic<bool> pending_{true};
  ValidityBacklogSweeperStats stats_;
  std::thread thread_;
};

}  // namespace fleetmap::api
