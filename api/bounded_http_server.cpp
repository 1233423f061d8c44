#include "api/internal/bounded_http_server.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstring>

namespace fleetmap::api::internal {

using Clock = std::chrono::steady_clock;

namespace {

// Waits until `sock` is readable (POLLIN) or writable (POLLOUT); > 0 ready, 0 timeout, < 0 error.
int wait_socket(socket_t sock, short events, std::chrono::milliseconds timeout) {
  pollfd pfd{sock, events, 0};
  const int ms = static_cast<int>(std::max<std::int64_t>(0, timeout.count()));
  int rc = 0;
  do {
    rc = ::poll(&pfd, 1, ms);
  } while (rc < 0 && errno == EINTR);
  if (rc > 0 && (pfd.revents & (POLLERR | POLLNVAL)) != 0 && (pfd.revents & events) == 0) return -1;
  return rc;
}

void address_text(const sockaddr_storage& addr, std::string& ip, int& port) {
  char text[INET6_ADDRSTRLEN] = {};
  if (addr.ss_family == AF_INET) {
    const auto* a = reinterpret_cast<const sockaddr_in*>(&addr);
    ::inet_ntop(AF_INET, &a->sin_addr, text, sizeof(text));
    port = ntohs(a->sin_port);
  } else if (addr.ss_family == AF_INET6) {
    const auto* a = reinterpret_cast<const sockaddr_in6*>(&addr);
    ::inet_ntop(AF_INET6, &a->sin6_addr, text, sizeof(text));
    port = ntohs(a->sin6_port);
  }
  ip = text;
}

std::chrono::milliseconds until(Clock::time_point deadline) {
  return std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
}

}  // namespace

// One request's view of the connection: buffered reads (cpp-httplib reads
// header lines a byte at a time), each bounded by the request's deadline.
class BoundedSocketStream final : public httplib::Stream {
 public:
  BoundedSocketStream(socket_t sock, const BoundedHttpServer& server)
      : sock_(sock), server_(server), started_(Clock::now()) {}

  bool is_readable() const override { return begin_ < end_ || wait_readable() > 0; }

  bool is_writable() const override { return wait_socket(sock_, POLLOUT, server_.limits_.write_timeout) > 0; }

  ssize_t read(char* ptr, std::size_t size) override {
    if (begin_ == end_) {
      if (in_headers_ && header_bytes_ >= server_.limits_.max_header_bytes) return fail();
      if (wait_readable() <= 0) return fail();
      const ssize_t n = ::recv(sock_, buffer_.data(), buffer_.size(), 0);
      if (n <= 0) return n < 0 ? fail() : 0;
      begin_ = 0;
      end_ = static_cast<std::size_t>(n);
      if (in_headers_) header_bytes_ += end_;
    }
    const std::size_t n = std::min(size, end_ - begin_);
    std::memcpy(ptr, buffer_.data() + begin_, n);
    begin_ += n;
    return static_cast<ssize_t>(n);
  }

  ssize_t write(const char* ptr, std::size_t size) override {
    if (!is_writable()) return -1;
    return ::send(sock_, ptr, size, MSG_NOSIGNAL);
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    sockaddr_storage addr{};
    socklen_t len = sizeof(addr);
    if (::getpeername(sock_, reinterpret_cast<sockaddr*>(&addr), &len) == 0) address_text(addr, ip, port);
  }

  void get_local_ip_and_port(std::string& ip, int& port) const override {
    sockaddr_storage addr{};
    socklen_t len = sizeof(addr);
    if (::getsockname(sock_, reinterpret_cast<sockaddr*>(&addr), &len) == 0) address_text(addr, ip, port);
  }

  socket_t socket() const override { return sock_; }

  void start_body() {
    in_headers_ = false;
    body_deadline_ = Clock::now() + server_.limits_.body_timeout;
  }
  void request_close() { close_ = true; }
  // The request ran out of time or header bytes, or the client went away.
  bool failed() const { return failed_; }
  bool close_requested() const { return close_; }

