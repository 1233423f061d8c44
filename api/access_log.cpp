#include "api/access_log.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>

namespace fleetmap::api {
namespace {

constexpr std::size_t kWakeWriterBytes = 64u << 10;

// Length of the well-formed UTF-8 sequence at text[i], or 0 (RFC 3629 table 3).
std::size_t utf8_sequence_length(const std::string& text, std::size_t i) {
  const auto at = [&](std::size_t j) { return static_cast<unsigned char>(text[j]); };
  const unsigned char c = at(i);
  std::size_t n = 0;
  unsigned char lo = 0x80, hi = 0xBF;  // allowed range of the second byte
  if (c >= 0xC2 && c <= 0xDF) {
    n = 2;
  } else if (c >= 0xE0 && c <= 0xEF) {
    n = 3;
    if (c == 0xE0) lo = 0xA0;  // overlong
    if (c == 0xED) hi = 0x9F;  // surrogates
  } else if (c >= 0xF0 && c <= 0xF4) {
    n = 4;
    if (c == 0xF0) lo = 0x90;  // overlong
    if (c == 0xF4) hi = 0x8F;  // beyond U+10FFFF
  } else {
    return 0;
  }
  if (i + n > text.size()) return 0;
  if (at(i + 1) < lo || at(i + 1) > hi) return 0;
  for (std::size_t j = 2; j < n; ++j) {
    if (at(i + j) < 0x80 || at(i + j) > 0xBF) return 0;
  }
  return n;
}

void append_int(std::string& out, std::int64_t v) {
  char buf[24];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  out.append(buf, r.ptr);
}

void append_string_field(std::string& out, const char* name, const std::string* value) {
  out.append(",\"").append(name).append("\":\"");
  if (value) append_json_escaped(out, *value);
  out.push_back('"');
}

void write_all(int fd, const std::string& data) {
  std::size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::write(fd, data.data() + done, data.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return;  // a full disk or a closed stdout: the log is lost, the server goes on
    done += static_cast<std::size_t>(n);
  }
}

}  // namespace

void append_json_escaped(std::string& out, const std::string& text) {
  static constexpr char kHex[] = "0123456789abcdef";
  for (std::size_t i = 0; i < text.size();) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c >= 0x80) {
      const std::size_t n = utf8_sequence_length(text, i);
      if (n == 0) {
        out.append("\\ufffd");
        ++i;
      } else {
        out.append(text, i, n);
        i += n;
      }
      continue;
    }
    switch (c) {
      case '"': out.append("\\\""); break;
      case '\\': out.append("\\\\"); break;
      case '\n': out.append("\\n"); break;
      case '\r': out.append("\\r"); break;
      case '\t': out.append("\\t"); break;
      default:
        if (c < 0x20 || c == 0x7F) {
          out.append("\\u00").push_back(kHex[c >> 4]);
          out.push_back(kHex[c & 15]);
        } else {
          out.push_back(static_cast<char>(c));
        }
    }
    ++i;
  }
}

Result<std::unique_ptr<AccessLog>> AccessLog::open(const std::string& target) {
  if (target == "off") return std::unique_ptr<AccessLog>(new AccessLog(-1, false));
  if (target == "-") return std::unique_ptr<AccessLog>(new AccessLog(STDOUT_FILENO, false));
  const int fd = ::open(target.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) return Unavailable("cannot open access log '" + target + "': " + std::strerror(errno));
  return std::unique_ptr<AccessLog>(new AccessLog(fd, true));
}

AccessLog::AccessLog(int fd, bool owns_fd) : fd_(fd), owns_fd_(owns_fd) {
  if (fd_ >= 0) writer_ = std::thread([this] { writer_loop(); });
}

AccessLog::~AccessLog() {
  if (writer_.joinable()) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_writer_.notify_one();
    writer_.join();
  }
  flush();
  if (owns_fd_) ::close(fd_);
}

void AccessLog::log(const AccessLogEntry& e) {
  if (fd_ < 0) return;
  thread_local std::string line;
  line.clear();
  const auto now_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  line.append("{\"ts_unix_ms\":");
  append_int(line, now_ms);
  append_string_field(line, "method", e.method);
  append_string_field(line, "path", e.path);
  line.append(",\"route\":\"");
  line.append(e.route ? e.route : "unmatched");  // an OpenAPI operationId: [A-Za-z]+
  line.append("\",\"status\":");
  append_int(line, e.status);
  line.append(",\"bytes\":");
  append_int(line, static_cast<std::int64_t>(e.body_bytes));
  char duration[32];
  const int n = std::snprintf(duration, sizeof(duration), "%.3f", e.duration_ms >= 0.0 ? e.duration_ms : 0.0);
  line.append(",\"duration_ms\":").append(duration, static_cast<std::size_t>(n > 0 ? n : 0));
  append_string_field(line, "remote", e.remote_addr);
  if (e.author && !e.author->empty()) append_string_field(line, "token", e.author);
  line.append("}\n");

  bool wake = false;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    if (pending_.size() >= kMaxPendingBytes) {
      wake_writer_.notify_one();
      drained_.wait(lock, [this] { return pending_.size() < kMaxPendingBytes || stop_; });
    }
    const bool was_below = pending_.size() < kWakeWriterBytes;
    pending_.append(line);
    wake = was_below && pending_.size() >= kWakeWriterBytes;
  }
  if (wake) wake_writer_.notify_one();
}

void AccessLog::write_pending() {
  std::string chunk;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    chunk.swap(pending_);
  }
  drained_.notify_all();
  if (!chunk.empty()) write_all(fd_, chunk);
}

void AccessLog::writer_loop() {
  while (true) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_writer_.wait_for(lock, kFlushInterval, [this] { return stop_ || pending_.size() >= kWakeWriterBytes; });
      if (stop_) return;  // the destructor flushes what is left
      if (pending_.empty()) continue;
    }
    std::lock_guard<std::mutex> write_lock(write_mutex_);
    write_pending();
  }
}

void AccessLog::flush() {
  if (fd_ < 0) return;
  std::lock_guard<std::mutex> write_lock(write_mutex_);
  write_pending();
}

}  // namespace fleetmap::api
