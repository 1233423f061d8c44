#include "tools/robot/udp_socket.hpp"

#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <utility>

namespace fleetmap::tools::robot {

namespace {
Result<sockaddr_in> resolve(const std::string& host, int port) {
  if (port < 0 || port > 65535) return InvalidArgument("port " + std::to_string(port) + " is not in [0, 65535]");
  addrinfo hints{};
  hints.ai_family = AF_INET;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* res = nullptr;
  if (::getaddrinfo(host.c_str(), nullptr, &hints, &res) != 0 || res == nullptr)
    return InvalidArgument("cannot resolve host '" + host + "'");
  sockaddr_in address = *reinterpret_cast<sockaddr_in*>(res->ai_addr);
  ::freeaddrinfo(res);
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  return address;
}
}  // namespace

Result<std::pair<std::string, int>> parse_host_port(const std::string& text, const std::string& what) {
  const auto colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0) return InvalidArgument(what + " must be HOST:PORT, not '" + text + "'");
  int port = -1;
  try {
    std::size_t used = 0;
    port = std::stoi(text.substr(colon + 1), &used);
    if (used != text.size() - colon - 1) port = -1;
  } catch (const std::exception&) {
    port = -1;
  }
  if (port < 0 || port > 65535) return InvalidArgument(what + " must be HOST:PORT with a port in [0, 65535]");
  return std::make_pair(text.substr(0, colon), port);
}

UdpSocket::~UdpSocket() {
  if (fd_ >= 0) ::close(fd_);
}

UdpSocket::UdpSocket(UdpSocket&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)), port_(std::exchange(other.port_, 0)) {}

UdpSocket& UdpSocket::operator=(UdpSocket&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(other.fd_, -1);
    port_ = std::exchange(other.port_, 0);
  }
  return *this;
}

Result<UdpSocket> UdpSocket::bind(const std::string& host, int port, double receive_timeout_s) {
  FLEETMAP_ASSIGN_OR_RETURN(sockaddr_in address, resolve(host, port));
  UdpSocket s;
  s.fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (s.fd_ < 0) return Unavailable("socket() failed");
  const int buffer_bytes = 8 << 20;
  (void)::setsockopt(s.fd_, SOL_SOCKET, SO_RCVBUF, &buffer_bytes, sizeof buffer_bytes);
  timeval tv{};
  tv.tv_sec = static_cast<time_t>(receive_timeout_s);
  tv.tv_usec = static_cast<suseconds_t>((receive_timeout_s - std::floor(receive_timeout_s)) * 1e6);
  (void)::setsockopt(s.fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  if (::bind(s.fd_, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0)
    return Unavailable("cannot bind UDP " + host + ":" + std::to_string(port) + ": " + std::strerror(errno));
  sockaddr_in bound{};
  socklen_t length = sizeof bound;
  ::getsockname(s.fd_, reinterpret_cast<sockaddr*>(&bound), &length);
  s.port_ = ntohs(bound.sin_port);
  return s;
}

Result<UdpSocket> UdpSocket::connect(const std::string& host, int port) {
  FLEETMAP_ASSIGN_OR_RETURN(sockaddr_in address, resolve(host, port));
  UdpSocket s;
  s.fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (s.fd_ < 0) return Unavailable("socket() failed");
  if (::connect(s.fd_, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0)
    return Unavailable("cannot address UDP " + host + ":" + std::to_string(port) + ": " + std::strerror(errno));
  s.port_ = port;
  return s;
}

long UdpSocket::receive(std::uint8_t* buffer, std::size_t capacity) {
  const ssize_t n = ::recv(fd_, buffer, capacity, MSG_TRUNC);
  if (n < 0) return (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) ? 0 : -1;
  return static_cast<std::size_t>(n) > capacity ? static_cast<long>(capacity) + 1 : static_cast<long>(n);
}

bool UdpSocket::send(const void* bytes, std::size_t size) {
  return ::send(fd_, bytes, size, MSG_NOSIGNAL | MSG_DONTWAIT) == static_cast<ssize_t>(size);
}

}  // namespace fleetmap::tools::robot