 private:
  ssize_t fail() {
    failed_ = true;
    return -1;
  }

  // Readable within both the per-read timeout and the request's deadline.
  int wait_readable() const {
    Clock::time_point deadline = body_deadline_;
    if (in_headers_) {
      // Re-read on every wait: pressure that arises while a slow client is
      // still sending its headers shortens its deadline too.
      const auto allowed =
          server_.under_pressure() ? server_.limits_.pressured_header_timeout : server_.limits_.header_timeout;
      deadline = started_ + allowed;
    }
    const auto left = std::min(server_.limits_.read_timeout, until(deadline));
    if (left.count() <= 0) return 0;
    return wait_socket(sock_, POLLIN, left);
  }

  socket_t sock_;
  const BoundedHttpServer& server_;
  Clock::time_point started_;
  Clock::time_point body_deadline_{};
  bool in_headers_ = true;
  bool close_ = false;
  bool failed_ = false;
  std::size_t header_bytes_ = 0;
  std::array<char, 4096> buffer_{};
  std::size_t begin_ = 0, end_ = 0;
};

namespace {
thread_local BoundedSocketStream* t_current_stream = nullptr;
}  // namespace

BoundedHttpServer::BoundedHttpServer(ConnectionLimits limits) : limits_(limits) {}

void BoundedHttpServer::headers_received() {
  if (t_current_stream != nullptr) t_current_stream->start_body();
}

void BoundedHttpServer::close_after_response() {
  if (t_current_stream != nullptr) t_current_stream->request_close();
}

bool BoundedHttpServer::under_pressure() const {
  const std::size_t busy = active_.load(std::memory_order_relaxed);
  return busy + limits_.reserved_workers >= limits_.workers;
}

bool BoundedHttpServer::process_and_close_socket(socket_t sock) {
  active_.fetch_add(1, std::memory_order_relaxed);
  bool ok = false;
  bool linger = false;
  for (std::size_t served = 0; served < limits_.keep_alive_max_requests; ++served) {
    // Wait for the next request in short slices, so that stop() is seen
    // soon; under pressure an idle connection gets the short header timeout.
    const auto idle_since = Clock::now();
    int ready = 0;
    while (svr_sock_ != INVALID_SOCKET && ready == 0) {
      const auto allowed = under_pressure() ? limits_.pressured_header_timeout : limits_.keep_alive_timeout;
      const auto left = until(idle_since + allowed);
      if (left.count() <= 0) break;
      ready = wait_socket(sock, POLLIN, std::min(std::chrono::milliseconds(20), left));
    }
    if (ready <= 0 || svr_sock_ == INVALID_SOCKET) break;

    BoundedSocketStream stream(sock, *this);
    t_current_stream = &stream;
    const bool last = served + 1 == limits_.keep_alive_max_requests || under_pressure();
    bool client_closes = false;
    ok = process_request(stream, last, client_closes, nullptr);
    t_current_stream = nullptr;
    if (stream.close_requested()) linger = true;
    if (!ok || client_closes || last || stream.failed() || stream.close_requested()) break;
  }
  if (linger) {
    // Half-close, then read and drop what the client is still sending, so
    // that it sees the answer rather than a reset; bounded in bytes and time.
    ::shutdown(sock, SHUT_WR);
    const auto deadline = Clock::now() + limits_.linger_timeout;
    std::array<char, 4096> sink{};
    std::size_t drained = 0;
    while (drained < limits_.linger_max_bytes && wait_socket(sock, POLLIN, until(deadline)) > 0) {
      const ssize_t n = ::recv(sock, sink.data(), sink.size(), 0);
      if (n <= 0) break;
      drained += static_cast<std::size_t>(n);
    }
  }
  ::shutdown(sock, SHUT_RDWR);
  ::close(sock);
  active_.fetch_sub(1, std::memory_order_relaxed);
  return ok;
}

}  // namespace fleetmap::api::internal
