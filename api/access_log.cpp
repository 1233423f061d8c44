#include "api/access_log.hpp"

#include <chrono>

#include <nlohmann/json.hpp>
#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

namespace fleetmap::api {

Result<std::unique_ptr<AccessLog>> AccessLog::open(const std::string& target) {
  if (target == "off") return std::unique_ptr<AccessLog>(new AccessLog(nullptr));
  std::shared_ptr<spdlog::logger> logger;
  try {
    if (target == "-") {
      logger = std::make_shared<spdlog::logger>("access", std::make_shared<spdlog::sinks::stdout_sink_mt>());
    } else {
      logger = std::make_shared<spdlog::logger>("access",
                                                std::make_shared<spdlog::sinks::basic_file_sink_mt>(target, false));
    }
  } catch (const spdlog::spdlog_ex& e) {
    return Unavailable("cannot open access log '" + target + "': " + e.what());
  }
  logger->set_pattern("%v");  // the message is the whole JSON line
  logger->set_level(spdlog::level::info);
  logger->flush_on(spdlog::level::warn);
  return std::unique_ptr<AccessLog>(new AccessLog(std::move(logger)));
}

AccessLog::~AccessLog() { flush(); }

void AccessLog::log(const AccessLogEntry& e) {
  if (!logger_) return;
  const auto now_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  nlohmann::json line = {{"ts_unix_ms", now_ms},
                         {"method", e.method ? *e.method : ""},
                         {"path", e.path ? *e.path : ""},
                         {"route", e.route},
                         {"status", e.status},
                         {"bytes", e.body_bytes},
                         {"duration_ms", e.duration_ms},
                         {"remote", e.remote_addr ? *e.remote_addr : ""}};
  if (e.author && !e.author->empty()) line["token"] = *e.author;
  logger_->info(line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
}

void AccessLog::flush() {
  if (logger_) logger_->flush();
}

}  // namespace fleetmap::api
