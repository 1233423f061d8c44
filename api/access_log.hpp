// Structured access log: one JSON object per request, one per line (JSON
// Lines), written through spdlog so the sink (stdout, a file) is a setting.
//
// Thread safety: log() may be called from any thread.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "storage/status.hpp"

namespace spdlog {
class logger;
}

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

class AccessLog {
 public:
  // `target`: "-" for stdout, "off" for none, else a file path (appended).
  static Result<std::unique_ptr<AccessLog>> open(const std::string& target);
  ~AccessLog();

  void log(const AccessLogEntry& entry);
  void flush();

 private:
  explicit AccessLog(std::shared_ptr<spdlog::logger> logger) : logger_(std::move(logger)) {}
  std::shared_ptr<spdlog::logger> logger_;  // null when off
};

}  // namespace fleetmap::api
