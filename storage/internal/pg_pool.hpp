// A bounded pool of PostgreSQL connections for one store handle. A call
// borrows a connection for its duration (Lease) and gives it back on scope
// exit; a connection that lost its server is dropped instead and replaced by
// a fresh one on the next borrow, so a database restart heals by itself.
//
// Thread safety: acquire() may be called from any thread; a Lease and its
// connection belong to the thread that holds it.
#pragma once

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <vector>

#include "storage/internal/pg_connection.hpp"

namespace fleetmap::pg {

class ConnectionPool {
 public:
  class Lease {
   public:
    Lease(ConnectionPool* pool, std::unique_ptr<PgConnection> conn) : pool_(pool), conn_(std::move(conn)) {}
    Lease(Lease&& other) noexcept = default;
    Lease& operator=(Lease&&) = delete;
    ~Lease() {
      if (conn_ != nullptr) pool_->give_back(std::move(conn_));
    }
    PgConnection& conn() { return *conn_; }

   private:
    ConnectionPool* pool_;
    std::unique_ptr<PgConnection> conn_;
  };

  ConnectionPool(ConnectOptions options, int max_connections, std::chrono::milliseconds wait_timeout)
      : options_(std::move(options)), max_connections_(max_connections), wait_timeout_(wait_timeout) {}

  // An idle connection, a new one while below the limit, or kUnavailable
  // after waiting wait_timeout for one to come back.
  Result<Lease> acquire();

 private:
  void give_back(std::unique_ptr<PgConnection> conn);

  const ConnectOptions options_;
  const int max_connections_;
  const std::chrono::milliseconds wait_timeout_;
  std::mutex mutex_;
  std::condition_variable returned_;
  std::vector<std::unique_ptr<PgConnection>> idle_;
  int open_ = 0;  // idle + lent out
};

}  // namespace fleetmap::pg
