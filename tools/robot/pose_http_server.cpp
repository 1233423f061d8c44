#include "tools/robot/pose_http_server.hpp"  // first: its Eigen comes before httplib.h

#include <httplib.h>  // its <resolv.h> defines _res, which breaks Eigen included after it

namespace fleetmap::tools::robot {

PoseHttpServer::PoseHttpServer(PoseBoard& board, std::function<std::string()> metrics_text)
    : board_(board), metrics_text_(std::move(metrics_text)), server_(std::make_unique<httplib::Server>()) {}

PoseHttpServer::~PoseHttpServer() { stop(); }

Status PoseHttpServer::start(const std::string& host, int port) {
  httplib::Server& s = *server_;
  s.new_task_queue = [] { return new httplib::ThreadPool(kMaxStreams + 4); };
  s.set_read_timeout(5, 0);
  s.set_write_timeout(5, 0);
  s.set_keep_alive_timeout(5);
  s.set_payload_max_length(1 << 16);
  s.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
    res.status = 500;
    res.set_content("{\"error\":\"internal\"}\n", "application/json");
  });
  s.Get("/pose", [this](const httplib::Request&, httplib::Response& res) {
    const std::string line = board_.latest();
    if (line.empty()) {
      res.status = 503;
      res.set_content("{\"error\":\"no pose yet\"}\n", "application/json");
      return;
    }
    res.set_header("Cache-Control", "no-store");
    res.set_content(line + "\n", "application/json");
  });
  s.Get("/metrics", [this](const httplib::Request&, httplib::Response& res) {
    res.set_content(metrics_text_(), "text/plain; version=0.0.4");
  });
  s.Get("/pose/stream", [this](const httplib::Request&, httplib::Response& res) {
    if (streams_.fetch_add(1) >= kMaxStreams) {
      streams_.fetch_sub(1);
      res.status = 503;
      res.set_content("{\"error\":\"too many streams\"}\n", "application/json");
      return;
    }
    res.set_header("Cache-Control", "no-store");
    auto seq = std::make_shared<std::uint64_t>(board_.seq());
    res.set_chunked_content_provider(
        "text/event-stream",
        [this, seq](std::size_t, httplib::DataSink& sink) {
          if (stopping_) return false;
          std::string line;
          const std::string event =
              board_.wait_newer(*seq, line, 1.0) ? "data: " + line + "\n\n" : std::string(": waiting\n\n");
          if (stopping_) return false;
          return sink.write(event.data(), event.size());
        },
        [this](bool) { streams_.fetch_sub(1); });
  });
  if (port == 0) {
    port_ = s.bind_to_any_port(host);
    if (port_ <= 0) return Unavailable("cannot listen on " + host);
  } else {
    if (!s.bind_to_port(host, port)) return Unavailable("cannot listen on " + host + ":" + std::to_string(port));
    port_ = port;
  }
  thread_ = std::thread([this] { server_->listen_after_bind(); });
  return Status::Ok();
}

void PoseHttpServer::stop() {
  stopping_ = true;
  if (server_) server_->stop();
  if (thread_.joinable()) thread_.join();
}

}  // namespace fleetmap::tools::robot
