// The robot's local HTTP endpoint (cpp-httplib, like api/):
//   GET /pose         the latest pose line (tools/robot/pose_board.hpp), 503 before the first
//   GET /pose/stream  Server-Sent Events, one `data:` event per new pose (a slow
//                     reader gets the newest, not a backlog), a comment every second
//   GET /metrics      Prometheus text from the callback
// At most kMaxStreams streams at once (503 beyond); timeouts on every
// connection. Meant for 127.0.0.1: it has no authentication.
//
// Thread safety: start() once, stop() from any thread.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "storage/status.hpp"
#include "tools/robot/pose_board.hpp"

namespace httplib {
class Server;
}

namespace fleetmap::tools::robot {

class PoseHttpServer {
 public:
  static constexpr int kMaxStreams = 8;

  PoseHttpServer(PoseBoard& board, std::function<std::string()> metrics_text);
  ~PoseHttpServer();
  // Port 0 binds any free port (see port()).
  Status start(const std::string& host, int port);
  void stop();
  int port() const { return port_; }

 private:
  PoseBoard& board_;
  std::function<std::string()> metrics_text_;
  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
  std::atomic<int> streams_{0};
  std::atomic<bool> stopping_{false};
  int port_ = 0;
};

}  // namespace fleetmap::tools::robot
