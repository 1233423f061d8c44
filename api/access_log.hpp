// Structured access log: one JSON object per request, one per line (JSON
// Lines), to stdout or a file.
//
// Kept off the request path: log() formats the line into a thread-local
// buffer and appends it to a shared buffer under a short lock; a writer
// thread writes that buffer out in large chunks (when it passes 64 KiB, else
// at most `kFlushInterval` later). A writer that falls behind slows the
// requests (they wait once the buffer holds `kMaxPendingBytes`) rather than
// dropping lines. flush() and the destructor write out everything logged.
//
// Strings are JSON-escaped; bytes that are not UTF-8 (a percent-decoded path
// can hold any) become U+FFFD, so every line parses.
//
// Thread safety: log() and flush() may be called from any thread.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "storage/status.hpp"

namespace fleetmap::api {

struct AccessLogEntry {
  const std::string* method = nullptr;
  const std::string* path = nullptr;
  const std::string* remote_addr = nullptr;
  const char* route = "unmatched";
  const std::string* author = nullptr;  // token name, when authenticated
  int status = 0;
  std::uint64_t body_bytes = 0;
  double duration_ms = 0.0;
};

// Appends `text` to `out` as the inside of a JSON string (no quotes).
void append_json_escaped(std::string& out, const std::string& text);

class AccessLog {
 public:
  static constexpr std::size_t kMaxPendingBytes = 8u << 20;
  static constexpr std::chrono::milliseconds kFlushInterval{200};

  // `target`: "-" for stdout, "off" for none, else a file path (appended).
  static Result<std::unique_ptr<AccessLog>> open(const std::string& target);
  ~AccessLog();
  AccessLog(const AccessLog&) = delete;
  AccessLog& operator=(const AccessLog&) = delete;

  void log(const AccessLogEntry& entry);
  // Writes every line logged so far before returning.
  void flush();

 private:
  AccessLog(int fd, bool owns_fd);
  void writer_loop();
  // Takes the pending lines and writes them; callers hold write_mutex_.
  void write_pending();

  int fd_ = -1;  // -1 when off
  bool owns_fd_ = false;

  std::mutex write_mutex_;  // one writer at a time, so lines keep their order
  std::mutex mutex_;        // guards pending_ and stop_
  std::condition_variable wake_writer_;
  std::condition_variable drained_;
  std::string pending_;
  bool stop_ = false;
  std::thread writer_;
};

}  // namespace fleetmap::api
