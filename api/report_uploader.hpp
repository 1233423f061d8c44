// ReportUploader: the robot's outbox for mismatch reports.
//
// enqueue() writes the report to a local SQLite queue (WAL, synchronous=FULL)
// and only then returns OK, so an acknowledged report survives a crash, a
// reboot and any server outage. A background thread (start()) or flush()
// sends the queue in batches; a row leaves the queue only once the server has
// acknowledged its report_uid. The server stores a report_uid once, so a batch
// re-sent after a lost answer is never duplicated: delivery is exactly once
// end to end. Reports the server refuses as malformed (400) move to a
// `rejected` table instead of blocking the queue forever.
//
// Thread safety: every method may be called from many threads.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "api/http_transport.hpp"
#include "storage/status.hpp"
#include "storage/tile_store.hpp"

struct sqlite3;

namespace fleetmap::api {

struct ReportUploaderSettings {
  std::string server_url;  // http://HOST:PORT
  std::string map_name;
  std::string token;       // robot role or above
  std::string queue_path;  // SQLite file, created if absent
  std::size_t batch_size = 200;
  double flush_interval_s = 0.5;  // background loop period while the queue is non-empty
  double connect_timeout_s = 1.0;
  double request_timeout_s = 5.0;
  double backoff_initial_s = 0.1;  // background retry delay after a failed send, doubling
  double backoff_max_s = 5.0;
};

struct ReportUploaderStats {
  std::uint64_t enqueued = 0;
  std::uint64_t delivered = 0;   // acknowledged by the server (stored or already there)
  std::uint64_t rejected = 0;    // refused by the server as malformed
  std::uint64_t send_failures = 0;
};

class ReportUploader {
 public:
  static Result<std::unique_ptr<ReportUploader>> open(ReportUploaderSettings settings);
  ~ReportUploader();  // stops the background thread; pending reports stay queued on disk

  // Durably queues a report. An empty report_uid gets a random 128-bit one; a
  // uid already queued is a no-op. kInvalidArgument for a report the server
  // would refuse (checked with the same rules).
  Result<std::string> enqueue(MismatchReport report);

  // Sends everything queued now, batch by batch; returns how many were
  // acknowledged. kUnavailable if the server could not be reached (what was
  // acknowledged before that stays acknowledged).
  Result<std::size_t> flush();

  // Background sending every flush_interval_s, with backoff after failures.
  void start();
  void stop();

  Result<std::size_t> pending();
  ReportUploaderStats stats() const;

 private:
  ReportUploader(ReportUploaderSettings settings, sqlite3* db, std::unique_ptr<HttpTransport> transport);
  Result<std::size_t> send_one_batch(bool& more);
  void loop();

  const ReportUploaderSettings settings_;
  std::mutex db_mutex_;
  sqlite3* db_;
  std::unique_ptr<HttpTransport> transport_;
  std::mutex flush_mutex_;  // one batch in flight at a time

  std::mutex loop_mutex_;
  std::condition_variable loop_cv_;
  bool stopping_ = false;
  bool wake_ = false;
  std::thread thread_;

  std::atomic<std::uint64_t> enqueued_{0}, delivered_{0}, rejected_{0}, send_failures_{0};
};

}  // namespace fleetmap::api
