// A bound UDP socket for the receivers and a connected one for the pose
// output: POSIX sockets, IPv4, with a receive timeout so that a receiver
// thread notices a stop request.
//
// Thread safety: one thread per socket.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "storage/status.hpp"

namespace fleetmap::tools::robot {

// "HOST:PORT" -> its parts; kInvalidArgument naming `what` otherwise.
Result<std::pair<std::string, int>> parse_host_port(const std::string& text, const std::string& what);

class UdpSocket {
 public:
  UdpSocket() = default;
  ~UdpSocket();
  UdpSocket(UdpSocket&& other) noexcept;
  UdpSocket& operator=(UdpSocket&& other) noexcept;
  UdpSocket(const UdpSocket&) = delete;
  UdpSocket& operator=(const UdpSocket&) = delete;

  // Port 0 binds any free port (see port()). A large receive buffer absorbs
  // a lidar's bursts while the receiver thread is descheduled.
  static Result<UdpSocket> bind(const std::string& host, int port, double receive_timeout_s);
  // Sends every datagram to HOST:PORT.
  static Result<UdpSocket> connect(const std::string& host, int port);

  // Bytes received (a datagram longer than `capacity` is cut and reported
  // as capacity + 1), 0 on timeout, -1 on error.
  long receive(std::uint8_t* buffer, std::size_t capacity);
  // Best effort: a full buffer or an absent listener loses the datagram.
  bool send(const void* bytes, std::size_t size);
  int port() const { return port_; }

 private:
  int fd_ = -1;
  int port_ = 0;
};

}  // namespace fleetmap::tools::robot
