#include "storage/internal/pg_pool.hpp"

namespace fleetmap::pg {

Result<ConnectionPool::Lease> ConnectionPool::acquire() {
  {
    std::unique_lock<std::mutex> lock(mutex_);
    const bool ready = returned_.wait_for(lock, wait_timeout_, [this] { return !idle_.empty() || open_ < max_connections_; });
    if (!ready) {
      return Unavailable("all " + std::to_string(max_connections_) + " PostgreSQL connections stayed busy for " +
                         std::to_string(wait_timeout_.count()) + " ms");
    }
    if (!idle_.empty()) {
      std::unique_ptr<PgConnection> conn = std::move(idle_.back());
      idle_.pop_back();
      return Lease(this, std::move(conn));
    }
    ++open_;  // reserve the slot, connect outside the lock
  }
  auto conn = PgConnection::connect(options_);
  if (!conn.ok()) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      --open_;
    }
    returned_.notify_one();
    return conn.status();
  }
  return Lease(this, std::move(conn).value());
}

void ConnectionPool::give_back(std::unique_ptr<PgConnection> conn) {
  // A connection still inside a transaction (a bug or a failed ROLLBACK) or
  // without a server is not reused.
  const bool reusable = conn->healthy() && !conn->in_transaction();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (reusable) {
      idle_.push_back(std::move(conn));
    } else {
      --open_;
    }
  }
  if (!reusable) conn.reset();
  returned_.notify_one();
}

}  // namespace fleetmap::pg
