#include "api/internal/bounded_http_server.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstring>

namespace fleetmap::api::internal {

using Clock = std::chrono::steady_clock;

// An idle connection looks at stop() and the pressure this often.
constexpr std::chrono::milliseconds kIdleSlice{50};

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

// One connection's stream, reset at each request (begin_request). Reads are
// buffered per connection (cpp-httplib reads header lines a byte at a time,
// and bytes a client sent ahead belong to its next request), each bounded by
// the request's deadline. Writes are gathered into one buffer and sent when it
// fills or the response ends, so a response's status line, headers and body
// leave in one send. Sockets are tried first and waited on only when they
// would block: on a busy keep-alive connection a request costs one wait for
// its first byte, one recv and one send.
class BoundedSocketStream final : public httplib::Stream {
 public:
  static constexpr std::size_t kWriteBufferBytes = 64u << 10;
  // Writes this large are sent from the caller's bytes rather than gathered.
  static constexpr std::size_t kDirectWriteBytes = 4u << 10;

  BoundedSocketStream(socket_t sock, const BoundedHttpServer& server) : sock_(sock), server_(server) {
    sockaddr_storage addr{};
    socklen_t len = sizeof(addr);
    if (::getpeername(sock_, reinterpret_cast<sockaddr*>(&addr), &len) == 0)
      address_text(addr, remote_ip_, remote_port_);
    len = sizeof(addr);
    if (::getsockname(sock_, reinterpret_cast<sockaddr*>(&addr), &len) == 0) address_text(addr, local_ip_, local_port_);
    out_.reserve(kWriteBufferBytes);
    // A blocking recv waits at most one idle slice (receive_idle).
    timeval slice{};
    slice.tv_usec = static_cast<suseconds_t>(std::chrono::microseconds(kIdleSlice).count());
    ::setsockopt(sock_, SOL_SOCKET, SO_RCVTIMEO, &slice, sizeof slice);
  }

  void begin_request() {
    started_ = Clock::now();
    body_deadline_ = {};
    in_headers_ = true;
    close_ = false;
    failed_ = false;
    header_bytes_ = 0;
  }

  bool has_buffered_input() const { return begin_ < end_; }

  // Between requests: waits up to one idle slice for the next request's
  // first bytes and reads them, in one blocking recv rather than a poll and
  // a recv. > 0 bytes arrived, 0 nothing yet, < 0 closed or failed.
  int receive_idle() {
    if (begin_ < end_) return 1;
    const ssize_t n = ::recv(sock_, buffer_.data(), buffer_.size(), 0);
    if (n > 0) {
      begin_ = 0;
      end_ = static_cast<std::size_t>(n);
      return 1;
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) return 0;
    return -1;
  }

  bool is_readable() const override { return begin_ < end_ || wait_readable() > 0; }

  bool is_writable() const override {
    return out_.size() < kWriteBufferBytes || wait_socket(sock_, POLLOUT, server_.limits_.write_timeout) > 0;
  }

  ssize_t read(char* ptr, std::size_t size) override {
    if (in_headers_ && header_bytes_ >= server_.limits_.max_header_bytes) return fail();
    if (begin_ == end_) {
      ssize_t n = ::recv(sock_, buffer_.data(), buffer_.size(), MSG_DONTWAIT);
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        // Whatever was answered so far (a 100 Continue) goes out before waiting.
        if (!flush()) return fail();
        if (wait_readable() <= 0) return fail();
        n = ::recv(sock_, buffer_.data(), buffer_.size(), 0);
      }
      if (n <= 0) return n < 0 ? fail() : 0;
      begin_ = 0;
      end_ = static_cast<std::size_t>(n);
    }
    const std::size_t n = std::min(size, end_ - begin_);
    std::memcpy(ptr, buffer_.data() + begin_, n);
    begin_ += n;
    if (in_headers_) header_bytes_ += n;
    return static_cast<ssize_t>(n);
  }

  ssize_t write(const char* ptr, std::size_t size) override {
    if (size >= kDirectWriteBytes || out_.size() + size > kWriteBufferBytes) {
      // A body goes out behind the gathered headers in the same send, uncopied.
      const bool sent = send_all(out_.data(), out_.size(), ptr, size);
      out_.clear();
      return sent ? static_cast<ssize_t>(size) : -1;
    }
    out_.append(ptr, size);
    return static_cast<ssize_t>(size);
  }

  // Sends what write() gathered; false when the client is gone or too slow.
  bool flush() {
    if (out_.empty()) return true;
    const bool sent = send_all(out_.data(), out_.size(), nullptr, 0);
    out_.clear();
    return sent;
  }

  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = remote_ip_;
    port = remote_port_;
  }

  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip = local_ip_;
    port = local_port_;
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

  // Sends a then b (either may be empty) with as few sendmsg calls as the
  // socket allows, waiting for room only when it would block.
  bool send_all(const char* a, std::size_t a_size, const char* b, std::size_t b_size) {
    iovec parts[2] = {{const_cast<char*>(a), a_size}, {const_cast<char*>(b), b_size}};
    std::size_t first = a_size > 0 ? 0 : 1;
    while (first < 2 && parts[first].iov_len > 0) {
      msghdr msg{};
      msg.msg_iov = parts + first;
      msg.msg_iovlen = 2 - first;
      const ssize_t n = ::sendmsg(sock_, &msg, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n > 0) {
        auto sent = static_cast<std::size_t>(n);
        while (first < 2 && sent >= parts[first].iov_len) {
          sent -= parts[first].iov_len;
          parts[first].iov_len = 0;
          ++first;
        }
        if (first < 2) {
          parts[first].iov_base = static_cast<char*>(parts[first].iov_base) + sent;
          parts[first].iov_len -= sent;
        }
      } else if (n < 0 && errno == EINTR) {
        continue;
      } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        if (wait_socket(sock_, POLLOUT, server_.limits_.write_timeout) <= 0) return false;
      } else {
        return false;
      }
    }
    return true;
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
  std::string remote_ip_, local_ip_;
  int remote_port_ = 0, local_port_ = 0;
  Clock::time_point started_{};
  Clock::time_point body_deadline_{};
  bool in_headers_ = true;
  bool close_ = false;
  bool failed_ = false;
  std::size_t header_bytes_ = 0;
  std::array<char, 4096> buffer_{};
  std::size_t begin_ = 0, end_ = 0;
  std::string out_;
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
  BoundedSocketStream stream(sock, *this);
  for (std::size_t served = 0; served < limits_.keep_alive_max_requests; ++served) {
    // Wait for the next request in slices, so that stop() is seen soon and
    // pressure arising meanwhile gives an idle connection the short header timeout.
    const auto idle_since = Clock::now();
    int ready = stream.has_buffered_input() ? 1 : 0;
    while (svr_sock_ != INVALID_SOCKET && ready == 0) {
      const auto allowed = under_pressure() ? limits_.pressured_header_timeout : limits_.keep_alive_timeout;
      if (until(idle_since + allowed).count() <= 0) break;
      ready = stream.receive_idle();
    }
    if (ready <= 0 || svr_sock_ == INVALID_SOCKET) break;

    stream.begin_request();
    t_current_stream = &stream;
    const bool last = served + 1 == limits_.keep_alive_max_requests || under_pressure();
    bool client_closes = false;
    ok = process_request(stream, last, client_closes, nullptr);
    t_current_stream = nullptr;
    if (!stream.flush()) ok = false;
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
