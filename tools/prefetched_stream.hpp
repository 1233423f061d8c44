// PrefetchedStream: a SensorStream that reads (and decodes) the next
// messages on a worker thread while the caller processes the ones before,
// so a replay's decoding of sweep k+1 runs beside the localization of
// sweep k. Same messages in the same order as the wrapped stream: reading
// ahead only moves when the work is done.
//
// The worker fills one batch while the caller drains the other: a batch
// ends after a lidar scan (so decoding stays one sweep ahead) or after
// kMaxBatchMessages. An error of the wrapped stream is returned after the
// messages read before it.
//
// Thread safety: one thread calls next()/seek(); the wrapped stream is read
// by the worker only while this one is alive.
#pragma once

#include <cstddef>
#include <vector>

#include "localizer/background_job.hpp"
#include "tools/dataset/sensor_stream.hpp"

namespace fleetmap::dataset {

class PrefetchedStream final : public SensorStream {
 public:
  static constexpr std::size_t kMaxBatchMessages = 1024;

  explicit PrefetchedStream(SensorStream& inner);
  Result<bool> next(SensorMessage* out) override;
  Status seek(double stamp_s) override;
  double start_s() const override { return inner_.start_s(); }
  double end_s() const override { return inner_.end_s(); }

 private:
  struct Batch {
    std::vector<SensorMessage> messages;  // the first `size` are read; slots are reused
    std::size_t size = 0;
    bool last = false;  // the stream ended (or failed) after these
    Status status;      // the failure, when it failed
  };
  void read_batch();  // the worker: fills back_

  SensorStream& inner_;
  Batch front_, back_;
  std::size_t cursor_ = 0;  // next message of front_
  BackgroundJob job_;       // last: it stops before the batches go
};

}  // namespace fleetmap::dataset
