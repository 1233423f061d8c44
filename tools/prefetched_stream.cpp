#include "tools/prefetched_stream.hpp"

#include <utility>
#include <variant>

namespace fleetmap::dataset {

PrefetchedStream::PrefetchedStream(SensorStream& inner)
    : inner_(inner), job_("fm-prefetch", [this] { read_batch(); }) {}

void PrefetchedStream::read_batch() {
  Batch& b = back_;
  b.size = 0;
  b.last = false;
  b.status = Status::Ok();
  while (b.size < kMaxBatchMessages) {
    if (b.size == b.messages.size()) b.messages.emplace_back();
    SensorMessage& slot = b.messages[b.size];
    auto more = inner_.next(&slot);
    if (!more.ok() || !*more) {
      b.last = true;
      if (!more.ok()) b.status = more.status();
      return;
    }
    ++b.size;
    if (std::holds_alternative<LidarScan>(slot)) return;
  }
}

Result<bool> PrefetchedStream::next(SensorMessage* out) {
  while (cursor_ == front_.size) {
    if (front_.last) {
      if (!front_.status.ok()) return front_.status;
      return false;
    }
    if (!job_.started()) job_.start();  // the first batch, or after a seek
    job_.wait();
    std::swap(front_, back_);
    cursor_ = 0;
    if (!front_.last) job_.start();  // the next batch, while this one is drained
  }
  // Swapped, not copied: a scan's point buffer goes on to be reused.
  std::swap(*out, front_.messages[cursor_++]);
  return true;
}

Status PrefetchedStream::seek(double stamp_s) {
  job_.wait();
  front_.size = back_.size = 0;
  front_.last = back_.last = false;
  front_.status = back_.status = Status::Ok();
  cursor_ = 0;
  return inner_.seek(stamp_s);
}

}  // namespace fleetmap::dataset
