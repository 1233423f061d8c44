// PrefetchedStream: the messages of the wrapped stream, in its order, with
// its end and its error, whatever the batching (scans end a batch, long
// runs without a scan are cut at kMaxBatchMessages), and after a seek.
#include "tools/prefetched_stream.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace fleetmap::dataset {
namespace {

// A stream over a list: IMU samples, with a scan of `stamp` points every
// `scan_every` messages; fails at message `fail_at` (if set).
class ListStream final : public SensorStream {
 public:
  ListStream(std::size_t count, std::size_t scan_every, std::size_t fail_at = SIZE_MAX)
      : count_(count), scan_every_(scan_every), fail_at_(fail_at) {}
  Result<bool> next(SensorMessage* out) override {
    if (index_ == fail_at_) return DataLoss("record " + std::to_string(index_) + " is corrupt");
    if (index_ >= count_) return false;
    const double stamp = 0.01 * static_cast<double>(index_);
    if (index_ % scan_every_ == scan_every_ - 1) {
      LidarScan scan;
      scan.stamp_s = stamp;
      scan.points.resize(index_ % 7 + 1, LidarPoint{static_cast<float>(index_), 0.f, 0.f, 0.f, 0, 0.f});
      *out = std::move(scan);
    } else {
      ImuSample imu;
      imu.stamp_s = stamp;
      *out = imu;
    }
    ++index_;
    return true;
  }
  Status seek(double stamp_s) override {
    index_ = static_cast<std::size_t>(std::ceil(stamp_s / 0.01 - 1e-9));
    return Status::Ok();
  }
  double start_s() const override { return 0.0; }
  double end_s() const override { return 0.01 * static_cast<double>(count_); }

 private:
  std::size_t count_, scan_every_, fail_at_;
  std::size_t index_ = 0;
};

struct Drained {
  std::vector<double> stamps;
  std::vector<std::size_t> scan_sizes;
  Status end;  // Ok at a clean end
};

Drained drain(SensorStream& s) {
  Drained d;
  SensorMessage m;
  while (true) {
    auto more = s.next(&m);
    if (!more.ok()) {
      d.end = more.status();
      return d;
    }
    if (!*more) return d;
    d.stamps.push_back(stamp_of(m));
    if (const auto* scan = std::get_if<LidarScan>(&m)) d.scan_sizes.push_back(scan->points.size());
  }
}

void expect_same(const Drained& a, const Drained& b) {
  EXPECT_EQ(a.stamps, b.stamps);
  EXPECT_EQ(a.scan_sizes, b.scan_sizes);
  EXPECT_EQ(a.end.code(), b.end.code());
  EXPECT_EQ(a.end.message(), b.end.message());
}

TEST(PrefetchedStream, GivesTheWrappedStreamsMessagesInOrder) {
  // Scans every 11 messages, and a run of 3000 IMU samples without a scan
  // (longer than a batch).
  for (std::size_t scan_every : {std::size_t{11}, std::size_t{1}, std::size_t{3000}}) {
    ListStream reference(2500, scan_every), inner(2500, scan_every);
    PrefetchedStream prefetched(inner);
    const Drained want = drain(reference);
    const Drained got = drain(prefetched);
    expect_same(want, got);
    EXPECT_EQ(got.stamps.size(), 2500u);
    SensorMessage m;
    auto again = prefetched.next(&m);  // stays at the end
    ASSERT_TRUE(again.ok());
    EXPECT_FALSE(*again);
  }
}

TEST(PrefetchedStream, ReturnsTheErrorAfterTheMessagesBeforeIt) {
  ListStream reference(500, 11, 321), inner(500, 11, 321);
  PrefetchedStream prefetched(inner);
  const Drained want = drain(reference);
  const Drained got = drain(prefetched);
  EXPECT_EQ(got.end.code(), StatusCode::kDataLoss);
  EXPECT_EQ(got.stamps.size(), 321u);
  expect_same(want, got);
}

TEST(PrefetchedStream, SeeksLikeTheWrappedStream) {
  ListStream reference(400, 11), inner(400, 11);
  PrefetchedStream prefetched(inner);
  SensorMessage m;
  for (int k = 0; k < 30; ++k) ASSERT_TRUE(prefetched.next(&m).ok());  // with a batch read ahead
  ASSERT_TRUE(reference.seek(1.505).ok());
  ASSERT_TRUE(prefetched.seek(1.505).ok());
  const Drained want = drain(reference);
  const Drained got = drain(prefetched);
  expect_same(want, got);
  ASSERT_FALSE(got.stamps.empty());
  EXPECT_DOUBLE_EQ(got.stamps.front(), 1.51);
}

}  // namespace
}  // namespace fleetmap::dataset
